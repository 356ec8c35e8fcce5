"""A bag recorded before wheel_states carried the applied torque is re-diagnosed with the old
pairing (diagnosis_node applied_source previous_command); a new one with the applied torque."""

from __future__ import annotations

from types import SimpleNamespace

from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from fourwia_bringup.rediagnose import legacy_pairing_needed


class _Reader:
    def __init__(self, *messages: JointState) -> None:
        self.items = [SimpleNamespace(data=serialize_message(m)) for m in messages]
        self.asked: list = []

    def messages(self, topics):
        self.asked.append(list(topics))
        yield from self.items


def _wheels(effort: list) -> JointState:
    return JointState(name=['wheel_fl', 'wheel_fr', 'wheel_rl', 'wheel_rr', 'front_steer'],
                      position=[0.0] * 5, velocity=[1.0] * 4 + [0.0], effort=effort)


def test_a_bag_without_effort_needs_the_old_pairing():
    reader = _Reader(_wheels([]))
    assert legacy_pairing_needed(reader)
    assert reader.asked == [['/wheel_states']]


def test_a_bag_with_effort_does_not():
    assert not legacy_pairing_needed(_Reader(_wheels([90.0, 90.0, 90.0, 90.0, float('nan')])))
    assert not legacy_pairing_needed(_Reader())      # no samples at all: nothing to decide
