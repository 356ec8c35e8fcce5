# Status of the fault-tolerant controller (paper Sec. 4), one control cycle.

# header.stamp: stamp of the state sample this cycle answers (s).
std_msgs/Header header
# Controller mode: "ftc", "no-reconfig" or "open-loop".
string mode
# References [vx (m/s), vy (m/s), yaw rate (rad/s)] from the reference model.
float64[3] reference
# Sliding surfaces S_n = x_n - x_nr (eq. 41): [m/s, m/s, rad/s].
float64[3] sliding_surface
# Virtual control v (eq. 44): demanded [longitudinal accel (m/s^2), lateral accel (m/s^2),
# yaw accel (rad/s^2)] from the wheel torques.
float64[3] virtual_control
# Achieved B U for the allocated command, same units as virtual_control.
float64[3] achieved
# Weighted allocation residual |Q^(1/2) (v - B U)|, same units as virtual_control.
float64 allocation_residual
# Control gains used in B, N m per unit of control signal, fl, fr, rl, rr.
float64[4] gains_used
# Solver iterations of this cycle (0 when no solver ran).
int32 solver_iterations
# Solver wall time of this cycle, s.
float64 solve_time
# Empty when the solver's answer was used; otherwise the reason the fallback command was sent.
string fallback
# True when the inputs were stale and the safe command was sent.
bool safe_mode
# Age of the newest diagnosis used, s (inf if none yet).
float64 diagnosis_age
