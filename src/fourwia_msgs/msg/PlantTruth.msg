# Evaluation truth of the simulated plant. For recording and scoring only: no estimator or
# controller subscribes to it.

# header.stamp: simulation time of the sample (s).
std_msgs/Header header
# True motor/driver control gain per wheel (fl, fr, rl, rr), N m per unit of control signal.
float64[4] k
# True tire-road friction coefficient, dimensionless.
float64 mu
# Actual motor torque per wheel, N m.
float64[4] torque
# True longitudinal tire force per wheel (wheel frame), N.
float64[4] fx
# True lateral tire force per wheel (wheel frame), N.
float64[4] fy
# True normal load per wheel, N.
float64[4] fz
