# Evaluation truth of the simulated plant. For recording and scoring only: no estimator or
# controller subscribes to it.

# header.stamp: simulation time of the sample (s).
std_msgs/Header header
# Simulation time of this sample, s (equals header.stamp in lockstep; in realtime the stamp is
# wall-clock time and this is the plant's own integration time).
float64 sim_time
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
# True pose in the odom frame: x (m), y (m), yaw (rad).
float64 x
float64 y
float64 yaw
# True body velocities: vx (m/s), vy (m/s), yaw rate (rad/s, positive counter-clockwise).
float64 vx
float64 vy
float64 yaw_rate
# True wheel speeds, rad/s.
float64[4] omega
# Road-wheel angle applied by the plant this period (driver steering incl. correction), rad.
float64 road_wheel_angle
