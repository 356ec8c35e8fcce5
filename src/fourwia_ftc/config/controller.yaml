# Fault-tolerant controller (paper Sec. 4): reference model, sliding-mode control (eqs. 41-45)
# and OSQP control allocation (eq. 46). ROS 2 parameter file; the pure core
# (fourwia_ftc.config.load_controller_config) reads the same flat dict under ros__parameters.
# Channels are ordered [longitudinal, lateral, yaw]; wheels fl, fr, rl, rr. SI units.
/**:
  ros__parameters:
    # 'ftc' (full method), 'no-reconfig' (nominal gains in B always), 'open-loop' (speed-following
    # driver, equal split, no yaw control: the paper's "uncontrolled vehicle").
    mode: ftc

    # ---- friction the controller assumes --------------------------------------------------
    # Friction coefficient used while the diagnosis gives no usable estimate (-). 0.9 = dry
    # asphalt; the controller never reads the plant's true friction.
    friction.mu_nominal: 0.9
    # Range a diagnosis friction estimate is clipped to before use (-).
    friction.mu_min: 0.2
    friction.mu_max: 1.2
    # Use the diagnosis friction estimate at all (bool). Off by default: at the small slips of
    # normal driving the estimate says little about mu (paper Sec. 3.2, Fig. 2); seen in j-turn on
    # mu 0.8: mu_hat 0.09-0.12 while 'excited' in the first 1.3 s, later swinging 0.6-1.2. A wrong
    # low mu clips the yaw-rate reference and the torque bounds, which cost more than a nominal mu.
    friction.use_diagnosis: false
    # Largest spread (max - min) of the usable healthy-wheel mu_hat for the estimate to be used (-).
    friction.max_spread: 0.1
    # Minimum number of excited, non-faulty wheels whose mu_hat must be available before the
    # diagnosis friction replaces mu_nominal (-). Below it the estimate is "cannot tell".
    friction.min_excited_wheels: 2

    # ---- reference model (healthy vehicle, linear bicycle model from nominal params) ----------
    # First-order lag of the yaw-rate reference, s. ~ yaw response time of a 780 kg car at 10-25 m/s
    # (m*vx/(2*(C_f + C_r)) ~ 0.05-0.15 s); 0.1 s keeps the reference smooth without lagging the driver.
    reference.yaw_lag_s: 0.1
    # First-order lag of the lateral-speed reference, s (same reasoning as the yaw lag).
    reference.lateral_lag_s: 0.1
    # Friction limit |r_ref| <= margin * mu * g / vx (eq.-free: steady-state ay = vx r <= mu g).
    # 0.85 leaves a share of the friction circle for the longitudinal force (-).
    reference.friction_margin: 0.85
    # Speed floor for divisions by vx in the reference model, m/s.
    reference.v_min_mps: 1.0
    # Limit on the desired-speed derivative fed forward, m/s^2 (a step in the desired speed
    # becomes a bounded acceleration demand instead of an impulse).
    reference.accel_limit_mps2: 3.0

    # ---- sliding-mode control, eqs. 41-45 -------------------------------------------------------
    # Switching gains K_n, [m/s^2, m/s^2, rad/s^2]. Each must exceed the bound on what the
    # equivalent control leaves out: vx: drag/rolling/wheel-inertia model errors (~0.2 m/s^2) plus an
    # undetected wheel loss (60 N m at R 0.33 m on 780 kg ~ 0.25 m/s^2) -> 1.5. yaw: the same wheel loss
    # as a couple (0.7 m * 180 N / Iz ~ 0.12 rad/s^2) plus a 10 % lateral-force model error
    # (~0.2 rad/s^2) -> 1.0. lateral: only weakly actuated by torques (sin of steering): small.
    smc.k: [1.5, 0.5, 1.0]
    # Boundary-layer widths Phi_n (eq. 45), [m/s, m/s, rad/s]. Inside the layer the law is linear with
    # bandwidth K/Phi: vx 5 1/s, yaw 20 1/s (0.1 of the 200 Hz sample rate, above the yaw lag, below
    # the motor/wheel-slip dynamics), lateral 1 1/s.
    smc.phi: [0.3, 0.5, 0.05]
    # Integral term of the yaw sliding surface (beyond eq. 41), 1/s:
    # S_3 = (r - r_ref) + lambda * int(r - r_ref) dt, i.e. the heading error relative to the
    # reference model. Eq. 41's S_3 = r - r_ref leaves, inside the boundary layer, whatever
    # heading error the fault transient made before detection: in straight-line (rr -> 0 at
    # 27 m/s) 0.002 rad, 0.48 m of drift after 8 s. lambda = 1 brings the heading back with
    # ~1 s time constant (poles -lambda and -K3/Phi3 = -20 1/s). 0 gives the paper's surface.
    smc.yaw_integral_gain_1ps: 1.0
    # Anti-windup: |lambda * int(r - r_ref) dt| is clamped to this, rad/s.
    smc.yaw_integral_limit_radps: 0.05
    # Filter time constant of the dirty derivative of the measured wheel speeds used for the
    # I_w * omega_dot terms of the equivalent control (eq. 44), s. 20 ms: 4 samples, rejects noise.
    smc.wheel_accel_tau_s: 0.02
    # Complementary filter on the measured vx used by the longitudinal surface, s: vx_f follows the
    # integral of (ax + vy r) and is pulled to the measured vx with this time constant. The GPS/INS
    # speed noise (0.05 m/s) times the layer gain K/Phi would otherwise put ~0.5 of control signal of
    # sample-to-sample jitter on every wheel, and the diagnosis (eq. 33, 18) assumes slowly varying u.
    smc.speed_filter_tau_s: 0.1
    # First-order low-pass on the drift estimate f_hat of the equivalent control, s. f_hat is built
    # from measured slip angles: the steering-sensor noise (0.0005 rad) alone moves the front
    # lateral force by ~27 N and the yaw term by ~0.04 rad/s^2, i.e. +-0.2 of control signal of
    # left/right jitter. 30 ms is short against the yaw response (~0.1 s) and removes most of it.
    smc.drift_filter_tau_s: 0.03
    # Include the model terms of eq. 44 (drag, F_Y-hat, wheel inertia, rolling) in v (bool).
    smc.equivalent_control: true

    # ---- control allocation, eq. 46 -------------------------------------------------------------
    # Axis weights Q = diag(q) on the normalised axes [ax*M, ay*M, yaw_acc*Iz/l_s] / (k0/R_eff), i.e.
    # every axis expressed as a wheel-force equivalent. Priority yaw > longitudinal > lateral (-).
    alloc.q: [1.0, 0.01, 4.0]
    # Control-effort weight b (eq. 46) in the same normalised units (-). Keeps the Hessian positive
    # definite when a column of B vanishes (a dead wheel) or two rows align, and picks the
    # least-effort split in B's null space (equal split when healthy). Cost: a demand along an axis
    # with curvature lambda is met to lambda/(lambda + b): ax (lambda = 4) to 99.75 %, the SMC closes
    # the rest. 0.01 rather than 0.001 because ADMM converges with the Hessian's condition number:
    # at 0.001 OSQP left u up to 0.2 off the exact optimum along the flat null-space direction.
    alloc.b: 0.01
    # Lower control bound, control-signal units (paper: 0, no braking). Negative = regenerative
    # braking allowed; clipped to the vehicle's u_min.
    alloc.u_min: 0.0
    # Friction-aware per-wheel bounds |k_hat u| <= R_eff * margin * sqrt((mu Fz)^2 - Fy^2) (bool).
    alloc.friction_bounds: true
    # Share of the friction circle a wheel may use (-).
    alloc.friction_margin: 0.95
    # Floor of the longitudinal share of the friction circle, so a wheel at its lateral limit keeps
    # some traction (-). Conservative: Fy-hat from the nominal model can exceed the true force.
    alloc.min_long_share: 0.3
    # An axis whose effectiveness row fell below this fraction of the fault-free row is given up
    # (weight 0) (-).
    alloc.reach_tol: 0.05
    # Gram-Schmidt test in priority order (yaw, longitudinal, lateral): an axis whose row has less
    # than this fraction left after projection onto the higher-priority rows cannot be reached
    # independently and is down-weighted by priority_downweight (-).
    alloc.coupling_tol: 0.1
    alloc.priority_downweight: 0.001
    # Clip the demand to the per-axis attainable range of the box (PX4-style) before solving (bool).
    alloc.clip_to_attainable: true
    # Smallest gain estimate used to convert a torque bound to a control bound, fraction of k0 (-).
    alloc.gain_floor_frac: 0.05
    # The QP is solved by OSQP (ADMM), set up once and warm-started. Tolerances in normalised
    # units (control signal ~ 0..10): 1e-10 puts u within 1e-4 of the exact optimum (measured
    # below 3.5e-5 on 10,000 random feasible problems, the cross-check against the exact active-set
    # oracle in src/fourwia_eval/test); 1e-6 left up to 0.36 there. Iterations cap: warm-started
    # closed-loop cycles need 44 on average, 85 at most; random cases up to the cap (0.15 us per
    # iteration: 1.5 ms, inside the 5 ms period; the one capped case ends 'solved inaccurate', still
    # within 1.5e-5). Polish stays off: it prints to stdout on every solve; adaptive rho on a fixed
    # interval (not OSQP's time-based one) for repeatable runs.
    alloc.osqp.eps_abs: 1.0e-10
    alloc.osqp.eps_rel: 1.0e-10
    alloc.osqp.max_iter: 10000
    alloc.osqp.rho: 1.0
    alloc.osqp.adaptive_rho_interval: 25
    alloc.osqp.check_termination: 5

    # ---- use of the diagnosis -------------------------------------------------------------------
    # Time constant of the filter on the gain estimate of a flagged wheel before it enters B, s.
    # Eq. 33 divides by u_i and is noisy; 50 ms settles within the paper's reaction time.
    diag.k_filter_tau_s: 0.05
    # The same filter for a falling estimate, s (0 = taken at once). Asymmetric on purpose: a
    # flagged wheel believed stronger than it is makes the allocation lean on it and turns the car
    # where the other side may not turn it back (both left motors dead, straight line: 6.5 m of
    # drift while k_hat fell from 6 to 0 N m per u through the 50 ms filter); believed weaker,
    # it only leaves a little torque to the SMC's feedback.
    diag.k_fall_tau_s: 0.0
    # Gain estimates are clipped to [0, k_max_frac * k0] before use (-).
    diag.k_max_frac: 1.0
    # Lower bound on the control signal of a flagged wheel (control-signal units), mode ftc only.
    # Eq. 33 divides by u: a wheel the allocation stops using is no longer 'excited' and its gain
    # estimate freezes at whatever it was when flagged (in j-turn k_hat_rr passes ~0 during the
    # estimator transient before settling at 0.3 k0 about 1 s later). Holding 1.0 (30 N m
    # commanded, above the diagnosis' 20 N m excitation floor) keeps the estimate converging; the
    # allocation accounts for whatever that wheel really delivers through k_hat in B.
    diag.probe_u: 1.0
    # How long after the flag the probe bound is held, s: long enough for k_hat to settle (~1.2 s
    # in j-turn), short so that a forced torque never lasts where it cannot be compensated (e.g.
    # both wheels of one side lost, when the only safe yaw-neutral command is to stop pushing).
    diag.probe_window_s: 2.0
    # Yaw guard, multiples of smc.phi[2] (-): while |S_3| > guard * Phi_3 (the yaw loop outside its
    # boundary layer; normal runs peak at 0.36) the probe lets go of its wheels for the rest of
    # their windows and the gain estimate of a flagged wheel may fall but not rise: a wheel that
    # delivers more than B believes (a mistaken flag, an estimate too high) turns the car where
    # the other wheels may not turn it back. The probe also lets go of a wheel the diagnosis calls
    # healthy (a withdrawn flag). See controller.py.
    diag.yaw_guard: 0.6

    # ---- open-loop baseline: speed-following driver (equal split) ------------------------------
    # Proportional gain of the driver on the speed error, m/s^2 per m/s (1/s): 1.0 = a relaxed human.
    driver.speed_gain_1ps: 1.0

    # ---- path feedback: heading and lateral offset on the yaw-rate reference (fourwia_ftc/path_feedback.py)
    # Correct the yaw-rate reference by the heading and lateral offset of the GPS/INS pose from the
    # intended pose (reference heading integrated from r_ref, the car's own velocity along it)
    # (bool). Beyond the paper: the SMC's yaw surface leaves a constant heading error under a
    # persistent yaw disturbance (a motor fault below the detectable bound), i.e. a lateral drift
    # that grows with distance (straight line, rr x0.8 undetected: 0.43 m without, see the README).
    # Only ftc and no-reconfig use it (open-loop has no yaw control).
    path.feedback: true
    # k_psi of r_c = -(k_psi e_psi + omega_n^2 e_y / v), 1/s, and omega_n^2, 1/s^2: the outer loop
    # s^2 + k_psi s + omega_n^2 (omega_n 0.6 rad/s, damping 1.0), slower than the SMC's yaw
    # integral (1 1/s) and boundary layer (20 1/s) it runs on.
    path.heading_gain_1ps: 1.2
    path.lateral_gain_1ps2: 0.36
    # Bound on the correction, rad/s: 0.03 rad/s at 27 m/s is 0.8 m/s^2 of lateral acceleration,
    # a correction a driver barely feels; the friction limit of the reference applies on top.
    path.correction_limit_radps: 0.03
    # The reference is moved so that the errors never exceed these (no wind-up when the car
    # cannot follow; the loop forgets what lies beyond), rad and m.
    path.heading_error_limit_rad: 0.03
    path.lateral_error_limit_m: 1.0
    # Speed floor of the 1/v of the lateral term, m/s.
    path.v_min_mps: 5.0
    # Complementary pose filter: gyro and velocities integrated, pulled to the GPS/INS pose with
    # this time constant, s. Default sensor noise (0.02 m, 0.002 rad) then leaves ~1 mm and 0.1 mrad.
    path.pose_filter_tau_s: 0.5
    # For this long after a (re)start the intended pose follows the filtered pose (no correction),
    # so that it is anchored on an average of the pose noise rather than on one sample, s.
    path.settle_s: 1.0
