"""fourwia_ros: the rclpy glue every fourwia node uses: node base, QoS profiles, /diagnostics
helpers, wire codecs (message <-> core types, raw CDR), the input gate and stamp sync.
Depends on fourwia_model and the message packages only."""
