import math

import pytest

from fourwia_model import WHEELS
from fourwia_model.params import (
    VehicleParams,
    config_dir,
    load_vehicle_params,
    read_param_file,
    with_overrides,
)


def test_wheel_order():
    assert WHEELS == ('fl', 'fr', 'rl', 'rr')


def test_yaml_matches_paper_table1():
    p = load_vehicle_params()
    assert p.m_sprung_kg == 600.0 and p.m_unsprung_kg == 45.0
    assert p.mass_kg == pytest.approx(780.0)
    assert (p.i_w_kgm2, p.r_eff_m, p.l_s_m, p.l_f_m, p.l_r_m, p.k0) == (3.0, 0.33, 0.7, 0.8, 0.8,
                                                                          30.0)
    assert p.torque_max_nm == pytest.approx(p.k0 * p.u_max)
    assert p == VehicleParams()  # dataclass defaults mirror the YAML


def test_every_yaml_value_is_commented():
    import glob

    plant = config_dir('fourwia_plant')
    paths = (glob.glob(config_dir() + '/*.yaml') + glob.glob(plant + '/*.yaml')
             + glob.glob(plant + '/scenarios/*.yaml'))
    assert len(paths) == 9
    for path in paths:
        for line in open(path, encoding='utf-8'):
            stripped = line.strip()
            if ':' in stripped and not stripped.startswith(('#', 'description:')) \
                    and not stripped.endswith(':'):
                assert '#' in stripped, f'{path}: value without comment: {line!r}'


def test_wheel_positions():
    p = VehicleParams()
    assert p.wheel_x_m == (0.8, 0.8, -0.8, -0.8)
    assert p.wheel_y_m == (0.7, -0.7, 0.7, -0.7)


@pytest.mark.parametrize('change', [
    {'m_sprung_kg': -1.0}, {'i_z_kgm2': 0.0}, {'r_eff_m': math.nan}, {'h_cg_m': math.inf},
    {'u_max': -1.0}, {'roll_a': -0.01}, {'lat_transfer_front_share': 1.5}, {'k0': 'x'},
])
def test_bad_params_raise(change):
    with pytest.raises(ValueError):
        with_overrides(VehicleParams(), **change)


def test_overrides_and_unknown_key():
    assert load_vehicle_params(overrides={'k0': 25.0}).k0 == 25.0
    with pytest.raises(ValueError, match='unknown'):
        load_vehicle_params(overrides={'no_such': 1.0})


def test_read_param_file_rejects_non_ros_file(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('just: a dict\n')
    with pytest.raises(ValueError):
        read_param_file(str(bad))
    flat = tmp_path / 'ok.yaml'
    flat.write_text('/**:\n  ros__parameters:\n    a:\n      b: 1.0\n')
    assert read_param_file(str(flat)) == {'a.b': 1.0}
