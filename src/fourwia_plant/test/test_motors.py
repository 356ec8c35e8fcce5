import numpy as np
import pytest

from fourwia_plant.motors import Fault, FaultSchedule, parse_fault, parse_faults


def test_step_fault():
    f = parse_fault('rr:0.3@2.3')
    assert (f.wheel, f.factor, f.onset_s, f.shape) == (3, 0.3, 2.3, 'step')
    sched = FaultSchedule([f])
    assert np.allclose(sched.gains(2.29, 30.0), 30.0)
    assert np.allclose(sched.gains(2.3, 30.0), [30.0, 30.0, 30.0, 9.0])


def test_ramp_fault():
    sched = parse_faults('rl:0.6@3:ramp:1.0')
    assert sched.gains(3.0, 30.0)[2] == pytest.approx(30.0)
    assert sched.gains(3.5, 30.0)[2] == pytest.approx(24.0)
    assert sched.gains(5.0, 30.0)[2] == pytest.approx(18.0)


def test_intermittent_fault():
    sched = parse_faults('fl:0@1:intermittent:0.4:0.25')
    assert sched.gains(1.05, 30.0)[0] == 0.0  # first 0.1 s of each 0.4 s period faulty
    assert sched.gains(1.2, 30.0)[0] == 30.0
    assert sched.gains(1.41, 30.0)[0] == 0.0
    assert sched.gains(0.5, 30.0)[0] == 30.0


def test_multiple_faults_and_text_round_trip():
    sched = parse_faults('rr:0.5@1, rr:0.5@2, fl:0@3')
    assert np.allclose(sched.gains(2.5, 30.0), [30.0, 30.0, 30.0, 7.5])
    assert sched.first_onset_s() == 1.0
    again = parse_faults(sched.to_string())
    assert np.allclose(again.gains(3.5, 30.0), sched.gains(3.5, 30.0))
    assert parse_faults('none').faults == [] and parse_faults(None).faults == []
    assert FaultSchedule().first_onset_s() is None


def test_per_wheel_nominal_gains():
    sched = parse_faults('fr:0.5@0')
    assert np.allclose(sched.gains(1.0, [30.0, 20.0, 30.0, 30.0]), [30.0, 10.0, 30.0, 30.0])


@pytest.mark.parametrize('spec', ['xx:0.3@2', 'rr:abc@2', 'rr:0.3', 'rr:-0.1@2', 'rr:0.3@2:ramp',
                                  'rr:0.3@2:ramp:0', 'rr:0.3@2:wobble:1', 'rr:0.3@-1',
                                  'rr:0.3@2:intermittent:0.5:2'])
def test_bad_specs_raise(spec):
    with pytest.raises(ValueError):
        parse_fault(spec)


def test_bad_fault_fields_raise():
    with pytest.raises(ValueError):
        Fault(4, 0.5, 1.0)
    with pytest.raises(ValueError):
        FaultSchedule().add('rr:0@1')
