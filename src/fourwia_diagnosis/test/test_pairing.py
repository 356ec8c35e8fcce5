"""The sample / command pairing core (what diagnosis_node runs): order, first sample, give-up."""

import numpy as np

from fourwia_diagnosis.pairing import MAX_COMMANDS, CommandPairing


def test_each_sample_gets_the_command_applied_before_it():
    p = CommandPairing()
    p.add_sample(10, 'a', now_s=0.0)
    first = p.pop_ready(0.0)
    assert [(x.t_ns, x.sample, x.prev_ns) for x in first] == [(10, 'a', None)]
    assert first[0].u.tolist() == [0.0] * 4              # nothing was applied before it
    p.add_command(10, np.full(4, 2.0))
    p.add_sample(20, 'b', now_s=1.0)
    p.add_command(20, np.full(4, 3.0))
    ready = p.pop_ready(1.5)
    assert [(x.t_ns, x.u.tolist(), x.prev_ns) for x in ready] == [(20, [2.0] * 4, 10)]
    assert ready[0].waited_s == 0.5
    assert p.newest_cmd_ns == 20 and not p.pending


def test_a_sample_waits_for_its_command_then_goes_in_order():
    p = CommandPairing()
    p.add_sample(10, 'a')
    p.pop_ready()
    p.add_sample(20, 'b', now_s=0.0)
    assert p.pop_ready(0.0, max_wait_s=1.0) == []        # command 10 not here: waits
    p.add_command(10, np.ones(4))
    assert [x.t_ns for x in p.pop_ready(0.1, max_wait_s=1.0)] == [20]


def test_missing_command_is_given_up_realtime_on_a_newer_sample_lockstep_on_timeout():
    for max_wait, newer, now, expected in ((None, True, 0.0, 'missing_command'),
                                           (None, False, 9.0, None),
                                           (1.0, True, 0.5, None),
                                           (1.0, False, 1.5, 'missing_command')):
        p = CommandPairing()
        p.add_sample(10, 'a')
        p.pop_ready()
        p.add_sample(20, 'b', now_s=0.0)
        if newer:
            p.add_sample(30, 'c', now_s=0.0)
        out = p.pop_ready(now, max_wait)
        if expected is None:
            assert out == []
        else:
            assert out[0].t_ns == 20 and out[0].sample is None and out[0].reason == expected
            assert out[0].prev_ns == 10


def test_unusable_sample_is_answered_with_its_reason_and_commands_are_bounded():
    p = CommandPairing()
    p.add_sample(10, None, 'invalid imu')
    out = p.pop_ready()
    assert out[0].sample is None and out[0].reason == 'invalid imu'
    for k in range(MAX_COMMANDS + 5):
        p.add_command(k, np.zeros(4))
    assert len(p.commands) == MAX_COMMANDS and next(iter(p.commands)) == 5


def test_applied_control_is_what_the_sample_says_or_a_reason():
    from fourwia_diagnosis.pairing import applied_control
    from fourwia_model.contracts import SensorSample

    k0, lo, hi = 30.0, 0.0, 10.0
    s = SensorSample(0.005, applied_torque_nm=np.array([30.0, 60.0, -3.0, 600.0]))
    u, why = applied_control(s, k0, lo, hi)
    assert why == '' and list(u) == [1.0, 2.0, 0.0, 10.0]     # clipped as the drivers clip
    for torque, kind in ((None, 'applied_missing'), (np.zeros(3), 'applied_bad_length'),
                         (np.zeros(0), 'applied_bad_length'),
                         (np.array([1.0, np.nan, 1.0, 1.0]), 'applied_unknown'),
                         (np.array([1.0, np.inf, 1.0, 1.0]), 'applied_unknown')):
        u, why = applied_control(SensorSample(0.005, applied_torque_nm=torque), k0, lo, hi)
        assert u is None and why == kind, kind
