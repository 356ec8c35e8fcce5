"""The options of a graph run: command line, validation, node parameters, run description.

One place for what ``scripts/bringup.py`` accepts and what it means for each node:

- :func:`build_parser` and :func:`validate`: the command line and the checks argparse cannot do;
- :func:`node_commands`: the ``--ros-args`` of ``plant_node``, ``diagnosis_node`` and
  ``controller_node`` for these options (also how executor, wire format and profiling reach
  the nodes: as the node-base parameters ``executor``, ``wire``, ``profile_dir``,
  ``profile_clock``);
- the run description stored in a bag (``bringup --record`` puts it in metadata.yaml
  ``custom_data`` under :data:`RUN_INFO_KEY`) and read back by the report and re-diagnosis:
  :func:`run_info_from_opts`, :func:`opts_from_run_info`, :func:`run_options_of_bag`.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
import json
import os
from pathlib import Path
from typing import Any

from fourwia_bringup.bag import read_metadata_yaml
from fourwia_bringup.graph import ros_args
from fourwia_model.tire import load_tire_model
from fourwia_plant.mismatch import parse_sensor_faults, plant_tires
from fourwia_plant.motors import parse_faults
from fourwia_plant.scenarios import Scenario, load_scenario
from fourwia_ros.base_node import DEFAULT_EXECUTOR, EXECUTORS, PROFILE_CLOCKS, WIRES

# The node base's defaults of its ``wire`` and ``profile_clock`` parameters (test_options checks
# them against a FourwiaNode): options at these values are not passed to the nodes.
DEFAULT_WIRE = 'cdr'
DEFAULT_PROFILE_CLOCK = 'cpu'

# bringup --record stores its options in the bag's metadata.yaml custom_data under this key
# (a JSON object), so a bag can be scored and re-diagnosed with the run's own settings.
RUN_INFO_KEY = 'fourwia_run'
RUN_INFO_FIELDS = ('scenario', 'mu', 'fault', 'controller', 'driver_lag', 'duration', 'clock',
                   'rate', 'seed', 'executor', 'wire', 'plant_tire', 'sensor_fault',
                   'vehicle', 'process')


PROCESSES = ('split', 'composed')
DEFAULT_PROCESS = 'composed'
"""How the nodes are laid out in processes unless --process says otherwise (--vehicle sim;
the CAN vehicle is always split). Composed because it holds the rate better on this machine:
scripts/bench.py measures both, side by side with the transport floor (README, Speed)."""


def resolve_process(opts: Any) -> str:
    """The process layout of these options (``opts.process``, set here when not given).

    :raises ValueError: composed with --vehicle can (the ECU and the bridge are split).
    """
    can = getattr(opts, 'vehicle', 'sim') == 'can'
    process = getattr(opts, 'process', None)
    if process is None:
        process = 'split' if can else DEFAULT_PROCESS
    if can and process == 'composed':
        raise ValueError('--process composed composes the sim plant: use it with '
                         '--vehicle sim')
    opts.process = process
    return process

CAN_CHANNEL = '239.74.163.2'
CAN_PORT_BASE = 43200


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``scripts/bringup.py`` (dest names are the option names used here)."""
    ap = argparse.ArgumentParser(
        prog='bringup.py', description='Run a fourwia scenario through the node graph (three '
        'processes over DDS) and score it like scripts/simulate.py.')
    ap.add_argument('--scenario', default='j-turn', help='scenario name (default j-turn)')
    ap.add_argument('--mu', type=float, default=None, help='true friction override')
    ap.add_argument('--fault', action='append', default=None, metavar='WHEEL:FACTOR@SECONDS',
                    help="replaces the scenario's faults (repeatable); 'none' = fault-free")
    ap.add_argument('--controller', default='ftc', choices=('ftc', 'no-reconfig', 'open-loop'))
    ap.add_argument('--driver-lag', type=float, default=None, metavar='SECONDS',
                    help='driver corrective steering (eq. 47) with this lag; default: none')
    ap.add_argument('--duration', type=float, default=None, metavar='SECONDS')
    ap.add_argument('--summary', default=None, metavar='FILE.json')
    ap.add_argument('--plot', default=None, metavar='DIR')
    ap.add_argument('--clock', default='lockstep', choices=('lockstep', 'realtime'))
    ap.add_argument('--rate', type=float, default=200.0, metavar='HZ',
                    help='sensor and control rate (default 200)')
    ap.add_argument('--executor', default=DEFAULT_EXECUTOR, choices=EXECUTORS,
                    help=f'executor the nodes spin on (default {DEFAULT_EXECUTOR})')
    ap.add_argument('--process', default=None, choices=PROCESSES,
                    help='split: each node its own process (a crash stays in its process); '
                    'composed: the three nodes in one process on one executor (fourwia_bringup '
                    f'composed; --vehicle sim only) (default {DEFAULT_PROCESS} with --vehicle '
                    'sim, split with --vehicle can)')
    ap.add_argument('--wire', default=DEFAULT_WIRE, choices=WIRES,
                    help='how the nodes encode and decode messages: their own CDR codecs or '
                    f"rclpy's generated classes (default {DEFAULT_WIRE})")
    ap.add_argument('--profile', default=None, metavar='DIR',
                    help='each node writes a cProfile of its spinning thread to DIR/<node>.prof '
                    '(default: no profiling)')
    ap.add_argument('--profile-clock', default=DEFAULT_PROFILE_CLOCK, choices=PROFILE_CLOCKS,
                    help="with --profile: count the spinning thread's CPU time or wall time "
                    f'(default {DEFAULT_PROFILE_CLOCK})')
    ap.add_argument('--domain-id', type=int, default=None, metavar='N',
                    help='ROS_DOMAIN_ID (default: one picked for this run)')
    ap.add_argument('--record', default=None, metavar='DIR',
                    help='record every topic to a rosbag2-layout MCAP bag: DIR is the bag '
                    'directory to create (as ros2 bag record -o); it must not exist')
    ap.add_argument('--log-dir', default=None, metavar='DIR',
                    help='where node logs go (default: a temporary folder, kept on failure)')
    ap.add_argument('--timeout', type=float, default=None, metavar='SECONDS',
                    help='wall-time limit of the run (default: 30 s + 20 x duration)')
    ap.add_argument('--seed', type=int, default=0, help='sensor-noise seed')
    ap.add_argument('--plant-tire', default=None, metavar='KEY=FACTOR[,KEY=FACTOR...]',
                    help="the plant's true tire: factors on its Magic Formula B, C, D, E, all "
                         'wheels or per axle (front.B=0.8,rear.D=1.2); diagnosis and controller '
                         'keep the nominal tire')
    ap.add_argument('--sensor-fault', action='append', default=None,
                    metavar='WHEEL:KIND:VALUE@SECONDS',
                    help='wheel-speed sensor fault (bias rad/s, scale, stuck rad/s|hold, '
                         'dropout probability); repeatable')
    # The vehicle side (issue 12): the simulated plant on ROS, or the simulated vehicle ECU on
    # CAN behind can_bridge_node (realtime only).
    ap.add_argument('--vehicle', default='sim', choices=('sim', 'can'),
                    help='sim: plant_node on ROS; can: can_vehicle on a CAN bus with '
                    'can_bridge_node (implies --clock realtime)')
    ap.add_argument('--can-interface', default='udp_multicast', metavar='NAME',
                    help='python-can interface of --vehicle can (default udp_multicast)')
    ap.add_argument('--can-channel', default=CAN_CHANNEL, metavar='CH',
                    help=f'python-can channel (default {CAN_CHANNEL}, a multicast group)')
    ap.add_argument('--can-port', type=int, default=None, metavar='PORT',
                    help=f'udp_multicast port (default {CAN_PORT_BASE} + domain id, so that '
                    'parallel runs never share a bus)')
    ap.add_argument('--can-param', action='append', default=None, metavar='NAME:=VALUE',
                    help='extra can_vehicle parameter (bus fault injection, e.g. '
                    'drop_fraction:=0.05, gap_at_s:=3); repeatable')
    ap.add_argument('--quiet', action='store_true', help='no progress lines')
    return ap


def validate(opts: argparse.Namespace) -> None:
    """Check option values the parser cannot; raise ValueError with a one-line reason."""
    load_scenario(opts.scenario)
    if opts.fault:
        parse_faults([f for f in opts.fault])
    plant_tires(opts.plant_tire, load_tire_model())
    parse_sensor_faults(opts.sensor_fault)
    if opts.mu is not None and not (0.05 <= opts.mu <= 1.5):
        raise ValueError(f'--mu {opts.mu} outside [0.05, 1.5]')
    if opts.driver_lag is not None and not (0.0 <= opts.driver_lag <= 30.0):
        raise ValueError(f'--driver-lag {opts.driver_lag} outside [0, 30] s')
    if opts.duration is not None and not (0.0 < opts.duration <= 3600.0):
        raise ValueError(f'--duration {opts.duration} outside (0, 3600] s')
    if not 10.0 <= opts.rate <= 2000.0:
        raise ValueError(f'--rate {opts.rate} outside [10, 2000] Hz')
    if abs(1e3 / opts.rate - round(1e3 / opts.rate)) > 1e-9:
        raise ValueError(f'--rate {opts.rate}: the period must be a whole number of ms')
    if opts.domain_id is not None and not 0 <= opts.domain_id <= 232:
        raise ValueError(f'--domain-id {opts.domain_id} outside [0, 232]')
    if opts.record is not None and Path(opts.record).exists():
        raise ValueError(f'--record {opts.record}: exists (the bag directory is created by the '
                         'recorder; bags are never overwritten)')
    resolve_process(opts)
    if getattr(opts, 'vehicle', 'sim') == 'can':
        opts.clock = 'realtime'        # the CAN vehicle steps on the wall clock only
        for item in opts.can_param or ():
            if ':=' not in item:
                raise ValueError(f'--can-param {item!r}: use NAME:=VALUE')
    if opts.profile is not None and Path(opts.profile).exists() and \
            not Path(opts.profile).is_dir():
        raise ValueError(f'--profile {opts.profile}: exists and is not a directory')


def node_base_params(opts: argparse.Namespace) -> dict[str, Any]:
    """The node-base parameters (fourwia_ros) every node gets for these options.

    Only values that differ from the node base's defaults are given, so a default run starts
    the nodes with exactly the parameters it always had.

    :return: parameter name -> value (``executor``, ``wire``, ``profile_dir``,
        ``profile_clock``).
    """
    params: dict[str, Any] = {}
    if opts.executor != DEFAULT_EXECUTOR:
        params['executor'] = opts.executor
    if opts.wire != DEFAULT_WIRE:
        params['wire'] = opts.wire
    if opts.profile:
        params['profile_dir'] = os.path.abspath(opts.profile)
        if opts.profile_clock != DEFAULT_PROFILE_CLOCK:
            params['profile_clock'] = opts.profile_clock
    return params


def node_commands(opts: argparse.Namespace,
                  scenario: Scenario) -> list[tuple[str, str, str, list[str]]]:
    """(name, package, executable, args) of each node for these options, one process each.

    :param opts: options as :func:`build_parser` gives them (validated).
    :param scenario: the scenario ``opts.scenario`` names (load_scenario).
    """
    return [(name, pkg, exe, ros_args(params=params))
            for name, pkg, exe, params in node_params(opts, scenario)]


def process_commands(opts: argparse.Namespace, scenario: Scenario,
                     params_dir: str | Path) -> list[tuple[str, str, str, list[str]]]:
    """(name, package, executable, args) of each process for these options: the nodes of
    :func:`node_commands` (``--process split``), or one ``fourwia_bringup composed`` process
    whose parameter file (written to ``params_dir/composed.yaml``, one section per node name)
    gives each node the parameters it has split.
    """
    if resolve_process(opts) != 'composed':
        return node_commands(opts, scenario)
    import yaml

    path = Path(params_dir) / 'composed.yaml'
    path.parent.mkdir(parents=True, exist_ok=True)
    sections = {f'/{name}': {'ros__parameters': params}
                for name, _, _, params in node_params(opts, scenario)}
    path.write_text(yaml.safe_dump(sections, sort_keys=True))
    return [('composed', 'fourwia_bringup', 'composed',
             ['--ros-args', '--params-file', str(path)])]


def node_params(opts: argparse.Namespace,
                scenario: Scenario) -> list[tuple[str, str, str, dict[str, Any]]]:
    """(name, package, executable, parameters) of each node for these options."""
    lockstep = opts.clock == 'lockstep'
    faults = 'scenario' if not opts.fault else ','.join(opts.fault)
    base = node_base_params(opts)
    plant = {'scenario': opts.scenario, 'clock_mode': opts.clock, 'rate_hz': opts.rate,
             'faults': faults, 'autostart': False, 'seed': opts.seed}
    if opts.mu is not None:
        plant['mu'] = opts.mu
    if opts.driver_lag is not None:
        plant['driver_lag_s'] = opts.driver_lag
    if opts.duration is not None:
        plant['duration_s'] = opts.duration
    if opts.plant_tire:
        plant['plant_tire'] = opts.plant_tire
    if opts.sensor_fault:
        plant['sensor_faults'] = ','.join(opts.sensor_fault)
    diag = {'rate_hz': opts.rate, 'use_sim_time': lockstep}
    ctrl = {'rate_hz': opts.rate, 'use_sim_time': lockstep, 'mode': opts.controller}
    if scenario.k0_override is not None:
        diag['vehicle.k0'] = ctrl['vehicle.k0'] = float(scenario.k0_override)
    if scenario.known_mu:
        diag['friction.known_mu'] = True
        diag['friction.mu_known'] = float(opts.mu if opts.mu is not None else scenario.mu)
    if scenario.constant_torque_nm is not None:
        ctrl['constant_torque_nm'] = float(scenario.constant_torque_nm)
    vehicle = [('plant_node', 'fourwia_plant', 'plant_node', {**plant, **base})]
    if getattr(opts, 'vehicle', 'sim') == 'can':
        vehicle = can_commands(opts, plant, base, scenario)
        # no frame of this CAN carries a position: the bridge's pose is dead-reckoned, so the
        # controller's path feedback (which needs a GPS/INS pose) is off
        ctrl['path.feedback'] = False
    nodes = vehicle + [
        ('diagnosis_node', 'fourwia_diagnosis', 'diagnosis_node', {**diag, **base}),
        ('controller_node', 'fourwia_ftc', 'controller_node', {**ctrl, **base})]
    # not on the command line: extra parameters per node name (scripts/benchmarks' A/B runs)
    extra = getattr(opts, 'node_extra', None) or {}
    return [(name, pkg, exe, {**params, **extra.get(name, {})})
            for name, pkg, exe, params in nodes]


def can_commands(opts: argparse.Namespace, plant: dict, base: dict,
                 scenario: Scenario) -> list[tuple[str, str, str, dict[str, Any]]]:
    """--vehicle can: the simulated vehicle ECU (the plant's parameters) and the bridge, on the
    bus of --can-interface / --can-channel / --can-port (set by bringup from the domain id)."""
    bus = {'interface': opts.can_interface, 'channel': opts.can_channel,
           'port': int(opts.can_port or 0)}
    extra: dict[str, Any] = {}
    for item in opts.can_param or ():
        key, _, value = item.partition(':=')
        extra[key.strip()] = value.strip()
    bridge = {**bus, 'rate_hz': opts.rate}
    if scenario.k0_override is not None:
        bridge['vehicle.k0'] = float(scenario.k0_override)
    return [('can_vehicle', 'fourwia_plant', 'can_vehicle', {**plant, **bus, **extra, **base}),
            ('can_bridge_node', 'fourwia_can', 'can_bridge_node', {**bridge, **base})]


# ------------------------------------------------------------------ run description in a bag

def run_info_from_opts(opts: Any) -> dict[str, Any]:
    """The options that define a run (:func:`build_parser`'s dest names)."""
    return {name: getattr(opts, name) for name in RUN_INFO_FIELDS}


def opts_from_run_info(info: Mapping[str, Any]) -> argparse.Namespace:
    """Options (every default of :func:`build_parser`) for a stored run description.

    :raises ValueError: on a key the parser does not know.
    """
    opts = build_parser().parse_args([])
    unknown = sorted(set(info) - set(vars(opts)))
    if unknown:
        raise ValueError(f'run info has unknown keys {unknown}')
    for key, value in info.items():
        setattr(opts, key, value)
    return opts


def run_options_of_bag(bag: str) -> argparse.Namespace:
    """The options of a recorded run (from the bag's custom_data).

    :param bag: bag directory or its .mcap file.
    :raises ValueError: if the bag has no run description (not recorded by bringup --record).
    :raises FileNotFoundError: if there is no such bag.
    """
    if not os.path.exists(bag):
        raise FileNotFoundError(f'{bag}: no such bag directory or file')
    bag_dir = bag if os.path.isdir(bag) else os.path.dirname(bag)
    try:
        custom = read_metadata_yaml(bag_dir).get('custom_data') or {}
    except FileNotFoundError:
        custom = {}
    if RUN_INFO_KEY not in custom:
        raise ValueError(f'{bag}: no {RUN_INFO_KEY!r} in metadata.yaml custom_data (not '
                         'recorded by bringup --record?): give the run options')
    return opts_from_run_info(json.loads(custom[RUN_INFO_KEY]))
