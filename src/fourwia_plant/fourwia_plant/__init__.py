"""fourwia_plant: the 4WIA electric vehicle (parameters, tire, vehicle, motors, sensors, driver).

The pure-Python core imports no rclpy; the node lives in plant_node.py.
"""

WHEELS = ('fl', 'fr', 'rl', 'rr')
"""Wheel order used everywhere: front-left, front-right, rear-left, rear-right (index 0..3)."""

__all__ = ['WHEELS']
