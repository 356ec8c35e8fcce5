"""fourwia_can: the vehicle's CAN (DBC, E2E codec, input supervision, command path) and
can_bridge_node, which puts the vehicle on the ROS graph in place of the simulated plant."""
