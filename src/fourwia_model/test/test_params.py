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


# ------------------------------------------------ one loader, one key style ('/**:')
# Each loader path: (loader, file body of a valid '/**' file, what the loaded object shows).
def _controller(path):
    from fourwia_ftc.config import load_controller_config
    return load_controller_config(path).smc_k


def _diagnosis(path):
    from fourwia_diagnosis.config import load_diagnosis_config
    return load_diagnosis_config(path).d0_n


def _scenario(path):
    from fourwia_plant.scenarios import load_scenario
    return load_scenario(path).mu


def _sensors(path):
    from fourwia_plant.sensors import load_sensor_model
    return load_sensor_model(path).rate_hz


def _tire(path):
    from fourwia_model.tire import load_tire_model
    return load_tire_model(path).b_long


def _vehicle(path):
    return load_vehicle_params(path).k0


LOADERS = {
    'vehicle': (_vehicle, 'vehicle:\n      k0: 25.0\n', 25.0),
    'tire': (_tire, 'tire:\n      longitudinal:\n        B: 11.0\n', 11.0),
    'sensors': (_sensors, 'sensors:\n      preset: perfect\n      rate_hz: 100.0\n', 100.0),
    'scenario': (_scenario, 'scenario:\n      name: x\n      mu: 0.5\n      v0_mps: 1.0\n'
                 '      duration_s: 1.0\n', 0.5),
    'diagnosis': (_diagnosis, 'model:\n      d0_n: 40.0\n', 40.0),
    'controller': (_controller, 'smc.k: [2.0, 0.5, 1.0]\n', (2.0, 0.5, 1.0)),
}


@pytest.mark.parametrize('name', sorted(LOADERS))
def test_loader_reads_wildcard_section(tmp_path, name):
    load, body, expected = LOADERS[name]
    path = tmp_path / f'{name}.yaml'
    path.write_text('/**:\n  ros__parameters:\n    ' + body)
    assert load(str(path)) == expected


@pytest.mark.parametrize('name', sorted(LOADERS))
def test_loader_refuses_node_name_section(tmp_path, name):
    # Decision: a node-name section is refused, not ignored: ROS would apply it only to a node of
    # exactly that name (not once namespaced) and the pure core cannot know which node it is.
    load, body, _ = LOADERS[name]
    path = tmp_path / f'{name}.yaml'
    path.write_text('/some_node:\n  ros__parameters:\n    ' + body)
    with pytest.raises(ValueError, match=r"'/some_node' is keyed by a node name.*'/\*\*:'") as err:
        load(str(path))
    assert str(path) in str(err.value)
    # also beside a '/**' section: it would silently apply to that node only under ROS
    path.write_text('/**:\n  ros__parameters:\n    ' + body
                    + '/some_node:\n  ros__parameters:\n    ' + body)
    with pytest.raises(ValueError, match='keyed by a node name'):
        load(str(path))


@pytest.mark.parametrize('name', sorted(LOADERS))
@pytest.mark.parametrize('text', ['/**:\n  params:\n    a: 1\n', '/**:\n  ros__parameters:\n',
                                  '/**: 3\n', 'vehicle:\n  k0: 30.0\n', '- a\n', ''])
def test_loader_refuses_file_without_ros_parameters(tmp_path, name, text):
    load = LOADERS[name][0]
    path = tmp_path / f'{name}.yaml'
    path.write_text(text)
    with pytest.raises(ValueError, match='ros__parameters') as err:
        load(str(path))
    assert str(path) in str(err.value)


def test_packaged_files_all_keyed_wildcard():
    import glob

    import yaml

    paths = [p for pkg in ('fourwia_model', 'fourwia_plant', 'fourwia_diagnosis', 'fourwia_ftc')
             for p in glob.glob(config_dir(pkg) + '/**/*.yaml', recursive=True)]
    assert len(paths) == 11
    for path in paths:
        with open(path, encoding='utf-8') as handle:
            assert list(yaml.safe_load(handle)) == ['/**'], path
        assert read_param_file(path)


def test_config_dir_is_the_installed_share_or_the_source_tree(monkeypatch):
    import os

    src = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
        os.path.realpath(__file__)))), 'fourwia_model', 'config')
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    assert config_dir() == src
    assert os.path.isfile(os.path.join(src, 'vehicle.yaml'))
    monkeypatch.setenv('AMENT_PREFIX_PATH', os.path.dirname(src))  # set, package not on it
    assert config_dir() == src
