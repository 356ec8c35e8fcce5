"""The options of a graph run: command line, validation, node parameters, run description.

One place for what ``scripts/bringup.py`` accepts and what it means for each node:

- :func:`build_parser` and :func:`validate`: the command line and the checks argparse cannot do;
- :func:`launch_arguments`: these options as the arguments of ``launch/fourwia.launch.yaml``,
  the one description of the graph (nodes, names, namespace, parameter files, parameters,
  remaps; also how executor, wire format and profiling reach the nodes: as the node-base
  parameters ``executor``, ``wire``, ``profile_dir``, ``profile_clock``);
- :func:`node_commands`: the processes that file starts for them (fourwia_bringup.launchfile),
  as ``(name, package, executable, --ros-args ...)``;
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

from fourwia_bringup import launchfile
from fourwia_bringup.bag import read_metadata_yaml
from fourwia_bringup.launchfile import normalize_namespace, package_launch_file, qualify
from fourwia_model.params import read_param_file
from fourwia_model.tire import load_tire_model
from fourwia_plant.mismatch import parse_sensor_faults, plant_tires
from fourwia_plant.motors import parse_faults
from fourwia_plant.scenarios import Scenario, load_scenario
from fourwia_ros.base_node import DEFAULT_EXECUTOR, EXECUTORS, PROFILE_CLOCKS, WIRES

# The node base's defaults of its ``wire`` and ``profile_clock`` parameters (test_options checks
# them against a FourwiaNode, and the launch file's defaults against the nodes').
DEFAULT_WIRE = 'cdr'
DEFAULT_PROFILE_CLOCK = 'cpu'

# bringup --record stores its options in the bag's metadata.yaml custom_data under this key
# (a JSON object), so a bag can be scored and re-diagnosed with the run's own settings.
RUN_INFO_KEY = 'fourwia_run'
RUN_INFO_FIELDS = ('scenario', 'mu', 'fault', 'controller', 'driver_lag', 'duration', 'clock',
                   'rate', 'seed', 'executor', 'wire', 'plant_tire', 'sensor_fault',
                   'vehicle', 'namespace', 'process')

# The launch file bringup builds its graph from (installed in share/fourwia_bringup/launch).
LAUNCH_PACKAGE = 'fourwia_bringup'
LAUNCH_FILE = 'fourwia.launch.yaml'


FOXGLOVE_PORT = 8765
FOXGLOVE_HOST = '127.0.0.1'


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
    # Live view (issue 13): the graph's topics served to Foxglove (fourwia_bringup.liveview).
    ap.add_argument('--foxglove', type=int, nargs='?', const=FOXGLOVE_PORT, default=None,
                    metavar='PORT', help='serve every topic to Foxglove over its WebSocket '
                    f'protocol on PORT (default {FOXGLOVE_PORT}) while the run lasts')
    ap.add_argument('--foxglove-host', default=FOXGLOVE_HOST, metavar='ADDR',
                    help=f'address the live view binds (default {FOXGLOVE_HOST}; 0.0.0.0 '
                    'exposes it to the network, without authentication)')
    ap.add_argument('--namespace', default=None, metavar='NS',
                    help='run the whole graph under this ROS namespace (car1, /fleet/car1): '
                    'every topic and service but /diagnostics is under it; in lockstep the sim '
                    'clock too (NS/clock), so that several graphs can share a domain')
    ap.add_argument('--plant-param', action='append', default=None, metavar='NAME:=VALUE',
                    help='extra plant_node parameter (e.g. command_delay_periods:=1, a '
                    'controller one period late); repeatable')
    ap.add_argument('--controller-param', action='append', default=None, metavar='NAME:=VALUE',
                    help='extra controller_node parameter (e.g. path.feedback:=false: no '
                    'path feedback on the pose); repeatable')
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
    if getattr(opts, 'namespace', None) is not None:
        try:
            ns = normalize_namespace(opts.namespace)
        except ValueError as err:
            raise ValueError(f'--namespace: {err}') from None
        opts.namespace = None if ns == '/' else ns
    resolve_process(opts)
    if getattr(opts, 'vehicle', 'sim') == 'can':
        opts.clock = 'realtime'        # the CAN vehicle steps on the wall clock only
        for item in opts.can_param or ():
            if ':=' not in item:
                raise ValueError(f'--can-param {item!r}: use NAME:=VALUE')
    if getattr(opts, 'foxglove', None) is not None and not 1 <= opts.foxglove <= 65535:
        raise ValueError(f'--foxglove {opts.foxglove}: a TCP port in [1, 65535]')
    for flag in ('plant_param', 'controller_param'):
        for item in getattr(opts, flag, None) or ():
            if ':=' not in item:
                raise ValueError(f'--{flag.replace("_", "-")} {item!r}: use NAME:=VALUE')
    if opts.profile is not None and Path(opts.profile).exists() and \
            not Path(opts.profile).is_dir():
        raise ValueError(f'--profile {opts.profile}: exists and is not a directory')


def launch_arguments(opts: argparse.Namespace, scenario: Scenario) -> dict[str, str]:
    """The launch arguments of ``launch/fourwia.launch.yaml`` for these options.

    An option left unset leaves its argument at the file's default (the node's own default);
    the scenario's nominal-model settings (k0, known friction, constant torque of the diag-*
    scenarios) become the arguments a ``ros2 launch`` user would give by hand.

    :param opts: options as :func:`build_parser` gives them (validated).
    :param scenario: the scenario ``opts.scenario`` names (load_scenario).
    """
    can = getattr(opts, 'vehicle', 'sim') == 'can'
    args = {'vehicle': 'can' if can else 'sim', 'scenario': opts.scenario, 'clock': opts.clock,
            'rate_hz': str(float(opts.rate)),
            'faults': 'scenario' if not opts.fault else ','.join(opts.fault),
            'autostart': 'false', 'seed': str(int(opts.seed)), 'controller': opts.controller,
            'executor': opts.executor, 'wire': opts.wire}
    namespace = getattr(opts, 'namespace', None)
    if namespace:
        args['namespace'] = namespace
        if opts.clock == 'lockstep':    # each lockstep graph keeps its sim clock to itself
            args['clock_topic'] = qualify('clock', namespace)
    optional = {'mu': opts.mu, 'driver_lag_s': opts.driver_lag, 'duration_s': opts.duration}
    args.update({k: str(float(v)) for k, v in optional.items() if v is not None})
    if opts.plant_tire:
        args['plant_tire'] = opts.plant_tire
    if opts.sensor_fault:
        args['sensor_faults'] = ','.join(opts.sensor_fault)
    if opts.profile:
        args['profile_dir'] = os.path.abspath(opts.profile)
        args['profile_clock'] = opts.profile_clock
    if scenario.k0_override is not None:
        args['k0'] = str(float(scenario.k0_override))
    if scenario.known_mu:
        args['known_mu'] = 'true'
        args['mu_known'] = str(float(opts.mu if opts.mu is not None else scenario.mu))
    if scenario.constant_torque_nm is not None:
        args['constant_torque_nm'] = str(float(scenario.constant_torque_nm))
    if can:
        # the GNSS/INS pose comes on CAN (InsPosition, InsHeading): the controller's path
        # feedback stays as the options say (on by default; --controller-param
        # path.feedback:=false turns it off)
        args.update({'can_interface': opts.can_interface, 'can_channel': opts.can_channel,
                     'can_port': str(int(opts.can_port or 0))})
    return args


def launch_file_path() -> str:
    """The installed ``fourwia.launch.yaml`` (the source tree's when not installed)."""
    return package_launch_file(LAUNCH_PACKAGE, LAUNCH_FILE)


def node_commands(opts: argparse.Namespace, scenario: Scenario,
                  launch_file: str | None = None) -> list[tuple[str, str, str, list[str]]]:
    """(name, package, executable, args) of each node for these options, from the launch file.

    The nodes, their names, namespace, parameter files, parameters and remaps are the launch
    file's for :func:`launch_arguments`; only the ``--can-param`` extras (bench fault injection
    of ``can_vehicle``, any parameter), ``--plant-param`` (plant_node or can_vehicle) and
    ``--controller-param`` are added here, after the file's, as given.

    :param opts: options as :func:`build_parser` gives them (validated).
    :param scenario: the scenario ``opts.scenario`` names (load_scenario).
    :param launch_file: another launch file of the same arguments (default: the package's).
    :raises LaunchFileError: the file is outside the subset or its arguments do not fit.
    """
    out = []
    for node, extra in launch_nodes(opts, scenario, launch_file):
        args = node.ros_args()
        for key, value in extra.items():
            args += ['-p', f'{key}:={value}']
        out.append((node.name or node.executable, node.package, node.executable, args))
    return out


def launch_nodes(opts: argparse.Namespace, scenario: Scenario, launch_file: str | None = None
                 ) -> list[tuple[launchfile.LaunchNode, dict[str, str]]]:
    """The launch file's nodes for these options, each with the extra parameters (name ->
    command-line text) bringup adds after the file's: ``--can-param`` and ``--plant-param``
    (the vehicle side), ``--controller-param``, and the per-node-name ``node_extra`` the
    benchmarks' A/B runs set (not an option)."""
    nodes = launchfile.load(launch_file or launch_file_path(),
                            launch_arguments(opts, scenario))
    plant = list(getattr(opts, 'plant_param', None) or ())
    items = {'can_vehicle': list(opts.can_param or ()) + plant, 'plant_node': plant,
             'controller_node': list(getattr(opts, 'controller_param', None) or ())}
    node_extra = getattr(opts, 'node_extra', None) or {}
    out = []
    for node in nodes:
        extra: dict[str, str] = {}
        for item in items.get(node.executable, ()):
            key, _, value = item.partition(':=')
            extra[key.strip()] = value.strip()
        for key, value in node_extra.get(node.name or node.executable, {}).items():
            extra[key] = ros_value_text(value)
        out.append((node, extra))
    return out


def ros_value_text(value: Any) -> str:
    """A parameter value as ``-p name:=text`` takes it (YAML: true, 1.5, [1, 2], 'text')."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(str(v) for v in value) + ']'
    return str(value)


def process_commands(opts: argparse.Namespace, scenario: Scenario,
                     params_dir: str | Path) -> list[tuple[str, str, str, list[str]]]:
    """(name, package, executable, args) of each process for these options: the nodes of
    :func:`node_commands` (``--process split``), or one ``fourwia_bringup composed`` process.

    Composed, each node gets exactly the parameters it has split, through one parameter file
    (``params_dir/composed.yaml``) with one section per fully qualified node name: its
    parameter files' values (flattened), then the file's inline values, then the extras. The
    parameter files are never given to the process as a whole (two of them define the same
    key with different values, e.g. ``friction.mu_min``). The remaps every node shares (the
    namespace, the lockstep clock topic) go on the process's command line.
    """
    if resolve_process(opts) != 'composed':
        return node_commands(opts, scenario)
    import yaml

    sections: dict[str, Any] = {}
    remaps: dict[str, str] = {}
    for node, extra in launch_nodes(opts, scenario):
        values: dict[str, Any] = {}
        for kind, *rest in node.parameters:
            if kind == 'file':
                values.update(read_param_file(rest[0]))
            else:
                values[rest[0]] = rest[1]
        values.update({k: yaml.safe_load(v) for k, v in extra.items()})
        sections[node.fully_qualified_name] = {'ros__parameters': values}
        if normalize_namespace(node.namespace) != '/':
            remaps['__ns'] = normalize_namespace(node.namespace)
        for src, dst in node.remaps:
            if src != '__node':
                remaps[src] = dst
    path = Path(params_dir) / 'composed.yaml'
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(sections, sort_keys=True))
    args = ['--ros-args', '--params-file', str(path)]
    for src, dst in remaps.items():
        args += ['-r', f'{src}:={dst}']
    return [('composed', 'fourwia_bringup', 'composed', args)]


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
