# Paper Sec. 5.2.1 / Figs. 6-10: J-turn during acceleration.
/**:
  ros__parameters:
    scenario:
      name: j-turn         # scenario name (= file name)
      description: 'mu 0.8, 25 -> 44 km/h in 10 s, CCW J-turn, rr gain x0.3 at 2.3 s (Figs. 6-10)'
      mu: 0.8                   # -, (paper)
      v0_mps: 6.94444           # m/s, 25 km/h (paper)
      duration_s: 10.0          # s
      faults: 'rr:0.3@2.3'      # rear-right gain x0.3 at 2.3 s (paper)
      speed_profile:            # desired speed 25 -> 44 km/h in 10 s (paper)
        t_s: [0.0, 10.0]        # s
        v_mps: [6.94444, 12.2222]  # m/s
      steering_profile:         # front road-wheel angle, Fig. 6 shape: 0 to 1 s, ramp to 3 deg by 2 s
        t_s: [0.0, 1.0, 2.0, 10.0]         # s
        delta_rad: [0.0, 0.0, 0.05236, 0.05236]  # rad (3 deg)
