# Paper Sec. 5.1.2 / Fig. 5: diagnosis with a bounded tire-force modelling error.
/**:
  ros__parameters:
    scenario:
      name: diag-model-error         # scenario name (= file name)
      description: 'mu 0.8, 50 km/h, k0 30, bounded tire-force disturbance, rl gain x0.6 at 3 s (Fig. 5)'
      mu: 0.8                   # -, true friction (paper)
      known_mu: false           # the estimator must estimate the friction itself
      v0_mps: 13.8889           # m/s, 50 km/h initial speed (paper)
      duration_s: 6.0           # s
      constant_torque_nm: 90.0  # Nm per wheel (as Sec. 5.1.1)
      k0_override: 30.0         # Nm per unit u, nominal gain (paper Sec. 5.1.2)
      faults: 'rl:0.6@3.0'      # rl gain x0.6 at 3 s (paper)
      tire_force_disturbance:   # true Fx = model Fx + d_i(t), |d_i| <= d0 = 15 + 10 = 25 N (eq. 30)
        sine_amplitude_n: 15.0  # N, sinusoidal part (per-wheel phase i*90 deg)
        sine_freq_hz: 1.0       # Hz
        random_amplitude_n: 10.0  # N, bounded random part (linear between uniform knots)
        random_hold_s: 0.2      # s, knot spacing of the random part
        seed: 7.0               # -, repeatable disturbance
        # d0 = 25 N: eq. 36 healthy bound 2 R d0 / T0 = 0.18; eq. 39 needs |k - k0|/k0 > 0.37 < 0.4,
        # so the x0.6 fault is detectable by the paper's own criterion.
      speed_profile:
        t_s: [0.0]              # s
        v_mps: [13.8889]        # m/s
      steering_profile:
        t_s: [0.0]              # s
        delta_rad: [0.0]        # rad
