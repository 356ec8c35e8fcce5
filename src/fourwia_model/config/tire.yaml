# Tire model: Pacejka Magic Formula (paper eq. 10) scaled by the friction coefficient mu,
# combined slip by normalised slip (friction ellipse never exceeded). SI units; slip ratio in -,
# slip angle in rad. Shared by plant (truth) and diagnosis/controller (nominal model).
# B values are given at the reference friction mu_ref; for another mu the peak is D = mu*Fz and
# B = B_ref*mu_ref/mu, so the initial slopes B*C*D (slip and cornering stiffness) do not depend on mu:
# this is the usual MF practice of computing B = K/(C*D) from a load-dependent stiffness K, and it
# makes curves for different mu merge at small slip (paper Fig. 2).
/**:
  ros__parameters:
    tire:
      mu_ref: 1.0               # -, friction at which the B values below apply (dry asphalt)
      mu_min_shape: 0.05        # -, lower bound of mu used only in B = B_ref*mu_ref/mu (keeps B finite
                                # at mu -> 0; D = mu*Fz still goes to 0)
      longitudinal:
        B: 12.0                 # -, stiffness factor at mu_ref: slip stiffness B*C = 19.8 Fz per unit slip
                                # (37.9 kN at the 1913 N static corner load; typical 15-25 Fz)
        C: 1.65                 # -, shape factor, typical longitudinal value (Pacejka & Bakker 1993)
        E: 0.0                  # -, curvature factor; 0 keeps the rising branch concave, so dFx/dmu > 0
        D_scale: 1.0            # -, peak = D_scale*mu*Fz
      lateral:
        B: 9.0                  # -, per rad at mu_ref: cornering stiffness B*C = 14.4 Fz per rad
                                # (27.5 kN/rad at 1913 N, small passenger-car tire), peak at 9.5 deg (mu 1)
        C: 1.6                  # -, shape factor (sliding value sin(C*pi/2) = 0.95 of peak)
        E: 0.0                  # -, curvature factor
        D_scale: 1.0            # -, peak = D_scale*mu*Fz
