# Vehicle parameters of the fourwia 4WIA electric vehicle (SI units).
# Shared by plant, diagnosis and controller (nominal values); keyed '/**' like every fourwia
# parameter file, so the section applies to a node whatever its name or namespace.
# Paper = Wang & Wang, "Fault-Tolerant Control for Electric Ground Vehicles With
# Independently-Actuated In-Wheel Motors", ASME JDSMC 2012, Table 1 and Sec. 2.
/**:
  ros__parameters:
    vehicle:
      m_sprung_kg: 600.0        # kg, sprung mass (paper Table 1)
      m_unsprung_kg: 45.0       # kg per corner: in-wheel motor + wheel + tire (paper Table 1); total 780 kg
      i_z_kgm2: 590.0           # kg m^2, yaw inertia (paper leaves open): four 45 kg corners as point masses
                                # at (+-0.8, +-0.7) m give 4*45*(0.8^2+0.7^2) = 203 kg m^2; sprung 600 kg as a
                                # uniform 2.4 m x 1.4 m plate gives 600*(2.4^2+1.4^2)/12 = 386 kg m^2; sum ~590
      i_w_kgm2: 3.0             # kg m^2, wheel spin inertia incl. motor rotor (paper Table 1)
      r_eff_m: 0.33             # m, effective rolling radius (paper Table 1)
      l_s_m: 0.7                # m, half track (paper Table 1)
      l_f_m: 0.8                # m, CG to front axle (paper Table 1)
      l_r_m: 0.8                # m, CG to rear axle (paper Table 1)
      h_cg_m: 0.5               # m, CG height (paper leaves open): typical small passenger car 0.45-0.55 m
      k0: 30.0                  # Nm per unit control signal, nominal motor gain T = k*u (paper eq. 4, Sec. 5.1.2)
      aero_drag_coeff: 0.43     # N s^2/m^2, F_drag = c*vx^2 with c = 0.5*rho*Cd*A = 0.5*1.2*0.40*1.8 (small
                                # car: Cd 0.40, frontal area 1.8 m^2, air 1.2 kg/m^3); paper's C_d in eq. 1
      roll_a: 0.0136            # -, eq. 12 constant rolling-resistance coefficient (Wong, Theory of Ground
                                # Vehicles: radial-ply passenger tire f_r = 0.0136 + 0.40e-7 V^2, V in km/h)
      roll_b: 5.18e-7           # s^2/m^2, eq. 12 speed term: Wong's 0.40e-7 (km/h)^-2 converted to SI
                                # (x 3.6^2); the paper's "order 1e-8" matches the km/h form
      u_min: 0.0                # -, lower control-signal limit: drive only (paper Sec. 4.2, u_min = 0)
      u_max: 10.0               # -, upper control-signal limit: torque limit k0*u_max = 300 Nm per wheel
                                # (in-wheel motor class of a small 4WIA prototype; mu*Fz*R ~ 500 Nm at mu 0.8)
      motor_tau_s: 0.01         # s, first-order motor torque response (paper eq. 4 neglects it; 10 ms is a
                                # typical PMSM drive torque-loop response); 0 = instantaneous
      g_mps2: 9.81              # m/s^2, gravity
      lat_transfer_front_share: 0.5   # -, share of lateral load transfer carried by the front axle (roll
                                      # stiffness distribution; 0.5 = symmetric car, keeps it neutral-steer)
