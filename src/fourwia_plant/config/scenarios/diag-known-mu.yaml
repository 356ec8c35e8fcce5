# Paper Sec. 5.1.1 / Fig. 3: diagnosis with accurate model and known friction.
/**:
  ros__parameters:
    scenario:
      name: diag-known-mu         # scenario name (= file name)
      description: 'mu 0.8, 40 km/h, 90 Nm per wheel open loop, rl gain x0.6 at 3 s (Fig. 3)'
      mu: 0.8                   # -, true friction (paper)
      known_mu: true            # the estimator is configured with the true friction (Fig. 3 case)
      v0_mps: 11.1111           # m/s, 40 km/h initial speed (paper)
      duration_s: 6.0           # s, fault at 3 s plus 3 s to settle
      constant_torque_nm: 90.0  # Nm, desired torque of each motor (paper); u = 90/k0
      faults: 'rl:0.6@3.0'      # rear-left gain reduced by 0.4 times at 3 s (paper)
      speed_profile:            # not used by the open-loop torque run; kept for completeness
        t_s: [0.0]              # s
        v_mps: [11.1111]        # m/s
      steering_profile:
        t_s: [0.0]              # s
        delta_rad: [0.0]        # rad, straight
