"""fourwia_bringup.launchfile and launch/fourwia.launch.yaml (no graph: files and command lines).

* the subset: what is read, what is refused (the key, the node and the line named);
* substitutions, conditions, types and the command line as launch_ros orders it;
* the package's launch file: installed where ``ros2 launch`` looks, its parameter defaults are
  the nodes' own defaults (the nodes built in a subprocess report what they declared);
* bringup's command lines from the file pass every parameter value the command lines of
  ded5a21 (before the launch file, ``data/node_commands_ded5a21.json``) passed, with the same
  text; what they add is each node's own default.
"""

from __future__ import annotations

import functools
import json
import os
from pathlib import Path
import subprocess
import sys

from ament_index_python.packages import get_package_share_directory
import pytest
import yaml

from fourwia_bringup import launchfile, options
from fourwia_bringup.launchfile import LaunchFileError
from fourwia_model.params import read_param_file
from fourwia_plant.scenarios import load_scenario

HERE = Path(__file__).resolve().parent
SOURCE_LAUNCH = HERE.parent / 'launch' / 'fourwia.launch.yaml'
GOLDEN = HERE / 'data' / 'node_commands_ded5a21.json'


def _file(tmp_path: Path, text: str) -> str:
    path = tmp_path / 'x.launch.yaml'
    path.write_text(text)
    return str(path)


NODE = """launch:
- arg: {name: ns, default: ''}
- node:
    pkg: fourwia_plant
    exec: plant_node
    name: plant_node
    namespace: $(var ns)
"""


def test_an_unknown_key_of_a_node_is_refused_naming_key_node_and_line(tmp_path):
    path = _file(tmp_path, NODE + '    output: screen\n')
    with pytest.raises(LaunchFileError) as err:
        launchfile.read(path)
    text = str(err.value)
    assert "key 'output'" in text and "node 'plant_node'" in text, text
    assert f'{path}:8:' in text, text
    assert 'allowed: pkg, exec, name, namespace' in text


@pytest.mark.parametrize('extra, words', [
    ('- group: {}\n', ["entity 'group'", ':8:']),
    ('- include: {file: a.launch.yaml}\n', ["entity 'include'"]),
    ('- arg: {name: x, default: a, scope: global}\n', ["key 'scope'", 'arg']),
    ('- node: {pkg: p, exec: e, param: [{name: a, value: 1, unit: m}]}\n', ["key 'unit'"]),
    ('- node: {pkg: p, exec: e, param: [{name: a, param: [{name: b, value: 1}]}]}\n',
     ["key 'param'", 'a param of node']),
    ('- node: {pkg: p, exec: e, remap: [{from: a, to: b, when: x}]}\n', ["key 'when'"]),
    ('- node: {pkg: p, exec: e, ros_args: "-p a:=1"}\n', ["key 'ros_args'", "node 'e'"]),
    ('- arg: {name: n, default: 200.0}\n', ['must be a string']),
    ('- arg: {name: ns, default: b}\n', ['declared twice']),
])
def test_keys_and_entities_outside_the_subset_are_refused(tmp_path, extra, words):
    with pytest.raises(LaunchFileError) as err:
        launchfile.read(_file(tmp_path, NODE + extra))
    for word in words:
        assert word in str(err.value), str(err.value)


@pytest.mark.parametrize('text, given, words', [
    (NODE.replace('$(var ns)', '$(env HOME)'), {}, ['$(env ...) is outside the subset']),
    (NODE.replace('$(var ns)', '$(var nope)'), {}, ['$(var nope)', 'declared before']),
    (NODE.replace('$(var ns)', '$(var ns'), {}, ['not closed']),
    (NODE, {'colour': 'red'}, ["unknown launch argument(s) ['colour']"]),
    (NODE.replace("default: ''", 'description: d'), {}, ["'ns' has no default"]),
    (NODE, {'ns': '1car'}, ["node 'plant_node'", "'1car' is not a valid name token"]),
    (NODE, {'ns': 'a//b'}, ['not a valid name token']),
    (NODE.replace('name: plant_node', 'name: plant-node'), {}, ['not a valid node name']),
    (NODE + '    if: yes please\n', {}, ["condition 'yes please' is not one of"]),
    (NODE + '    if: "true"\n    unless: "false"\n', {}, ['cannot both be given']),
    (NODE + '    param: [{name: a, value: x, type: float}]\n', {}, ["'x' is not a float"]),
    (NODE + '    param: [{name: a, value: x, type: yaml}]\n', {}, ["type 'yaml' is outside"]),
    (NODE + '    param: [{from: /no/such/file.yaml}]\n', {}, ['does not exist']),
    ('launch:\n- arg: {name: v, default: a, choice: [value: a, value: b]}\n', {'v': 'c'},
     ["'c' is not one of ['a', 'b']"]),
])
def test_bad_substitutions_arguments_names_and_values_are_refused(tmp_path, text, given, words):
    with pytest.raises(LaunchFileError) as err:
        launchfile.load(_file(tmp_path, text), given)
    for word in words:
        assert word in str(err.value), str(err.value)


def test_a_file_that_is_not_a_launch_list_is_refused(tmp_path):
    for text in ('nodes: []\n', 'launch: {arg: x}\n', 'launch:\n- arg: {name: a}\n  node: {}\n'):
        with pytest.raises(LaunchFileError):
            launchfile.read(_file(tmp_path, text))


def test_substitutions_types_conditions_and_the_command_line(tmp_path):
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    a: 1.0\n')
    text = f"""launch:
- arg: {{name: mode, default: fast}}
- arg: {{name: rate, default: '200.0'}}
- arg: {{name: prefix, default: $(var mode)_x}}
- arg: {{name: file, default: {params}}}
- node:
    pkg: pkg_a
    exec: exe_a
    name: a_node
    namespace: fleet/car1
    if: $(equals $(var mode) fast)
    param:
    - {{name: rate_hz, value: $(var rate)}}
    - from: $(var file)
    - {{name: count, value: $(var rate), type: float}}
    - {{name: label, value: $(var prefix)}}
    - {{name: flag, value: $(not-equals $(var rate) 200), type: bool}}
    - {{name: empty, value: ''}}
    - {{name: literal, value: false}}
    - {{name: share, value: $(find-pkg-share pkg_a)/config}}
    remap:
    - {{from: /clock, to: $(var prefix)/clock}}
- node: {{pkg: pkg_b, exec: exe_b, unless: $(equals $(var mode) fast)}}
"""
    path = _file(tmp_path, text)
    nodes = launchfile.load(path, find_share=lambda pkg: f'/share/{pkg}')
    assert [n.executable for n in nodes] == ['exe_a']
    node = nodes[0]
    assert node.namespace == '/fleet/car1' and node.fully_qualified_name == '/fleet/car1/a_node'
    assert node.params == {'rate_hz': 200.0, 'count': 200.0, 'label': 'fast_x', 'flag': False,
                           'empty': '', 'literal': False, 'share': '/share/pkg_a/config'}
    assert node.params_files == [str(params)]
    assert node.ros_args() == [
        '--ros-args', '-r', '__node:=a_node', '-r', '__ns:=/fleet/car1',
        '-p', 'rate_hz:=200.0', '--params-file', str(params), '-p', 'count:=200.0',
        '-p', 'label:=fast_x', '-p', 'flag:=false', '-p', "empty:=''", '-p', 'literal:=false',
        '-p', 'share:=/share/pkg_a/config', '-r', '/clock:=fast_x/clock']
    other = launchfile.load(path, {'mode': 'slow'}, find_share=lambda pkg: '/s')
    assert [(n.executable, n.name, n.namespace) for n in other] == [('exe_b', None, '/')]
    assert other[0].ros_args() == ['--ros-args']


def test_values_equals_and_names_follow_ros_rules():
    for text in ('', 'true', 'null', '1.5', 'j-turn', 'rr:0@2.3,fl:0.5@3', "it's", ' x', '[1]'):
        assert yaml.safe_load(launchfile.format_value(text)) == text or text == '' and \
            launchfile.format_value(text) == "''"
    assert launchfile.format_value(True) == 'true' and launchfile.format_value(0.5) == '0.5'
    assert launchfile.convert('1', 'bool', 'x') is True
    assert launchfile.convert('0.80', None, 'x') == 0.8
    assert launchfile.convert('', None, 'x') == ''
    assert launchfile.equals('True', '1') and launchfile.equals('1.0', '1')
    assert not launchfile.equals('sim', 'can') and launchfile.equals('can', 'can')
    assert launchfile.normalize_namespace('') == '/' == launchfile.normalize_namespace('/')
    assert launchfile.normalize_namespace('car1') == '/car1'
    assert launchfile.normalize_namespace('/fleet/car1/') == '/fleet/car1'
    for bad in ('1car', 'car-1', '/a//b', '~/x', 'a b'):
        with pytest.raises(LaunchFileError):
            launchfile.normalize_namespace(bad)
    assert launchfile.qualify('wheel_states', '/car1') == '/car1/wheel_states'
    assert launchfile.qualify('/clock', '/car1') == '/clock'
    assert launchfile.qualify('odom', '/') == '/odom'


# ------------------------------------------------------------------ the package's launch file

def test_the_launch_file_is_installed_where_ros2_launch_looks_and_reads():
    installed = Path(get_package_share_directory('fourwia_bringup')) / 'launch' / \
        'fourwia.launch.yaml'
    assert Path(options.launch_file_path()) == installed
    assert installed.read_text() == SOURCE_LAUNCH.read_text()   # rebuilt: scripts/setup.sh
    sim = launchfile.load(str(installed), {'scenario': 'j-turn'})
    assert [n.name for n in sim] == ['plant_node', 'diagnosis_node', 'controller_node']
    can = launchfile.load(str(installed), {'vehicle': 'can', 'clock': 'realtime'})
    assert [n.name for n in can] == ['can_vehicle', 'can_bridge_node', 'diagnosis_node',
                                     'controller_node']
    for node in sim + can:   # every config file it gives is keyed /**: (read_param_file checks)
        for path in node.params_files:
            assert read_param_file(path)


_PROBE = r"""
import json, sys
import rclpy
from fourwia_can.can_bridge_node import CanBridgeNode
from fourwia_diagnosis.diagnosis_node import DiagnosisNode
from fourwia_ftc.controller_node import ControllerNode
from fourwia_plant.can_vehicle_node import CanVehicleNode
from fourwia_plant.plant_node import PlantNode
out = {}
for exe, cls, args in (('plant_node', PlantNode, []), ('diagnosis_node', DiagnosisNode, []),
                       ('controller_node', ControllerNode, []),
                       ('can_bridge_node', CanBridgeNode, []),
                       ('can_vehicle', CanVehicleNode, ['-p', 'clock_mode:=realtime'])):
    rclpy.init(args=['probe', '--ros-args', *args], domain_id=int(sys.argv[1]))
    node = cls()
    out[exe] = {'name': node.get_name(),
                'params': {n: node.get_parameter(n).value for n in node._parameters}}
    node.destroy_node()
    rclpy.shutdown()
print(json.dumps(out, default=list))
"""


@functools.lru_cache(maxsize=1)
def _node_defaults() -> dict:
    """executable -> {'name': default node name, 'params': declared name -> default value}."""
    domain = 1 + int(os.environ.get('FOURWIA_TEST_DOMAIN_BASE', os.getpid())) % 200
    done = subprocess.run([sys.executable, '-c', _PROBE, str(domain)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


# Where the launch file's defaults differ from a node's on purpose.
GRAPH_CHOICES = {('diagnosis_node', 'use_sim_time'): True,   # the lockstep clock
                 ('controller_node', 'use_sim_time'): True,
                 ('can_vehicle', 'clock_mode'): 'realtime'}  # given: it refuses lockstep


def _same(a, b) -> bool:
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return list(a) == list(b)
    return a == b


def test_launch_defaults_and_parameter_files_are_the_nodes_own_defaults():
    defaults = _node_defaults()
    nodes = {n.executable: n for n in launchfile.load(str(SOURCE_LAUNCH))}
    nodes.update({n.executable: n for n in launchfile.load(
        str(SOURCE_LAUNCH), {'vehicle': 'can', 'clock': 'realtime'})
        if n.executable.startswith('can_')})
    assert set(nodes) == set(defaults)
    for exe, node in nodes.items():
        declared = defaults[exe]['params']
        assert node.name == defaults[exe]['name']
        for name, value in node.params.items():
            assert name in declared, f'{exe}: {name} is not a parameter of the node'
            want = GRAPH_CHOICES.get((exe, name), declared[name])
            assert _same(value, want), (exe, name, value, declared[name])
        for path in node.params_files:
            for name, value in read_param_file(path).items():
                assert name in declared, f'{exe}: {path}: {name} is not a parameter of the node'
                assert _same(value, declared[name]), (exe, path, name, value, declared[name])


def _split(args: list[str]) -> tuple[dict[str, str], list[str], list[tuple[str, str]]]:
    """(-p NAME -> TEXT, --params-file paths, -r (from, to)) of a --ros-args list."""
    assert args[0] == '--ros-args'
    params, files, remaps = {}, [], []
    for flag, item in zip(args[1::2], args[2::2]):
        if flag == '-p':
            name, value = item.split(':=', 1)
            params[name] = value
        elif flag == '--params-file':
            files.append(item)
        else:
            assert flag == '-r', args
            remaps.append(tuple(item.split(':=', 1)))
    return params, files, remaps


def test_default_runs_pass_the_parameter_values_they_always_did():
    """Every option set of the golden file: the same nodes, every -p of ded5a21 with the same
    text, and only the nodes' own defaults beside them (parameter files the nodes read their
    defaults from, the default node name, /clock on /clock), but for ``autostart: false`` on
    every node (bringup's lifecycle manager brings them up)."""
    defaults = _node_defaults()
    golden = json.loads(GOLDEN.read_text())
    assert len(golden['cases']) >= 10
    for case in golden['cases']:
        opts = options.build_parser().parse_args(case['argv'])
        options.validate(opts)
        new = options.node_commands(opts, load_scenario(opts.scenario))
        assert [c[:3] for c in new] == [tuple(c[:3]) for c in case['commands']], case['argv']
        for (name, _, exe, args), old in zip(new, case['commands']):
            old_params, old_files, old_remaps = _split(old[3])
            assert not old_files and not old_remaps
            params, files, remaps = _split(args)
            if 'can' in case['argv'] and name == 'controller_node':
                # deliberate since ded5a21: --vehicle can keeps the path feedback on (the
                # GNSS/INS pose comes on CAN: issue 12)
                assert old_params.pop('path.feedback') == 'false'
                assert params.get('path.feedback', 'true') == 'true'
            assert params.items() >= old_params.items(), (case['argv'], name)
            declared = defaults[exe]['params']
            # bringup now manages every node (lifecycle): autostart false for all, not only
            # for the plant as at ded5a21
            assert params.get('autostart') == 'false', (case['argv'], name)
            for key in params.keys() - old_params.keys() - {'autostart'}:
                assert _same(yaml.safe_load(params[key]), declared[key]), \
                    (case['argv'], name, key, params[key])
            for path in files:   # each value in it is the node's default (test above)
                assert all(_same(v, declared[k]) for k, v in read_param_file(path).items())
            assert remaps == [('__node', defaults[exe]['name'])] + \
                ([('/clock', '/clock')] if exe not in ('can_vehicle', 'can_bridge_node') else [])


def test_namespace_puts_every_node_and_the_lockstep_clock_under_it():
    def commands(*argv):
        opts = options.build_parser().parse_args(list(argv))
        options.validate(opts)
        return options.node_commands(opts, load_scenario(opts.scenario))

    for name, _, _, args in commands('--namespace', 'car1'):
        _, _, remaps = _split(args)
        assert ('__ns', '/car1') in remaps, name
        assert ('/clock', '/car1/clock') in remaps, name
    for name, _, _, args in commands('--namespace', '/fleet/car2/', '--clock', 'realtime'):
        _, _, remaps = _split(args)
        assert ('__ns', '/fleet/car2') in remaps and ('/clock', '/clock') in remaps, name
    root = options.build_parser().parse_args(['--namespace', '/'])
    options.validate(root)
    assert root.namespace is None
    for bad in ('1car', 'car-1', 'a//b'):
        opts = options.build_parser().parse_args(['--namespace', bad])
        with pytest.raises(ValueError, match='--namespace'):
            options.validate(opts)
