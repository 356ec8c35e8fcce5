# Sensor model of the plant (paper Sec. 2.1 assumes wheel speeds, Vx, Vy, yaw rate and the road-wheel
# angle are measured, e.g. by GPS/IMU fusion). Gaussian white noise (std) plus constant bias per
# channel, sampled at rate_hz. preset: 'default' uses the values below, 'perfect' zeroes noise and bias.
/**:
  ros__parameters:
    sensors:
      preset: default           # 'default' | 'perfect'
      rate_hz: 200.0            # Hz, sample rate (= control rate 1/0.005 s)
      noise_std:
        omega_radps: 0.02       # rad/s, wheel-speed encoder (about 0.1 % at 40 km/h)
        vx_mps: 0.05            # m/s, GPS/INS longitudinal speed
        vy_mps: 0.02            # m/s, GPS/INS lateral speed
        yaw_rate_radps: 0.002   # rad/s, automotive MEMS gyro (about 0.1 deg/s)
        ax_mps2: 0.05           # m/s^2, accelerometer
        ay_mps2: 0.05           # m/s^2, accelerometer
        delta_rad: 0.0005       # rad, steering-angle sensor (about 0.03 deg)
        x_m: 0.02               # m, RTK-GPS position
        y_m: 0.02               # m, RTK-GPS position
        psi_rad: 0.002          # rad, heading
      bias:
        omega_radps: 0.0        # rad/s
        vx_mps: 0.0             # m/s
        vy_mps: 0.0             # m/s
        yaw_rate_radps: 0.0     # rad/s
        ax_mps2: 0.0            # m/s^2
        ay_mps2: 0.0            # m/s^2
        delta_rad: 0.0          # rad
        x_m: 0.0                # m
        y_m: 0.0                # m
        psi_rad: 0.0            # rad
