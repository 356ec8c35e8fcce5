"""Re-diagnose a recorded run: replay its inputs into a fresh diagnosis_node and compare.

This is how a field diagnosis is reproduced at a desk: the bag's sensor and command topics
(``/wheel_states``, ``/odom``, ``/imu``, ``/wheel_torque_cmd``, and ``/clock`` when the node runs
on sim time) are played in lockstep into a new ``diagnosis_node`` process (the installed
executable, with the parameters of the recorded run: ``options.node_commands`` applied to the
run description bringup stored in the bag), in a ROS domain of its own. Its
``/fault_diagnosis`` answers are paired with the recorded ones by header stamp and compared
field by field.

Lockstep: the node answers a sample stamped t_k once it has the three sensor messages of t_k
and the command stamped t_{k-1}. The player sends, per sample, /clock, that command and the
three sensor messages (:func:`causal_order`, not the recorder's receive order), then waits
until the answer stamped t_k has arrived, so timing (machine load, replay speed, delivery
order of the recording) cannot change what the node sees.

Same code, same input: the answers are expected to be bit-identical (default tolerance 0).

A bag recorded before ``/wheel_states`` carried the applied torque (empty effort arrays) is
re-diagnosed with the node's old pairing (``applied_source: previous_command``), as it was
diagnosed when recorded (:func:`legacy_pairing_needed`).
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
import dataclasses
import json
import math
from pathlib import Path
import sys
import tempfile
import time
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
import yaml

from fourwia_bringup.bag import BagReader, header_stamp_ns
from fourwia_bringup.graph import GraphError, ProcessGraph, pick_domain_id, ros_args
from fourwia_bringup.launchfile import qualify
from fourwia_bringup.options import node_commands, run_options_of_bag
from fourwia_bringup.playback import Lockstep, PlayOptions
from fourwia_bringup.replay import Player
from fourwia_bringup.runlog import stamp_ns
from fourwia_msgs.msg import FaultDiagnosis
from fourwia_plant.scenarios import load_scenario
from fourwia_ros.dds import use_fourwia_profiles

SENSOR_TOPICS = ('/wheel_states', '/odom', '/imu')
COMMAND_TOPIC = '/wheel_torque_cmd'
DIAGNOSIS_TOPIC = '/fault_diagnosis'
CLOCK_TOPIC = '/clock'


@dataclasses.dataclass(frozen=True)
class RunTopics:
    """The topic names of a recorded run (bringup --namespace puts them under NS, and in
    lockstep the sim clock on NS/clock)."""

    sensors: tuple[str, ...] = SENSOR_TOPICS
    command: str = COMMAND_TOPIC
    diagnosis: str = DIAGNOSIS_TOPIC
    clock: str = CLOCK_TOPIC

    @classmethod
    def of(cls, namespace: str | None, lockstep: bool = True) -> RunTopics:
        ns = namespace or '/'

        def name(topic: str) -> str:
            return qualify(topic.lstrip('/'), ns)
        return cls(tuple(name(t) for t in SENSOR_TOPICS), name(COMMAND_TOPIC),
                   name(DIAGNOSIS_TOPIC), name(CLOCK_TOPIC) if lockstep else CLOCK_TOPIC)


# FaultDiagnosis fields compared (header.stamp is the pairing key).
COMPARED_FIELDS = ('mu_hat', 'mu_bar', 'k_hat', 'k_nominal', 'phi', 'e_k', 'threshold',
                   'detectable', 'omega_hat', 'faulty', 'excited', 'inputs_valid',
                   'isolated_wheel', 'detection_time')


@dataclasses.dataclass
class RediagnoseResult:
    """Outcome of a re-diagnosis.

    :param recorded: recorded /fault_diagnosis messages (distinct stamps).
    :param replayed: answers of the fresh node (distinct stamps).
    :param compared: stamps present in both.
    :param identical_bytes: compared stamps whose serialized messages are byte-identical.
    :param mismatches: stamps (ns) whose fields differ by more than the tolerance.
    :param missing: recorded stamps the fresh node did not answer.
    :param extra: stamps the fresh node answered that the recording does not have.
    :param max_abs_diff: field -> largest |recorded - replayed| over compared stamps.
    :param first_mismatch: description of the first mismatching stamp (or None).
    :param atol: the tolerance used.
    :param published: messages played per topic.
    :param lockstep_timeouts: samples whose answer did not come in time.
    :param wall_time_s: wall time of the replay.
    :param diagnosis_params: parameters the fresh node ran with.
    """

    recorded: int
    replayed: int
    compared: int
    identical_bytes: int
    mismatches: list[int]
    missing: list[int]
    extra: list[int]
    max_abs_diff: dict[str, float]
    first_mismatch: str | None
    atol: float
    published: dict[str, int]
    lockstep_timeouts: int
    wall_time_s: float
    diagnosis_params: list[str]

    @property
    def agree(self) -> bool:
        """True when every recorded answer was reproduced within the tolerance."""
        return (self.compared > 0 and not self.mismatches and not self.missing
                and not self.extra and self.lockstep_timeouts == 0)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (stamp lists shortened to their first 20)."""
        out = dataclasses.asdict(self)
        for key in ('mismatches', 'missing', 'extra'):
            out[f'{key}_count'] = len(out[key])
            out[key] = out[key][:20]
        out['agree'] = self.agree
        return out


def diagnosis_command(opts: argparse.Namespace,
                      overrides: Mapping[str, Any] | None = None) -> list[str]:
    """Arguments of diagnosis_node for a run (as bringup starts it) plus parameter overrides;
    it runs alone, without a lifecycle manager: ``autostart`` (the last value given wins)."""
    (args,) = [a for name, _, _, a in node_commands(opts, load_scenario(opts.scenario))
               if name == 'diagnosis_node']
    args = list(args)
    overrides = {'autostart': True, **(overrides or {})}
    if overrides:
        extra = ros_args(params=overrides)
        args += extra if not args else extra[1:]
    return args


def legacy_pairing_needed(reader: Any, names: RunTopics = RunTopics()) -> bool:
    """True when the bag's first ``/wheel_states`` has no effort (recorded before the samples
    said what was applied): its diagnosis paired each sample with the previous command."""
    for msg in reader.messages(topics=[names.sensors[0]]):
        return len(deserialize_message(msg.data, JointState).effort) == 0
    return False


def causal_order(reader: Any, topics: Sequence[str], end_ns: int | None = None,
                 names: RunTopics = RunTopics()) -> tuple[list[Any], dict[int, int], set[int]]:
    """The bag's input messages in the order the node needs them, one sample at a time.

    The recorder's receive order is not the node's: a command can reach the recorder after
    the next sample (two writers, two paths), while the node had it in time. diagnosis_node
    skips a sample whose command is missing when a newer sample is already there, so the
    inputs are played per sample k: /clock at t_k, the command stamped t_{k-1}, then the
    sensor messages stamped t_k (copies of a resent message kept, in log order); the last
    of them is the trigger after which the answer stamped t_k is awaited.

    :param reader: the BagReader.
    :param topics: the played topics.
    :param end_ns: only messages logged before this (None: all).
    :param names: the run's topic names (its namespace).
    :return: (messages in play order, id(trigger message) -> sample stamp, stamps answered).
    """
    sensors, command = names.sensors, names.command
    groups: dict[tuple[str, int], list[Any]] = {}
    clocks: dict[int, list[Any]] = {}
    other: list[Any] = []
    for msg in reader.messages(topics=topics, end_ns=end_ns):
        if msg.topic in sensors or msg.topic == command:
            groups.setdefault((msg.topic, header_stamp_ns(msg.data)), []).append(msg)
        elif msg.topic == names.clock:
            # rosgraph_msgs/Clock is one builtin_interfaces/Time: read like a header stamp.
            clocks.setdefault(header_stamp_ns(msg.data), []).append(msg)
        else:
            other.append(msg)
    samples = sorted({s for (t, s) in groups if t == sensors[0]
                      and all((u, s) in groups for u in sensors)})
    order: list[Any] = []
    triggers: dict[int, int] = {}
    expected: set[int] = set()
    used: set[tuple[str, int]] = set()
    prev = None
    for stamp in samples:
        order += clocks.pop(stamp, [])
        have_command = prev is None or (command, prev) in groups
        if prev is not None and have_command:
            order += groups[(command, prev)]
            used.add((command, prev))
        parts = sorted((m for t in sensors for m in groups[(t, stamp)]),
                       key=lambda m: m.log_time_ns)
        used.update((t, stamp) for t in sensors)
        order += parts
        if have_command:   # else the node skips the sample, as it did when recording
            triggers[id(parts[-1])] = stamp
            expected.add(stamp)
        prev = stamp
    rest = [m for key, msgs in groups.items() if key not in used for m in msgs]
    rest += [m for msgs in clocks.values() for m in msgs] + other
    order += sorted(rest, key=lambda m: m.log_time_ns)
    return order, triggers, expected


def _values(msg: Any, field: str) -> list[float]:
    value = getattr(msg, field)
    if isinstance(value, (bool, int, float)):
        return [float(value)]
    return [float(v) for v in value]


def compare(recorded: Mapping[int, Any], replayed: Mapping[int, Any],
            atol: float = 0.0) -> tuple[list[int], dict[str, float], str | None]:
    """Compare two stamp -> FaultDiagnosis maps on their common stamps.

    NaN equals NaN; every other pair must satisfy |a - b| <= atol.

    :return: (mismatching stamps, field -> max |difference|, first mismatch text).
    """
    mismatches: list[int] = []
    max_diff = {f: 0.0 for f in COMPARED_FIELDS}
    first = None
    for stamp in sorted(set(recorded) & set(replayed)):
        bad = []
        for field in COMPARED_FIELDS:
            a, b = _values(recorded[stamp], field), _values(replayed[stamp], field)
            if len(a) != len(b):
                bad.append(f'{field} length {len(a)} != {len(b)}')
                max_diff[field] = math.inf
                continue
            for x, y in zip(a, b):
                if math.isnan(x) and math.isnan(y):
                    continue
                d = abs(x - y) if not (math.isnan(x) or math.isnan(y)) else math.inf
                max_diff[field] = max(max_diff[field], d)
                if d > atol:
                    bad.append(f'{field}: recorded {a} replayed {b}')
                    break
        if recorded[stamp].header.frame_id != replayed[stamp].header.frame_id:
            bad.append('header.frame_id')
        if bad:
            mismatches.append(stamp)
            if first is None:
                first = f'stamp {stamp * 1e-9:.3f} s: ' + '; '.join(bad[:3])
    return mismatches, max_diff, first


def rediagnose(bag: str, *, opts: argparse.Namespace | None = None,
               params: Mapping[str, Any] | None = None, atol: float = 0.0,
               duration_s: float | None = None, domain_id: int | None = None,
               log_dir: str | None = None, timeout_s: float = 10.0,
               progress: Any = None) -> RediagnoseResult:
    """Replay a bag's inputs into a fresh diagnosis_node and compare with its recording.

    :param bag: bag directory (recorded by ``bringup --record``) or .mcap file.
    :param opts: the run's bringup options (None: from the bag's custom_data).
    :param params: diagnosis_node parameter overrides (e.g. to see a changed gain's effect).
    :param atol: tolerance of the field comparison (0: exact).
    :param duration_s: replay only this much of the bag (None: all); recorded answers after it
        are not compared.
    :param domain_id: ROS domain of the replay (None: a fresh one).
    :param log_dir: where the node's logs go (None: a temporary folder).
    :param timeout_s: per-sample wait for the node's answer.
    :param progress: callable taking a status line, or None.
    :return: the comparison.
    :raises ValueError: the bag lacks the topics or the run description.
    :raises fourwia_bringup.graph.GraphError: the node died or exited non-zero.
    """
    say = progress or (lambda text: None)
    opts = opts if opts is not None else run_options_of_bag(bag)
    reader = BagReader(bag)
    sim_time = opts.clock == 'lockstep'
    names = RunTopics.of(getattr(opts, 'namespace', None), sim_time)
    needed = [*names.sensors, names.command, names.diagnosis]
    absent = [t for t in needed if t not in reader.topics]
    if absent:
        raise ValueError(f'{bag}: topics {absent} not recorded')
    played = [*names.sensors, names.command]
    if sim_time and names.clock in reader.topics:
        played.append(names.clock)
    bag_first_ns, _ = reader.time_range_ns()
    # Durations count from the first played message (the recorder starts before the run).
    first_ns = next(iter(reader.messages(topics=played))).log_time_ns
    end_ns = None if duration_s is None else first_ns + int(round(duration_s * 1e9))

    recorded: dict[int, Any] = {}
    recorded_raw: dict[int, bytes] = {}
    for msg in reader.messages(topics=[names.diagnosis]):
        decoded = deserialize_message(msg.data, FaultDiagnosis)
        stamp = stamp_ns(decoded)
        recorded[stamp] = decoded
        recorded_raw[stamp] = bytes(msg.data)
    order, triggers, expected = causal_order(reader, played, end_ns, names)

    if legacy_pairing_needed(reader, names) and 'applied_source' not in (params or {}):
        params = {**(params or {}), 'applied_source': 'previous_command'}
        say('recorded before wheel_states carried the applied torque: the old pairing '
            '(applied_source previous_command)')
    # the topics the fresh node subscribes, which the player waits for: the command only
    # with the old pairing (the node takes u from wheel_states effort otherwise; the commands
    # are still played, in their causal place, and nobody waits for a reader of them)
    listened = [t for t in played if t != names.command
                or (params or {}).get('applied_source') == 'previous_command']
    args = diagnosis_command(opts, params)
    domain = domain_id if domain_id is not None else pick_domain_id()
    logs = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix='fourwia-rediag-'))
    graph = ProcessGraph(logs, domain_id=domain)
    ctx = Context()
    use_fourwia_profiles()
    rclpy.init(context=ctx, domain_id=domain)
    answers: dict[int, Any] = {}
    answers_raw: dict[int, bytes] = {}
    player = None
    listener = None
    try:
        graph.start_node('diagnosis_node', 'fourwia_diagnosis', 'diagnosis_node', args)
        listener = rclpy.create_node('rediagnose_listener', context=ctx)

        def on_answer(data: bytes) -> None:
            msg = deserialize_message(data, FaultDiagnosis)
            stamp = stamp_ns(msg)
            answers[stamp] = msg
            answers_raw[stamp] = bytes(data)

        # Latched like the node's publisher, deep: no answer is lost even if it comes before
        # this reader has matched.
        listener.create_subscription(
            FaultDiagnosis, names.diagnosis, on_answer,
            QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100_000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL), raw=True)

        def answered(msg: Any) -> bool:
            graph.check_alive()
            stamp = triggers.get(id(msg))
            return stamp is None or stamp in answers

        options = PlayOptions(topics=played, start_offset_s=(first_ns - bag_first_ns) / 1e9,
                              duration_s=duration_s, wait_timeout_s=60.0,
                              wait_topics=listened,
                              publisher_depth=1000, ack_timeout_s=10.0)
        lockstep = Lockstep(condition=answered, match='any', timeout_s=timeout_s,
                            on_timeout='continue')
        player = Player(bag, options, lockstep, node_name='rediagnose_player', context=ctx)
        player.executor.add_node(listener)
        deadline = time.monotonic() + 60.0
        while listener.count_publishers(names.diagnosis) < 1:
            graph.check_alive()
            if time.monotonic() > deadline:
                raise GraphError('diagnosis_node: no /fault_diagnosis publisher after 60 s')
            player.executor.spin_once(timeout_sec=0.05)
        say(f'replaying {sum(reader.topics[t].message_count for t in played)} messages of '
            f'{played} into diagnosis_node (domain {domain}, logs in {logs})')
        t0 = time.monotonic()
        result = player.play(order)
        wall = time.monotonic() - t0
        # Answers still in flight (the last sample's, or after a timeout).
        deadline = time.monotonic() + timeout_s
        while not expected <= set(answers) and time.monotonic() < deadline:
            player.executor.spin_once(timeout_sec=0.05)
        player.executor.remove_node(listener)
    finally:
        if player is not None:
            player.destroy_node()
        if listener is not None:
            listener.destroy_node()
        rclpy.try_shutdown(context=ctx)
        codes = graph.stop()
    if codes.get('diagnosis_node') != 0:
        raise GraphError(f'diagnosis_node exited with {codes.get("diagnosis_node")}: '
                         f'{graph.processes["diagnosis_node"].tail(5)}')
    if graph.tracebacks():
        raise GraphError(f'traceback on stderr of diagnosis_node (logs in {logs})')

    if end_ns is not None:
        # Compare what was played: the samples up to the last one played.
        last = max(expected | {0})
        recorded = {s: m for s, m in recorded.items() if s <= last}
    mismatches, max_diff, first = compare(recorded, answers, atol)
    common = sorted(set(recorded) & set(answers))
    return RediagnoseResult(
        recorded=len(recorded), replayed=len(answers), compared=len(common),
        identical_bytes=sum(recorded_raw[s] == answers_raw[s] for s in common),
        mismatches=mismatches, missing=sorted(set(recorded) - set(answers)),
        extra=sorted(set(answers) - set(recorded)), max_abs_diff=max_diff,
        first_mismatch=first, atol=atol, published=result.published,
        lockstep_timeouts=result.lockstep_timeouts, wall_time_s=wall,
        diagnosis_params=[a for a in args if a not in ('--ros-args', '-p')])


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog='rediagnose.py',
        description="Replay a recorded run's sensor and command topics into a fresh "
        'diagnosis_node (lockstep) and compare its /fault_diagnosis with the recorded one.')
    ap.add_argument('bag', help='bag directory written by bringup.py --record')
    ap.add_argument('--atol', type=float, default=0.0,
                    help='tolerance of the comparison (default 0: bit-exact values)')
    ap.add_argument('--param', action='append', default=[], metavar='NAME=VALUE',
                    help='override a diagnosis_node parameter (repeatable; YAML value)')
    ap.add_argument('--duration', type=float, default=None, metavar='S',
                    help='replay only the first S seconds of the bag')
    ap.add_argument('--timeout', type=float, default=10.0, metavar='S',
                    help='per-sample wait for the answer')
    ap.add_argument('--domain-id', type=int, default=None, metavar='N')
    ap.add_argument('--log-dir', default=None, metavar='DIR')
    ap.add_argument('--json', default=None, metavar='FILE', help='write the result as JSON')
    ap.add_argument('--quiet', action='store_true')
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: exit 0 if the diagnoses agree, 1 if not, 2 on bad input."""
    args = build_parser().parse_args(argv)
    params = {}
    for item in args.param:
        name, sep, value = item.partition('=')
        if not sep or not name:
            print(f'rediagnose.py: error: --param expects NAME=VALUE, got {item!r}',
                  file=sys.stderr)
            return 2
        params[name] = yaml.safe_load(value)

    def say(text: str) -> None:
        if not args.quiet:
            print(f'[rediagnose] {text}', file=sys.stderr, flush=True)

    try:
        result = rediagnose(args.bag, params=params, atol=args.atol,
                            duration_s=args.duration, domain_id=args.domain_id,
                            log_dir=args.log_dir, timeout_s=args.timeout, progress=say)
    except (ValueError, FileNotFoundError) as err:
        print(f'rediagnose.py: error: {err}', file=sys.stderr)
        return 2
    except GraphError as err:
        print(f'rediagnose.py: FAILED: {err}', file=sys.stderr)
        return 1
    out = result.to_dict()
    text = json.dumps(out, indent=2, default=float)
    if args.json:
        Path(args.json).write_text(text + '\n')
    say(f'{result.compared} stamps compared in {result.wall_time_s:.1f} s: '
        f'{len(result.mismatches)} differ (atol {result.atol:g}), {len(result.missing)} missing, '
        f'{len(result.extra)} extra, {result.identical_bytes} byte-identical; '
        + ('AGREE' if result.agree else f'DISAGREE ({result.first_mismatch})'))
    if not args.json:
        print(text)
    return 0 if result.agree else 1


if __name__ == '__main__':
    sys.exit(main())
