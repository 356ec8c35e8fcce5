"""fourwia_bringup.options: command line, node parameters, run description (no graph)."""

import json
import os
import subprocess
import sys

import pytest
import rclpy
from rclpy.context import Context

from fourwia_bringup import options
from fourwia_bringup.bag import BagWriter
from fourwia_plant.scenarios import load_scenario
from fourwia_ros.base_node import DEFAULT_EXECUTOR, FourwiaNode

NODES = ('plant_node', 'diagnosis_node', 'controller_node')


def _params(args: list[str]) -> dict[str, str]:
    """NAME -> VALUE of the ``-p NAME:=VALUE`` pairs of a --ros-args list (the parameter
    files and remaps beside them are checked in test_launchfile)."""
    assert args[0] == '--ros-args'
    out = {}
    for flag, item in zip(args[1::2], args[2::2]):
        assert flag in ('-p', '-r', '--params-file'), args
        if flag == '-p':
            name, value = item.split(':=', 1)
            out[name] = value
    return out


def _commands(argv: list[str]) -> dict[str, dict[str, str]]:
    opts = options.build_parser().parse_args(argv)
    options.validate(opts)
    cmds = options.node_commands(opts, load_scenario(opts.scenario))
    assert [c[0] for c in cmds] == list(NODES)
    return {name: _params(args) for name, _, _, args in cmds}


def test_defaults_give_the_nodes_the_node_base_defaults():
    opts = options.build_parser().parse_args([])
    assert (opts.executor, opts.wire, opts.profile, opts.profile_clock) == \
        (DEFAULT_EXECUTOR, 'cdr', None, 'cpu')
    params = _commands(['--scenario', 'j-turn'])
    for name in NODES:   # the launch file passes them, at the node base's defaults
        assert {k: params[name][k] for k in ('executor', 'wire', 'profile_dir',
                                             'profile_clock')} == \
            {'executor': DEFAULT_EXECUTOR, 'wire': 'cdr', 'profile_dir': "''",
             'profile_clock': 'cpu'}
    # What each node always got is still given, with the same text (the rest, at the nodes'
    # defaults: test_launchfile.py::test_default_runs_pass_the_parameter_values_they_always_did).
    assert params['plant_node'].items() >= {'scenario': 'j-turn', 'clock_mode': 'lockstep',
                                            'rate_hz': '200.0', 'faults': 'scenario',
                                            'autostart': 'false', 'seed': '0'}.items()
    assert params['diagnosis_node'].items() >= {'rate_hz': '200.0',
                                                'use_sim_time': 'true',
                                                'autostart': 'false'}.items()
    assert params['controller_node'].items() >= {'rate_hz': '200.0', 'use_sim_time': 'true',
                                                 'mode': 'ftc', 'autostart': 'false'}.items()


def test_option_defaults_are_the_node_base_defaults():
    """An option left at its default is not passed: the node's own default must be the same."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=231)
    try:
        node = FourwiaNode('options_probe', context=ctx)
        declared = {n: node.get_parameter(n).value
                    for n in ('executor', 'wire', 'profile_dir', 'profile_clock')}
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    opts = options.build_parser().parse_args([])
    assert declared == {'executor': opts.executor, 'wire': opts.wire, 'profile_dir': '',
                        'profile_clock': opts.profile_clock}


def test_executor_wire_and_profile_reach_every_node(tmp_path):
    other = 'events' if DEFAULT_EXECUTOR == 'single' else 'single'
    prof = tmp_path / 'prof'
    params = _commands(['--executor', other, '--wire', 'rclpy', '--profile', str(prof),
                        '--profile-clock', 'wall', '--clock', 'realtime'])
    for name in NODES:
        assert params[name]['executor'] == other
        assert params[name]['wire'] == 'rclpy'
        assert params[name]['profile_dir'] == str(prof.resolve())
        assert params[name]['profile_clock'] == 'wall'
    assert params['diagnosis_node']['use_sim_time'] == 'false'
    # A relative profile folder is made absolute (the nodes may run elsewhere).
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        params = _commands(['--profile', 'rel'])
    finally:
        os.chdir(cwd)
    assert {params[n]['profile_dir'] for n in NODES} == {str(tmp_path / 'rel')}
    assert {params[n]['profile_clock'] for n in NODES} == {'cpu'}   # the default


@pytest.mark.parametrize('argv', [['--executor', 'multi'], ['--wire', 'json'],
                                  ['--profile-clock', 'gpu']])
def test_parser_refuses_unknown_choices(argv, capsys):
    with pytest.raises(SystemExit):
        options.build_parser().parse_args(argv)
    assert 'invalid choice' in capsys.readouterr().err


@pytest.mark.parametrize('argv, reason', [
    (['--mu', '2'], '--mu 2.0 outside'),
    (['--rate', '300'], 'whole number of ms'),
    (['--scenario', 'no-such-scenario'], 'no-such-scenario'),
])
def test_validate_refuses_bad_values(argv, reason):
    opts = options.build_parser().parse_args(argv)
    with pytest.raises((ValueError, FileNotFoundError), match=reason):
        options.validate(opts)


def test_validate_refuses_a_profile_path_that_is_a_file(tmp_path):
    path = tmp_path / 'file'
    path.write_text('')
    opts = options.build_parser().parse_args(['--profile', str(path)])
    with pytest.raises(ValueError, match='not a directory'):
        options.validate(opts)


def test_run_info_round_trip_through_a_bag(tmp_path):
    opts = options.build_parser().parse_args(
        ['--scenario', 'lane-change', '--mu', '0.5', '--fault', 'rr:0@2.3', '--rate', '100',
         '--wire', 'rclpy', '--profile', str(tmp_path / 'p')])
    info = options.run_info_from_opts(opts)
    assert set(info) == set(options.RUN_INFO_FIELDS)
    assert 'profile' not in info   # a measurement setting, not part of the run
    bag_dir = str(tmp_path / 'bag')
    with BagWriter(bag_dir, custom_data={options.RUN_INFO_KEY: json.dumps(info)}):
        pass
    back = options.run_options_of_bag(bag_dir)
    assert options.run_info_from_opts(back) == info
    assert back.profile is None and back.summary is None   # the rest are defaults
    # An older bag without the newer fields gets their defaults.
    old = {k: v for k, v in info.items() if k not in ('executor', 'wire')}
    assert options.opts_from_run_info(old).wire == 'cdr'
    with pytest.raises(ValueError, match='unknown keys'):
        options.opts_from_run_info({'scenario': 'j-turn', 'colour': 'red'})


def test_run_options_of_bag_without_description(tmp_path):
    bag_dir = str(tmp_path / 'plain')
    with BagWriter(bag_dir):
        pass
    with pytest.raises(ValueError, match=options.RUN_INFO_KEY):
        options.run_options_of_bag(bag_dir)
    with pytest.raises(FileNotFoundError):
        options.run_options_of_bag(str(tmp_path / 'missing'))


@pytest.mark.parametrize('module, absent', [
    ('fourwia_bringup.runlog', ('fourwia_bringup.bringup', 'fourwia_bringup.options')),
    ('fourwia_bringup.options', ('fourwia_bringup.bringup', 'fourwia_bringup.runlog')),
])
def test_runlog_and_options_do_not_import_the_launcher(module, absent):
    code = (f'import sys, {module}; '
            f'sys.exit(sorted(m for m in {absent!r} if m in sys.modules) or 0)')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_vehicle_can_starts_the_ecu_and_the_bridge_on_one_bus_in_realtime():
    opts = options.build_parser().parse_args(
        ['--vehicle', 'can', '--scenario', 'straight-line', '--can-channel', '239.1.2.3',
         '--can-param', 'drop_fraction:=0.05'])
    options.validate(opts)
    assert opts.clock == 'realtime'
    opts.can_port = 43210
    cmds = {name: (pkg, exe, _params(args))
            for name, pkg, exe, args in options.node_commands(opts, load_scenario('j-turn'))}
    assert set(cmds) == {'can_vehicle', 'can_bridge_node', 'diagnosis_node', 'controller_node'}
    ecu, bridge = cmds['can_vehicle'][2], cmds['can_bridge_node'][2]
    assert cmds['can_vehicle'][:2] == ('fourwia_plant', 'can_vehicle')
    assert cmds['can_bridge_node'][:2] == ('fourwia_can', 'can_bridge_node')
    for p in (ecu, bridge):
        assert (p['interface'], p['channel'], p['port']) == ('udp_multicast', '239.1.2.3',
                                                             '43210')
    assert ecu['clock_mode'] == 'realtime' and ecu['drop_fraction'] == '0.05'
    assert 'drop_fraction' not in bridge
    assert cmds['diagnosis_node'][2]['use_sim_time'] == 'false'
    bad = options.build_parser().parse_args(['--vehicle', 'can', '--can-param', 'oops'])
    with pytest.raises(ValueError, match='NAME:=VALUE'):
        options.validate(bad)


def test_align_truth_keys_each_truth_sample_to_the_next_onboard_sample():
    from types import SimpleNamespace

    from fourwia_bringup.runlog import align_truth
    ms = 1_000_000
    truth = {k * 5 * ms: SimpleNamespace(sim_time=k * 0.005) for k in range(10)}
    onboard = [k * 5 * ms + 2 * ms for k in range(10) if k != 4]   # sample 4 never made it
    out = align_truth(truth, onboard, 5 * ms)
    assert sorted(out) == sorted(onboard)
    assert [round(out[s].sim_time / 0.005) for s in sorted(out)] == [0, 1, 2, 3, 5, 6, 7, 8, 9]
    assert align_truth(truth, [], 5 * ms) == {}
