"""controller_node: placeholder until the node-graph issue."""

from rclpy.node import Node

from fourwia_plant.base_node import run_node


class ControllerNode(Node):
    """Declares its parameters and spins."""

    def __init__(self) -> None:
        super().__init__('controller_node')
        self.declare_parameter('rate_hz', 200.0)
        self.get_logger().info('controller_node up')


def main(args=None) -> int:
    return run_node(ControllerNode, args)
