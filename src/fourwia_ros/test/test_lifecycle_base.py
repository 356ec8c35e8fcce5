"""FourwiaNode's lifecycle, in-process: hooks per transition, a refused parameter failing
configure with the reason, what cleanup releases, a second configure, the lifecycle status."""

from __future__ import annotations

import os

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
import pytest
import rclpy
from rclpy.context import Context
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from std_msgs.msg import Bool

from fourwia_ros.base_node import FourwiaNode
from fourwia_ros.params import ParameterError
from fourwia_ros.qos import LATCHED_QOS


@pytest.fixture
def ctx():
    context = Context()
    rclpy.init(context=context, domain_id=1 + (os.getpid() + 41) % 200)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


class Hooked(FourwiaNode):
    """A node whose hooks record what they did."""

    def configure(self) -> None:
        self.calls.append('configure')
        self.gain = self.param('gain', 1.0, 'a gain, -', lo=0.0)
        self.pub = self.create_publisher(Bool, 'hooked_out', LATCHED_QOS)
        self.create_timer(10.0, lambda: None)
        self.add_on_set_parameters_callback(self.refuse_all)

    def refuse_all(self, params):
        from rcl_interfaces.msg import SetParametersResult
        return SetParametersResult(successful=False, reason='fixed while configured')

    def activate(self) -> None:
        self.calls.append('activate')

    def deactivate(self) -> None:
        self.calls.append('deactivate')

    def release(self) -> None:
        self.calls.append('release')


def make(ctx, **params):
    Hooked.calls = []
    overrides = [Parameter(k, value=v) for k, v in {'autostart': False, **params}.items()]
    node = Hooked('hooked', context=ctx, parameter_overrides=overrides)
    node.statuses = []
    node.publish = lambda pub, msg: node.statuses.append(msg) \
        if isinstance(msg, DiagnosticArray) else None
    return node


def last_status(node) -> dict:
    status = node.statuses[-1].status[0]
    assert status.name == 'fourwia/lifecycle/hooked' and status.hardware_id == 'hooked'
    return {kv.key: kv.value for kv in status.values}


def test_a_refused_value_fails_configure_and_a_corrected_one_passes(ctx):
    node = make(ctx, gain=-2.0)
    try:
        assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert node._state_machine.current_state[1] == 'unconfigured'
        assert node.last_error == 'gain = -2.0 is below 0.0'
        values = last_status(node)
        assert values['state'] == 'unconfigured' and values['last_result'] == 'failure'
        assert values['last_error'] == 'gain = -2.0 is below 0.0'
        assert node.statuses[-1].status[0].level == b'\x02'
        assert node.count_publishers('/hooked_out') == 0     # nothing left behind
    finally:
        node.destroy_node()
    node = make(ctx, gain=2.0)
    try:
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert node.gain == 2.0 and node.last_error == ''
        assert last_status(node)['state'] == 'inactive'
    finally:
        node.destroy_node()


def test_cleanup_releases_what_configure_made_and_configure_again_reads_the_value(ctx):
    node = make(ctx)
    try:
        base = {'pub': set(node.publishers), 'timer': set(node.timers)}
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert len(set(node.publishers) - base['pub']) == 1
        assert len(set(node.timers) - base['timer']) == 1
        # configured: its own parameter callback refuses changes
        assert not node.set_parameters([Parameter('gain', value=3.0)])[0].successful
        node.trigger_activate()
        assert node.lifecycle_active
        node.trigger_deactivate()
        assert not node.lifecycle_active
        node.trigger_cleanup()
        assert set(node.publishers) == base['pub'] and set(node.timers) == base['timer']
        assert node.calls == ['configure', 'activate', 'deactivate', 'release']
        # unconfigured: the callback is gone, the value may change, configure reads it
        assert node.set_parameters([Parameter('gain', value=3.0)])[0].successful
        assert not node.set_parameters([Parameter('gain', value=-1.0)])[0].successful
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert node.gain == 3.0
        node.trigger_activate()
        node.trigger_shutdown()       # from active: deactivated, then released
        assert node.finalized
        assert node.calls[-3:] == ['activate', 'deactivate', 'release']
        assert last_status(node)['state'] == 'finalized'
    finally:
        node.destroy_node()


def test_autostart_runs_both_transitions_or_raises_the_reason(ctx):
    Hooked.calls = []
    node = Hooked('hooked', context=ctx)
    try:
        assert node.lifecycle_active and Hooked.calls == ['configure', 'activate']
    finally:
        node.destroy_node()
    with pytest.raises(ParameterError, match='gain = -1.0 is below 0.0'):
        Hooked('hooked', context=ctx, parameter_overrides=[Parameter('gain', value=-1.0)])


def test_an_impossible_transition_is_answered_false(ctx):
    node = make(ctx)
    try:
        request = ChangeState.Request(transition=Transition(id=Transition.TRANSITION_ACTIVATE))
        response = node._service_change_state.callback(request, ChangeState.Response())
        assert not response.success
        assert node._state_machine.current_state[1] == 'unconfigured'
        assert last_status(node)['last_result'] == 'refused'
        assert 'not possible from unconfigured' in node.last_error
    finally:
        node.destroy_node()
