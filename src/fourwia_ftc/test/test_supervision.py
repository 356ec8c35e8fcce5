"""The controller's supervision logic of the ftc core: fault memory, sample/diagnosis pairing and
the safe command (what controller_node and the in-process loop both run)."""

import math

import numpy as np
import pytest

from fourwia_ftc.controller import FaultTolerantController
from fourwia_ftc.fault_memory import FaultMemory
from fourwia_ftc.pairing import DiagnosisPairing
from fourwia_ftc.safe_command import SafeCommand
from fourwia_model.actuators import SafeRamp
from fourwia_model.contracts import DiagnosisOutput, SensorSample

K0 = 30.0


def diag(t_s, faulty=(False,) * 4, excited=(True,) * 4, k_hat=(K0,) * 4, e_k=(0.0,) * 4,
         isolated=-1) -> DiagnosisOutput:
    z = np.zeros(4)
    return DiagnosisOutput(
        t_s=t_s, mu_hat=np.full(4, 0.8), k_hat=np.array(k_hat, dtype=float), phi_nm=z.copy(),
        e_k=np.array(e_k, dtype=float), threshold=np.full(4, 0.2),
        faulty=np.array(faulty, dtype=bool), excited=np.array(excited, dtype=bool),
        omega_hat_radps=z.copy(), isolated_wheel=isolated, detection_time_s=math.nan)


# ------------------------------------------------------------------ fault memory
def test_memory_passes_a_normal_diagnosis_unchanged():
    mem = FaultMemory(0.5)
    d = diag(0.0)
    assert mem.apply(d) == (d, []) and mem.apply(d)[0] is d
    rr = diag(0.1, faulty=(False, False, False, True), k_hat=(K0, K0, K0, 2.0), isolated=3)
    out, events = mem.apply(rr)
    assert out is rr and events == [] and mem.remembered == {3: 2.0}


def test_memory_keeps_a_fault_a_restarted_diagnosis_forgot_and_ignores_other_flags():
    mem = FaultMemory(0.5)
    mem.apply(diag(0.0, faulty=(False, False, False, True), k_hat=(K0, K0, K0, 2.0), isolated=3))
    fresh = diag(0.005, excited=(False,) * 4)
    out, events = mem.apply(fresh)
    assert list(out.faulty) == [False, False, False, True] and out.k_hat[3] == 2.0
    assert out.isolated_wheel == 3 and mem.reprobe and mem.forgotten
    assert [e.key for e in events] == ['forgot']
    assert not fresh.faulty[3] and fresh.k_hat[3] == K0           # the input is not modified
    assert mem.take_reprobe() and not mem.take_reprobe()   # consumed once
    out, events = mem.apply(diag(0.01, faulty=(False, True, False, False), isolated=1,
                                 e_k=(0.0, -0.5, 0.0, -0.9)))
    assert list(out.faulty) == [False, False, False, True] and out.isolated_wheel == 3
    assert [e.key for e in events] == ['ignored'] and not mem.reprobe   # said once
    out, _ = mem.apply(diag(0.015, faulty=(False, False, False, True), k_hat=(K0, K0, K0, 0.5),
                            isolated=3, e_k=(0.0, 0.0, 0.0, -0.98)))
    assert mem.remembered == {3: 0.5} and not mem.forgotten


def test_memory_clears_only_after_a_healthy_verdict_for_clear_s():
    mem = FaultMemory(0.5)
    mem.apply(diag(0.0, faulty=(True, False, False, False), k_hat=(9.0, K0, K0, K0),
                   isolated=0))
    t = 0.0
    for _ in range(200):                        # not excited: still remembered
        t += 0.005
        assert mem.apply(diag(t, excited=(False, True, True, True)))[0].faulty[0]
    for _ in range(200):                        # excited, beyond the threshold
        t += 0.005
        assert mem.apply(diag(t, e_k=(-0.6, 0.0, 0.0, 0.0)))[0].faulty[0]
    t_healthy = t + 0.005
    while True:
        t += 0.005
        out, events = mem.apply(diag(t))
        if not out.faulty[0]:
            break
        assert t - t_healthy < 0.5 + 1e-9
    assert t - t_healthy == pytest.approx(0.5, abs=0.006)
    assert mem.remembered == {} and [e.key for e in events] == ['cleared0']


def test_memory_refuses_a_negative_clear_time():
    with pytest.raises(ValueError):
        FaultMemory(-1.0)


# ------------------------------------------------------------------ pairing
def sample(t_s) -> SensorSample:
    return SensorSample(t_s=t_s, omega_radps=np.full(4, 20.0), vx_mps=6.0)


def test_lockstep_waits_for_the_previous_samples_diagnosis():
    p = DiagnosisPairing(lockstep=True)
    assert p.queue(0, sample(0.0), (6.0, 0.0), 10.0) is None
    assert p.ready()                              # the first sample has no predecessor
    first = p.pop()
    assert first.prev_ns is None and p.diagnosis_for(first) is None
    d0 = diag(0.0)
    assert not p.add_diagnosis(0, d0)             # nobody waits for it
    p.queue(5, sample(0.005), (6.0, 0.0), 10.0)
    assert p.ready() and p.diagnosis_for(p.pending) is d0
    p.pop()
    p.queue(10, sample(0.01), (6.0, 0.0), 10.0)
    assert not p.ready()                          # the diagnosis of stamp 5 is not here yet
    assert not p.overdue(11.0, 2.0) and p.overdue(12.5, 2.0)
    d1 = diag(0.005)
    assert p.add_diagnosis(5, d1) and p.ready()
    assert p.diagnosis_for(p.pop()) is d1 and p.pending is None


def test_a_newer_sample_sends_the_waiting_one_on_and_realtime_never_waits():
    p = DiagnosisPairing(lockstep=True)
    p.queue(0, sample(0.0), (6.0, 0.0), 0.0)
    p.pop()
    p.queue(5, sample(0.005), (6.0, 0.0), 0.0)
    older = p.queue(10, sample(0.01), (6.0, 0.0), 0.0)
    assert older.t_ns == 5 and p.pending.t_ns == 10 and p.pending.prev_ns == 5
    rt = DiagnosisPairing(lockstep=False)
    rt.add_diagnosis(100, diag(0.1))
    rt.queue(5, sample(0.005), (6.0, 0.0), 0.0)
    rt.pop()
    rt.queue(10, sample(0.01), (6.0, 0.0), 0.0)
    assert rt.ready() and rt.diagnosis_for(rt.pending).t_s == 0.1   # the newest there is


def test_pairing_keeps_the_last_diagnoses_and_the_newest():
    p = DiagnosisPairing(lockstep=True, keep=3)
    for k in range(6):
        p.add_diagnosis(k, diag(0.001 * k))
    assert list(p.diagnoses) == [3, 4, 5] and p.newest_ns == 5 and p.latest.t_s == 0.005
    p.add_diagnosis(2, diag(0.0001))              # an old one arriving late
    assert p.latest.t_s == 0.005 and p.newest_ns == 5
    # an invalid sample is answered with the newest diagnosis, whatever it was paired with
    p.queue(6, None, (0.0, 0.0), 0.0, 'invalid odom')
    assert p.ready() and p.diagnosis_for(p.pending).t_s == 0.005


# ------------------------------------------------------------------ safe command
def test_safe_command_holds_then_ramps_and_counts_episodes(params, tire, config):
    ctrl = FaultTolerantController(params, tire, config)
    safe = SafeCommand(SafeRamp(2000.0, 0.05), params.k0)
    out, entered = safe.output(ctrl, 1.0, 1.0, 'no good command yet')
    assert entered and out.safe_mode and list(out.torque_cmd_nm) == [0.0] * 4
    safe.leave()
    torque = np.array([100.0, 100.0, 50.0, 0.0])
    safe.sent(2.0, torque, safe=False)
    safe.sent(2.01, np.zeros(4), safe=True)       # a safe command is not held
    out, entered = safe.output(ctrl, 2.04, 2.04, 'invalid imu')
    assert entered and np.array_equal(out.torque_cmd_nm, torque)
    assert np.array_equal(out.u, torque / params.k0)
    out, entered = safe.output(ctrl, 2.07, 2.07, 'invalid imu')
    assert not entered and out.fallback == 'invalid imu'
    np.testing.assert_allclose(out.torque_cmd_nm, [60.0, 60.0, 10.0, 0.0], atol=1e-9)
    assert safe.entries == 2 and safe.cycles == 3 and safe.active
    assert safe.leave() and not safe.leave()


def test_memory_remembers_two_wheels_flagged_together_and_keeps_both_on_a_restart():
    mem = FaultMemory(0.5)
    both = diag(0.0, faulty=(True, False, True, False), k_hat=(1.0, K0, 2.0, K0), isolated=0,
                e_k=(-0.97, 0.0, -0.93, 0.0))
    out, events = mem.apply(both)
    assert out is both and events == [] and mem.remembered == {0: 1.0, 2: 2.0}
    out, events = mem.apply(diag(0.005, excited=(False,) * 4))          # restarted: no flags
    assert list(out.faulty) == [True, False, True, False]
    assert list(out.k_hat) == [1.0, K0, 2.0, K0] and mem.reprobe
    # a restarted diagnosis that flags a third wheel before finding the two again: not used
    out, events = mem.apply(diag(0.01, faulty=(False, True, False, False), isolated=1,
                                 e_k=(-0.9, -0.5, -0.9, 0.0)))
    assert list(out.faulty) == [True, False, True, False] and 'ignored' in [e.key for e in events]
    # found again, one after the other: both kept, the third never remembered
    mem.apply(diag(0.015, faulty=(True, False, False, False), k_hat=(0.5, K0, K0, K0),
                   e_k=(-0.98, 0.0, -0.9, 0.0), isolated=0))
    out, _ = mem.apply(diag(0.02, faulty=(True, False, True, False), k_hat=(0.5, K0, 0.4, K0),
                            e_k=(-0.98, 0.0, -0.98, 0.0), isolated=0))
    assert mem.remembered == {0: 0.5, 2: 0.4} and not mem.forgotten


def test_memory_a_withdrawn_flag_does_not_block_the_real_faults_and_is_cleared():
    """The diagnosis flags fr by mistake, then withdraws it (healthy verdict) and flags fl + rl:
    the two are used at once, fr is held only for clear_s and with its live k_hat, and it is not
    re-probed."""
    mem = FaultMemory(0.5)
    mem.apply(diag(0.0, faulty=(False, True, False, False), k_hat=(K0, 4.0, K0, K0), isolated=1,
                   e_k=(0.0, -0.8, 0.0, 0.0)))
    t = 0.005
    out, events = mem.apply(diag(t, faulty=(True, False, True, False),
                                 k_hat=(0.3, 29.0, 0.2, K0), e_k=(-0.99, -0.03, -0.99, 0.0),
                                 isolated=0))
    assert list(out.faulty) == [True, True, True, False]
    assert out.k_hat[1] == 29.0 and out.k_hat[0] == 0.3 and out.k_hat[2] == 0.2
    keys = [e.key for e in events]
    assert 'withdrawn1' in keys and 'ignored' not in keys and 'forgot' not in keys
    assert not mem.reprobe and not mem.forgotten
    while 1 in mem.remembered:
        t += 0.005
        out, events = mem.apply(diag(t, faulty=(True, False, True, False),
                                     k_hat=(0.3, 29.5, 0.2, K0),
                                     e_k=(-0.99, -0.02, -0.99, 0.0), isolated=0))
        assert t < 0.52
    assert t == pytest.approx(0.505, abs=0.006)
    assert list(out.faulty) == [True, False, True, False] and 'cleared1' in [e.key for e in events]
    assert set(mem.remembered) == {0, 2}
