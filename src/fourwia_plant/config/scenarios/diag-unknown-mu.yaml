# Paper Sec. 5.1.1 / Fig. 4: diagnosis with unknown friction (estimated per wheel).
/**:
  ros__parameters:
    scenario:
      name: diag-unknown-mu         # scenario name (= file name)
      description: 'mu 0.4 unknown, 15 km/h, 90 Nm per wheel open loop, rl gain x0.6 at 3 s (Fig. 4)'
      mu: 0.4                   # -, true friction (paper); unknown to the estimator
      known_mu: false           # the estimator must estimate the friction itself
      v0_mps: 4.16667           # m/s, 15 km/h initial speed (paper)
      duration_s: 6.0           # s
      constant_torque_nm: 90.0  # Nm per wheel (paper)
      faults: 'rl:0.6@3.0'      # paper: rl gain "reduced" at 3 s; x0.6 as in the other diagnosis cases
      speed_profile:
        t_s: [0.0]              # s
        v_mps: [4.16667]        # m/s
      steering_profile:
        t_s: [0.0]              # s
        delta_rad: [0.0]        # rad
