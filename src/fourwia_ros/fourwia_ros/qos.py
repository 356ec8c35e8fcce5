"""The QoS profiles of the fourwia graph, in one place so that every node agrees.

* :data:`SENSOR_QOS` for wheel_states, odom, imu, driver/reference, wheel_torque_cmd,
  truth/plant, controller/status: RELIABLE, VOLATILE, KEEP_LAST 100. The loop is on one host,
  where reliability costs nothing measurable; lockstep must lose nothing, and a recorder must get
  every message published. The publisher's depth is what a slow reliable reader can fall behind
  before it loses samples (0.5 s at 200 Hz); the control nodes never act on a backlog: they pair
  by stamp and drop what is older than the newest complete sample.
* :data:`OUTPUT_QOS`: what the nodes *publish* those streams with: TRANSIENT_LOCAL, KEEP_LAST
  1000. A reliable KEEP_LAST writer overwrites what a reader has not acknowledged yet once its
  depth is full, so the writer's depth is the slack of every slow reliable reader: with 100, a
  monitor descheduled for ~0.1 s in a 5x-real-time lockstep run (about 1000 messages a second
  per topic) lost a message on several topics at once (measured with one extra busy process
  per core); with 1000 none was lost. The control nodes subscribe VOLATILE (SENSOR_QOS) and so
  never get history (a restarted node does not act on old samples); a recorder or monitor
  subscribes TRANSIENT_LOCAL (:data:`RECORD_QOS`) and gets the samples published in the moment
  between its reader matching the writer and the writer matching the reader (DDS discovery is
  two one-way matches): without it the first messages of a run were seen lost to the monitor.
* :data:`RECORD_QOS`: what recorders and monitors subscribe with: RELIABLE, TRANSIENT_LOCAL,
  KEEP_LAST 1000.
* :data:`DIAGNOSIS_QOS` for fault_diagnosis: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1000 (the
  writer's slack, as OUTPUT_QOS): every estimate reaches the controller (which pairs it by
  stamp: depth 1 would let a newer estimate overwrite one not yet delivered), and a
  late-joining controller gets the newest at once.
* :data:`LATCHED_QOS` for plant/done: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1 (as nav2 latches
  poses).
* :data:`DIAGNOSTICS_QOS` for ``/diagnostics``: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 10. The
  standard aggregators subscribe volatile, which matches; a recorder subscribing transient local
  also gets the 1 Hz reports a node sent before discovery matched it (seen: 1.4-2.4 s with
  LOCALHOST discovery).
* :data:`CLOCK_QOS` for ``/clock``: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1000, as OUTPUT_QOS:
  rclpy's time source subscribes best effort, volatile, depth 1 (matches, takes the newest); a
  recorder subscribes reliable transient local and gets every tick (with depth 1 a recorder lost
  17 of 801 ticks).
* :data:`TF_QOS` for ``/tf``: RELIABLE, VOLATILE, KEEP_LAST 100, as tf2's broadcaster and
  listener use it (a transform is only worth its stamp: no history for late joiners). A reader
  must ask volatile: a transient-local request (RECORD_QOS) does not match this offer (seen:
  Fast DDS reports the incompatible DURABILITY and delivers nothing); the recorder adapts.
* :data:`TF_STATIC_QOS` for ``/tf_static`` (and ``robot_description`` uses LATCHED_QOS, the
  same): RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1, as tf2's static broadcaster: a late listener
  gets the fixed frames at once.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def _reliable(depth: int, durability: DurabilityPolicy) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


SENSOR_QOS = _reliable(100, DurabilityPolicy.VOLATILE)
OUTPUT_QOS = _reliable(1000, DurabilityPolicy.TRANSIENT_LOCAL)
RECORD_QOS = _reliable(1000, DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSIS_QOS = _reliable(1000, DurabilityPolicy.TRANSIENT_LOCAL)
LATCHED_QOS = _reliable(1, DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS_QOS = _reliable(10, DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_QOS = _reliable(1000, DurabilityPolicy.TRANSIENT_LOCAL)
TF_QOS = _reliable(100, DurabilityPolicy.VOLATILE)
TF_STATIC_QOS = _reliable(1, DurabilityPolicy.TRANSIENT_LOCAL)
