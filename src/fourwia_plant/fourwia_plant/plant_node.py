"""plant_node: the simulated vehicle on the ROS graph (placeholder until the node-graph issue)."""

from rclpy.node import Node

from fourwia_plant.base_node import run_node


class PlantNode(Node):
    """Declares the plant's parameters and spins."""

    def __init__(self) -> None:
        super().__init__('plant_node')
        self.declare_parameter('scenario', 'j-turn')
        self.declare_parameter('rate_hz', 200.0)
        self.get_logger().info('plant_node up')


def main(args=None) -> int:
    return run_node(PlantNode, args)
