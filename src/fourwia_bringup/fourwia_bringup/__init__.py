"""fourwia_bringup: the graph as processes, recording, replay and reports."""
