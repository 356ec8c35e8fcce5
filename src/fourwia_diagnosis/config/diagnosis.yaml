# Fault diagnoser of fourwia (paper Sec. 3: per-wheel observer eq. 13/17, friction law eq. 24,
# gain estimate eq. 33, bounds eq. 36/39). ROS 2 parameter file for diagnosis_node; the pure core
# (fourwia_diagnosis.config.load_diagnosis_config) reads the same keys. SI units throughout.
# Numbers quoted below use the nominal vehicle: I_w = 3 kg m^2, R_eff = 0.33 m, k0 = 30 Nm/u,
# sample period dt = 5 ms (200 Hz).
/**:
  ros__parameters:
    rate_hz: 200.0                # Hz, sample rate the observer is discretised for (dt = 5 ms)
    observer:
      # Error dynamics eq. 18: I_w e'' + l e' + gamma e = (k - k0) du/dt, so
      # wn = sqrt(gamma / I_w) = 15 rad/s and zeta = l / (2 sqrt(gamma I_w)) = 1.0 (critically damped).
      # wn = 15 rad/s: a step in (k - k0) u reaches 90 % in phi after 3.9/wn = 0.26 s, well inside
      # the 1 s of the known-friction case, and ~2.4 Hz of bandwidth keeps the slip-ratio noise that
      # enters through Fx_hat (tens of newtons per sample at 15 km/h) out of phi.
      # wn * dt = 0.075: the sample rate is 13x the observer's time scale; the update is an exact
      # zero-order-hold discretisation (matrix exponential), stable for any dt.
      l_nms_per_rad: 90.0         # N m s/rad, l of eq. 13 = 2 zeta sqrt(gamma I_w) with zeta = 1
      gamma_nm_per_rad: 675.0     # N m/rad, gamma of eq. 17 = I_w wn^2 with wn = 15 rad/s
    friction:
      # Eq. 24 d(mu_hat)/dt = -L phi with L = rate S / (S^2 + S0^2), S = R_eff dFx_hat/dmu (N m per
      # unit mu, from the nominal tire). Where |S| >> S0 phi decays at 'rate' (a Newton step on
      # eq. 20), where |S| << S0 (small slip, curves merged) adaptation slows as (S/S0)^2 instead
      # of amplifying noise. rate = 2 /s is 7.5x slower than the observer (wn = 15 rad/s), so
      # phi is settled while mu_hat moves (the time-scale separation eq. 21 assumes), and gives
      # mu_hat about 1.5 s to converge before the 3 s faults of the paper's cases.
      adaptation_rate_per_s: 2.0  # 1/s
      sensitivity_floor_nm: 5.0   # N m per unit mu, S0: at mu 0.4 / 90 Nm / 15 km/h S is 10-14
      mu_min: 0.05                # -, lower clamp (the tire model's own shape floor is 0.05)
      mu_max: 1.2                 # -, upper clamp: above dry asphalt (~1.0-1.1)
      mu_init: 0.05               # -, mu_hat after reset: the lower bound, as the paper's Fig. 4 (0)
      observable_sensitivity_nm: 30.0  # N m per unit mu: mu_observable where R |dFx/dmu| >= this
      known_mu: false             # true: mu_hat fixed, phi alone diagnoses (paper Fig. 3)
      mu_known: 0.8               # -, friction used when known_mu (the runner passes the scenario mu)
    stiffness:
      # The common tire-stiffness factor kappa (fourwia_diagnosis.stiffness; not in the paper):
      # Fx = Fx_nominal(kappa s, kappa alpha, Fz, mu). mu cannot absorb a slope error (at small slip
      # the curves for all mu merge), so kappa is adapted where mu is not observable, by the median
      # of the wheels' gradient steps (one faulty wheel does not move it; flagged wheels are left
      # out). rate 2 /s: kappa settles in about 1.5 s, before the 2-2.3 s faults of the paper's
      # cases; with the plant tire's B, C, D at 0.8-1.2x (one at a time) detection stays within
      # 0.1 s of the accurate-model case (see the README's diagnosis section for the grid).
      adaptation_rate_per_s: 2.0  # 1/s; 0 = the paper's accurate-model diagnoser (kappa = 1)
      factor_min: 0.5             # -, B C D each 0.8x combined = 0.51x
      factor_max: 2.0             # -, B C D each 1.2x combined = 1.73x
      sensitivity_floor_nm: 20.0  # N m per unit kappa: where R |dFx/dkappa| << this the update fades
    model:
      # d0 bounds |d_i| of eq. 30: the tire-force model error (diag-model-error injects
      # |d| <= 15 + 10 = 25 N) and what the sensors add to Fx_hat. 25 N also covers the sensor part:
      # over the no-false-alarm grid with the default sensor noise (4 seeds x 36 runs) the largest
      # healthy residual after the common-slip rejection was 0.80 of the bound.
      # Threshold eq. 36 = 2 R d0 / T0 = 0.183 at 90 Nm; detectability eq. 39 = 4 R d0 / T0 = 0.367
      # at 90 Nm, so the paper's x0.6 fault (0.4) is guaranteed detectable there.
      d0_n: 25.0                  # N
    inputs:
      filter_tau_s: 0.02          # s, low-pass on slip / slip angle / Fz / wheel-centre speed fed to
                                  # the tire model (8 Hz, faster than the observer, slower than noise)
      speed_fusion_tau_s: 1.0     # s, complementary filter vx + integral(ax + vy r): the Kalman
                                  # optimum sigma_vx / sigma_ax = 0.05 / 0.05 = 1 s for the default
                                  # sensors (a few mm/s of speed error instead of 5 cm/s)
    gain:
      k_hat_filter_tau_s: 0.05    # s, low-pass on eq. 33 (k_hat and e_k), well below the debounce
    decision:
      min_torque_nm: 20.0         # N m: below this |k0 u| the wheel is 'cannot tell' (eq. 36 bound
                                  # would exceed 2 R d0 / 20 = 1.0, i.e. any fault is in the noise)
      warmup_s: 0.5               # s, 'cannot tell' after reset: observer settling 4/(zeta wn) = 0.27 s
                                  # plus the start of the speed fusion
      reference_residual_max: 1.0 # -, unknown friction: 'cannot tell' while |phi| of the mu_bar wheel
                                  # exceeds 1.0 R d0 (mu_bar not converged yet)
      debounce_s: 0.1             # s, |e_k| > eq. 36 threshold for 20 consecutive excited samples
      latch: true                 # a raised flag stays until reset()
      clear_s: 0.5                # s, with latch false: 100 excited samples inside the bound clear
      single_fault: true          # paper's assumption: flag only the first (largest) wheel
      common_slip_rejection: true # before the eq. 36 test remove from each wheel's residual the slip
                                  # offset common to the other three (median): a vehicle-speed error
                                  # shifts all four slips alike; one faulty wheel does not move the median
