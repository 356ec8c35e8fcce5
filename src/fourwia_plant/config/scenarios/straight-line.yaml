# Paper Sec. 5.2.3 / Fig. 17: straight-line acceleration, driver corrective steering with a lag.
/**:
  ros__parameters:
    scenario:
      name: straight-line         # scenario name (= file name)
      description: 'mu 0.8, 90 -> 103 km/h in 10 s, straight, rr gain -> 0 at 2 s, driver eq. 47'
      mu: 0.8                   # -, (paper)
      v0_mps: 25.0              # m/s, 90 km/h (paper; fault at 2 s is at 50 m, as in the paper)
      duration_s: 10.0          # s
      faults: 'rr:0@2.0'        # rear-right gain -> 0 at 2 s (paper)
      speed_profile:
        t_s: [0.0, 10.0]        # s
        v_mps: [25.0, 28.6111]  # m/s, 90 -> 103 km/h (paper)
      steering_profile:
        t_s: [0.0]              # s
        delta_rad: [0.0]        # rad, straight target line y = 0
      driver:                   # eq. 47 corrective steering
        enabled: true           # driver corrective steering active after the fault (lag tau3)
        tau1_s: 0.02            # s, steering lag (paper)
        tau2_s: 0.02            # s, dead time (paper)
        tau3_s: 1.0             # s, response lag after the fault (paper studies 1 s and 2 s)
        gain_h_radpm: 0.01      # rad/m, gain h: tuned so the uncontrolled car corrects without overshoot
                                # and the peak errors (0.64 m at 1 s lag, 2.27 m at 2 s) match the paper
        preview_m: 25.0         # m, preview distance of the path error (about 1 s ahead)
        max_correction_rad: 0.1 # rad, saturation of the corrective road-wheel angle
