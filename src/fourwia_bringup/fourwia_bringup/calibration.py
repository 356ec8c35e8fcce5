"""Threshold-fit data from recorded bags: the recorded diagnosis inputs re-diagnosed in-process.

A calibration engineer records healthy drives of their own car (``bringup.py --record``, or a
car's recorder with the same topics) and fits d0 and the debounce on them
(``scripts/campaign.py fit --bags DIR...``). The decision numbers the fit needs (the residual
after the common-slip rejection, per sample and wheel, and the excitation) are not in
``/fault_diagnosis``, so each bag's inputs are run again through the diagnosis core, as
:mod:`fourwia_bringup.rediagnose` does but in this process (no DDS): the sensor and command
messages in the order the node needs them (:func:`rediagnose.causal_order`), decoded by the
node's own codecs (``fourwia_ros.messages``), clipped to the actuator range as the node does,
each sample with the applied torque it carries (``fourwia_diagnosis.pairing``; a bag recorded
before the samples carried it: the node's old pairing with the previous command) and given to a
``FaultDiagnoser`` with the parameters the run's diagnosis_node had. The answers are compared
with the recorded ``/fault_diagnosis`` (same code, same inputs: identical), so a bag whose
diagnosis this path does not reproduce is refused rather than fitted on.

Only the healthy part of a bag counts: all of it, or up to the first fault onset of the run
(the run description in the bag says which faults the plant injected).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

from nav_msgs.msg import Odometry
import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu, JointState
import yaml

from fourwia_bringup.bag import BagReader, header_stamp_ns
from fourwia_bringup.options import run_options_of_bag
from fourwia_bringup.rediagnose import (
    COMMAND_TOPIC,
    DIAGNOSIS_TOPIC,
    SENSOR_TOPICS,
    causal_order,
    diagnosis_command,
    legacy_pairing_needed,
)
from fourwia_diagnosis.config import _KEY_TO_FIELD, load_diagnosis_config
from fourwia_diagnosis.estimator import FaultDiagnoser
from fourwia_diagnosis.pairing import CommandPairing, applied_control
from fourwia_eval.campaign import traces
from fourwia_eval.closed_loop import parse_faults
from fourwia_model.actuators import applied_u
from fourwia_model.params import load_vehicle_params, with_overrides
from fourwia_model.tire import load_tire_model
from fourwia_msgs.msg import FaultDiagnosis
from fourwia_plant.scenarios import load_scenario
from fourwia_ros.messages import decode_command, decode_part, sample_from_parts

_PART_OF_TOPIC = {'/wheel_states': ('wheel_states', JointState), '/odom': ('odom', Odometry),
                  '/imu': ('imu', Imu)}


@dataclass
class BagDiagnosis:
    """A bag re-diagnosed in-process.

    :param t_s: sample times (s), (N,)
    :param ratio: decision ratio per wheel, (N, 4)
    :param excited: excited flags, (N, 4)
    :param d0_n: the d0 the run's diagnosis used (N)
    :param dt_s: sample period (s)
    :param healthy_end_s: end of the healthy part (first fault onset, or the end)
    :param compared: stamps compared with the recorded /fault_diagnosis
    :param max_k_hat_diff: largest |k_hat recorded - k_hat here| over them
    :param flags_differ: compared stamps whose fault flags differ
    """

    t_s: np.ndarray
    ratio: np.ndarray
    excited: np.ndarray
    d0_n: float
    dt_s: float
    healthy_end_s: float
    compared: int
    max_k_hat_diff: float
    flags_differ: int


def _node_parameters(opts: Any) -> dict[str, Any]:
    """The ``-p key:=value`` parameters bringup gave the run's diagnosis_node."""
    args = diagnosis_command(opts)
    out = {}
    for i, a in enumerate(args):
        if a == '-p' and i + 1 < len(args):
            key, _, text = args[i + 1].partition(':=')
            out[key] = yaml.safe_load(text)
    return out


def rediagnose_in_process(bag: str) -> BagDiagnosis:
    """Re-run the diagnosis core on a bag's recorded inputs (see the module docstring), each
    sample with what it says was applied, as diagnosis_node does (a bag recorded before the
    samples said it: the command of the previous sample, the node's old pairing).

    :raises ValueError: the bag lacks the topics or the run description
    :raises FileNotFoundError: no such bag
    """
    opts = run_options_of_bag(bag)
    scn = load_scenario(opts.scenario)
    params = _node_parameters(opts)
    cfg = load_diagnosis_config(overrides={k: v for k, v in params.items()
                                           if k in _KEY_TO_FIELD})
    nom = load_vehicle_params()
    if 'vehicle.k0' in params:
        nom = with_overrides(nom, k0=float(params['vehicle.k0']))
    dt = 1.0 / float(params.get('rate_hz', opts.rate))
    diagnoser = FaultDiagnoser(nom, load_tire_model(), cfg, dt)
    reader = BagReader(bag)
    absent = [t for t in (*SENSOR_TOPICS, COMMAND_TOPIC) if t not in reader.topics]
    if absent:
        raise ValueError(f'{bag}: topics {absent} not recorded')
    order, _, _ = causal_order(reader, [*SENSOR_TOPICS, COMMAND_TOPIC])
    legacy = legacy_pairing_needed(reader)
    parts: dict[int, dict] = {}
    pairing = CommandPairing()
    answers: dict[int, Any] = {}
    for msg in order:
        stamp = header_stamp_ns(msg.data)
        if msg.topic == COMMAND_TOPIC:
            if not legacy:
                continue
            torque = decode_command(deserialize_message(msg.data, JointState))
            pairing.add_command(stamp, applied_u(torque, nom.k0, nom.u_min, nom.u_max))
            continue
        part, cls = _PART_OF_TOPIC[msg.topic]
        have = parts.setdefault(stamp, {})
        if part in have:
            continue                       # a copy of a re-sent message
        have[part] = decode_part(part, deserialize_message(msg.data, cls))
        if len(have) < 3:
            continue
        sample = sample_from_parts(stamp, have['wheel_states'], have['odom'], have['imu'])
        del parts[stamp]
        if not legacy:
            u, _ = applied_control(sample, nom.k0, nom.u_min, nom.u_max)
            if u is not None:
                answers[stamp] = diagnoser.update(sample, u)
            continue
        pairing.add_sample(stamp, sample)
        for p in pairing.pop_ready():
            if p.sample is not None:
                answers[p.t_ns] = diagnoser.update(p.sample, p.u)
    if not answers:
        raise ValueError(f'{bag}: no complete sample to diagnose')
    stamps = sorted(answers)
    compared, max_diff, flags_differ = 0, 0.0, 0
    if DIAGNOSIS_TOPIC in reader.topics:
        for msg in reader.messages(topics=[DIAGNOSIS_TOPIC]):
            rec = deserialize_message(msg.data, FaultDiagnosis)
            stamp = rec.header.stamp.sec * 1_000_000_000 + rec.header.stamp.nanosec
            mine = answers.get(stamp)
            if mine is None or not rec.inputs_valid:
                continue
            compared += 1
            max_diff = max(max_diff, float(np.max(np.abs(np.asarray(rec.k_hat) - mine.k_hat))))
            flags_differ += int(list(rec.faulty) != [bool(x) for x in mine.faulty])
    t0 = stamps[0]
    faults = parse_faults(opts.fault) if opts.fault else None
    schedule = faults if faults is not None else scn.faults
    t_end = (stamps[-1] - t0) * 1e-9 + dt
    onsets = [f.onset_s for f in schedule.faults]
    return BagDiagnosis(
        t_s=np.array([(s - t0) * 1e-9 for s in stamps]),
        ratio=np.array([answers[s].decision_ratio for s in stamps], dtype=float),
        excited=np.array([answers[s].excited for s in stamps], dtype=bool),
        d0_n=cfg.d0_n, dt_s=dt, healthy_end_s=min([t_end, *onsets]),
        compared=compared, max_k_hat_diff=max_diff, flags_differ=flags_differ)


def bag_blocks(bag: str, tolerance: float = 1e-9) -> list[tuple]:
    """Healthy block tuples (debounce_s, block_start_s, block_len_s, peak_n) of one bag.

    :raises ValueError: the in-process diagnosis does not reproduce the recorded one
    """
    d = rediagnose_in_process(bag)
    if d.compared and (d.max_k_hat_diff > tolerance or d.flags_differ):
        raise ValueError(f'{bag}: the in-process diagnosis differs from the recorded one '
                         f'(k_hat by up to {d.max_k_hat_diff:.3g}, flags at {d.flags_differ} '
                         'stamps): recorded with other code or parameters?')
    keep = d.t_s < d.healthy_end_s
    if not keep.any() or not math.isfinite(d.healthy_end_s):
        return []
    blocks, _ = traces.fit_statistics(d.t_s[keep], d.ratio[keep], d.excited[keep], d0_n=d.d0_n,
                                      dt_s=d.dt_s)
    return blocks
