# What the driver asks for, one sample: the speed to hold and the steering to follow.

# header.stamp: time of the sample (s); header.frame_id: "base_link".
std_msgs/Header header
# Desired longitudinal speed, m/s.
float64 desired_speed
# Front road-wheel angle commanded by the driver (scenario steering plus corrective steering), rad,
# positive to the left (ISO 8855).
float64 road_wheel_angle
# The corrective part of road_wheel_angle (paper eq. 47), rad; 0 while the driver does not correct.
float64 corrective_angle
