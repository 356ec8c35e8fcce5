# Output of the four per-wheel fault estimators (paper Sec. 3), one sample.
# Arrays are indexed by wheel in the order fl, fr, rl, rr.

# header.stamp: stamp of the sensor sample this estimate answers (s, sim or wall clock).
# header.frame_id: "base_link".
std_msgs/Header header

# Tire-road friction coefficient estimate per wheel (eq. 24), dimensionless, kept in [mu_min, mu_max].
float64[4] mu_hat
# Friction value used for the gain estimates (eq. 33): from the three estimates that agree best,
# the one of the wheel with the largest slip. Dimensionless.
float64 mu_bar
# Motor/driver control gain estimate per wheel (eq. 33), N m per unit of control signal.
float64[4] k_hat
# Nominal control gain per wheel k0, N m per unit of control signal.
float64[4] k_nominal
# Adaptive term of the wheel-speed observer (eq. 13, 17), N m.
float64[4] phi
# Normalised gain error e_k = (k_hat - k0) / k0 (eq. 34), dimensionless.
float64[4] e_k
# Healthy-wheel bound on |e_k|: 2 R_eff d0 / T0 (eq. 36), dimensionless.
float64[4] threshold
# Smallest detectable |k - k0| / k0 at this torque: 4 R_eff d0 / T0 (eq. 39), dimensionless.
float64[4] detectable
# Observer estimate of the wheel angular speed, rad/s.
float64[4] omega_hat
# True while the fault decision for this wheel says "faulty" (debounced, latched; see the package README).
bool[4] faulty
# True while torque and slip are large enough to tell; false means "cannot tell": the fault flag
# is then neither raised nor cleared.
bool[4] excited
# True while the inputs of this sample were usable (finite, fresh); false: estimates are held.
bool inputs_valid
# Index of the isolated faulty wheel (0..3 in fl, fr, rl, rr order), or -1 for none.
int8 isolated_wheel
# Time at which the isolated wheel's fault was first declared, s (same clock as header.stamp); 0 if none.
float64 detection_time

# --- beyond the paper (see the fourwia_diagnosis module docstrings) ---
# True where the friction estimate is backed by enough slip: R |dFx/dmu| >= the configured floor.
# False: mu_hat is the last value the law reached, not a measurement of the road ("not observable").
bool[4] mu_observable
# Common tire-stiffness factor kappa of the diagnoser's tire model (1 = nominal tire), dimensionless.
float64 stiffness_factor
# True once the wheel-speed sensor of this wheel was found faulty (latched): its motor is then
# "cannot tell" (excited false, never faulty) and it is left out of what the wheels share.
bool[4] sensor_fault
# Which check found it: SENSOR_OK (none), SENSOR_STEP (a jump no torque can cause: bias, scale,
# dropout), SENSOR_FROZEN (stuck reading while the others change or the car's speed changed),
# SENSOR_IMPLAUSIBLE (slip below -0.5 while driving).
uint8[4] sensor_fault_kind
uint8 SENSOR_OK = 0
uint8 SENSOR_STEP = 1
uint8 SENSOR_FROZEN = 2
uint8 SENSOR_IMPLAUSIBLE = 3
