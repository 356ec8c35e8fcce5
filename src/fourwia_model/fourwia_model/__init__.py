"""fourwia_model: what the onboard nodes and the simulator share, pure Python (no rclpy, no
message packages): nominal parameters and their loader, the tire model, the one kinematics
(eqs. 3, 6-9, load transfer), the sample and diagnosis contract types, actuator conversions.
"""

WHEELS = ('fl', 'fr', 'rl', 'rr')
"""Wheel order used everywhere: front-left, front-right, rear-left, rear-right (index 0..3)."""

__all__ = ['WHEELS']
