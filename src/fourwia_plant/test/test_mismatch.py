"""Plant-side tire mismatch and wheel-speed sensor faults (fourwia_plant.mismatch)."""

import math

import numpy as np
import pytest

from fourwia_model.tire import load_tire_model
from fourwia_plant.mismatch import (
    SensorFault,
    SensorFaultInjector,
    parse_plant_tire,
    parse_sensor_fault,
    parse_sensor_faults,
    plant_tires,
)
from fourwia_plant.scenarios import load_scenario
from fourwia_plant.sim import PlantSim


def test_factors_per_axle_multiply():
    f = parse_plant_tire('B=0.9,front.B=0.9,rear.D=1.2')
    assert f['front']['B'] == pytest.approx(0.81) and f['rear']['B'] == pytest.approx(0.9)
    assert f['rear']['D'] == pytest.approx(1.2) and f['front']['D'] == 1.0
    assert parse_plant_tire(None) == parse_plant_tire('nominal') == parse_plant_tire('')


@pytest.mark.parametrize('spec', ['B', 'X=1', 'middle.B=1', 'B=0', 'B=-1', 'B=nan', 'B=x',
                                  'C=1.3'])
def test_bad_tire_spec_is_refused(spec):
    with pytest.raises(ValueError):
        plant_tires(spec, load_tire_model())      # C 1.65 x 1.3 leaves (1, 2)


@pytest.mark.parametrize('key,attrs', [('B', ('b_long', 'b_lat')), ('C', ('c_long', 'c_lat')),
                                       ('D', ('d_scale_long', 'd_scale_lat'))])
def test_scaled_coefficients_and_stiffness(key, attrs):
    nominal = load_tire_model()
    front, rear = plant_tires(f'rear.{key}=1.1', nominal)
    for a in attrs:
        assert getattr(front, a) == getattr(nominal, a)
        assert getattr(rear, a) == pytest.approx(1.1 * getattr(nominal, a))
    # B, C and D each scale the small-slip stiffness B C D
    assert rear.slip_stiffness_per_fz == pytest.approx(1.1 * nominal.slip_stiffness_per_fz)


def test_sim_uses_the_scaled_tire_per_axle():
    scn = load_scenario('straight-line')
    nominal = load_tire_model()
    front, rear = plant_tires('rear.B=1.2', nominal)
    sim = PlantSim(scn, tire=front, tire_rear=rear)
    assert sim.vehicle.tire_rear.b_long == pytest.approx(1.2 * nominal.b_long)
    assert sim.vehicle.tire.b_long == nominal.b_long


def test_sensor_fault_spec_round_trip_and_refusals():
    for spec in ('rr:bias:1.5@3', 'fl:scale:1.05@0', 'rl:stuck:hold@2', 'fr:stuck:20@1',
                 'rr:dropout:0.2@1'):
        assert parse_sensor_fault(spec).spec == spec
    for bad in ('rr:bias@3', 'xx:bias:1@3', 'rr:wobble:1@3', 'rr:dropout:0@1',
                'rr:dropout:1.5@1', 'rr:scale:0@1', 'rr:bias:1@-1', 'rr:bias:nan@1'):
        with pytest.raises(ValueError):
            parse_sensor_fault(bad)
    assert parse_sensor_faults(['none']) == [] and len(parse_sensor_faults('rr:bias:1@1,'
                                                                           'fl:bias:1@1')) == 2


def test_injector_kinds():
    omega = np.array([10.0, 20.0, 30.0, 40.0])
    inj = SensorFaultInjector([SensorFault(0, 'bias', 1.5, 1.0), SensorFault(1, 'scale', 0.5, 1.0),
                               SensorFault(2, 'stuck', math.nan, 1.0),
                               SensorFault(3, 'dropout', 1.0, 1.0)])
    assert np.array_equal(inj.apply(0.5, omega), omega)            # before the onset
    out = inj.apply(1.0, omega)
    assert out.tolist() == [11.5, 10.0, 30.0, 0.0]
    out = inj.apply(1.1, omega + 5.0)
    assert out[2] == 30.0                                          # held at its onset value
    assert omega.tolist() == [10.0, 20.0, 30.0, 40.0]              # input not modified


def test_dropout_draws_do_not_change_the_sensor_noise():
    scn = load_scenario('straight-line')
    a = PlantSim(scn, rng_seed=3)
    b = PlantSim(scn, rng_seed=3, sensor_faults=['rr:dropout:0.5@0.1'])
    for _ in range(100):
        sa, sb = a.step(np.full(4, 2.0)), b.step(np.full(4, 2.0))
        assert sa.vx_mps == sb.vx_mps and sa.omega_radps[0] == sb.omega_radps[0]
        assert sb.omega_radps[3] in (0.0, sa.omega_radps[3])
