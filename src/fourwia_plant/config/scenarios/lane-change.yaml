# Paper Sec. 5.2.2 / Figs. 11-16: single lane change at 80 km/h on mu 0.5.
/**:
  ros__parameters:
    scenario:
      name: lane-change         # scenario name (= file name)
      description: 'mu 0.5, 80 km/h, single lane change (one sine steer period), rr gain -> 0 at 2.3 s'
      mu: 0.5                   # -, (paper)
      v0_mps: 22.2222           # m/s, 80 km/h (paper)
      duration_s: 8.0           # s
      faults: 'rr:0@2.3'        # rear-right gain -> 0 at 2.3 s (paper)
      speed_profile:
        t_s: [0.0]              # s
        v_mps: [22.2222]        # m/s, hold 80 km/h
      steering_profile:
        t_s: [0.0]              # s
        delta_rad: [0.0]        # rad
      steering_sine:            # one full sine period of road-wheel angle = single lane change
        start_s: 1.5            # s
        period_s: 3.0           # s
        amplitude_rad: 0.008    # rad (0.46 deg): with this car at 80 km/h a 3.4 m lane offset (one
                                # lane) and a peak lateral acceleration of about 2.2 m/s^2 (0.45 mu g).
                                # Larger angles (1-2 deg) would exceed mu = 0.5 at this speed.
