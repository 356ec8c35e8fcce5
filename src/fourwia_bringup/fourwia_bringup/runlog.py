"""Build a run's log (fourwia_eval.closed_loop's column names) from the graph's messages.

Shared by the live bringup monitor (``bringup.Monitor.log``) and the bag report
(``fourwia_bringup.report``): both collect the messages of the run keyed by header stamp and
turn them into the same arrays, so a run scored live and the same run scored from its bag give
the same numbers. No rclpy import: the messages only need the attributes of their types
(rclpy classes, or any object with the same fields).

Rows are the plant truth samples in sim-time order; every other topic is joined by stamp (a
missing answer gives NaN, or False for flags).
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from fourwia_eval.closed_loop import summarize

# Topic -> which store of :class:`RunRecords` keeps its messages.
LOG_TOPICS = {
    '/truth/plant': 'truth',
    '/fault_diagnosis': 'diag',
    '/wheel_torque_cmd': 'cmd',
    '/controller/status': 'status',
    '/driver/reference': 'ref',
}


def stamp_ns(msg: Any) -> int:
    """Header stamp of a message in nanoseconds."""
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def build_log(truth: Mapping[int, Any], diag: Mapping[int, Any], cmd: Mapping[int, Any],
              status: Mapping[int, Any], ref: Mapping[int, Any]) -> dict[str, Any]:
    """Arrays in the layout of fourwia_eval.closed_loop's log (rows: truth samples).

    :param truth: stamp (ns) -> fourwia_msgs/PlantTruth.
    :param diag: stamp -> fourwia_msgs/FaultDiagnosis.
    :param cmd: stamp -> sensor_msgs/JointState (the /wheel_torque_cmd answering the sample).
    :param status: stamp -> fourwia_msgs/ControllerStatus.
    :param ref: stamp -> fourwia_msgs/DriverReference.
    :return: column name -> numpy array (plus 'stamps_ns', the row stamps).
    """
    stamps = sorted(truth, key=lambda s: truth[s].sim_time)
    # A resent sample has the same stamp: dict keys already merged them.
    n = len(stamps)
    log: dict[str, Any] = {}

    def col(name, values):
        log[name] = np.array(values, dtype=float)

    tr = [truth[s] for s in stamps]
    col('t_s', [m.sim_time for m in tr])
    col('x_m', [m.x for m in tr])
    col('y_m', [m.y for m in tr])
    col('psi_rad', [m.yaw for m in tr])
    col('vx_mps', [m.vx for m in tr])
    col('vy_mps', [m.vy for m in tr])
    col('yaw_rate_radps', [m.yaw_rate for m in tr])
    col('delta_rad', [m.road_wheel_angle for m in tr])
    log['k_true'] = np.array([list(m.k) for m in tr], dtype=float).reshape(n, 4)
    log['torque_nm'] = np.array([list(m.torque) for m in tr], dtype=float).reshape(n, 4)
    log['omega_radps'] = np.array([list(m.omega) for m in tr], dtype=float).reshape(n, 4)
    col('mu_true', [m.mu for m in tr])
    nan4 = [math.nan] * 4
    col('v_des_mps', [ref[s].desired_speed if s in ref else math.nan for s in stamps])
    for key, field in (('mu_hat', 'mu_hat'), ('k_hat', 'k_hat'), ('phi_nm', 'phi'),
                       ('e_k', 'e_k'), ('e_k_threshold', 'threshold')):
        log[key] = np.array([list(getattr(diag[s], field)) if s in diag else nan4
                             for s in stamps], dtype=float).reshape(n, 4)
    # the flags are latched: a stamp without a diagnosis (lost or late in realtime) keeps the
    # last ones, so a missing message is not scored as a flag falling and rising again
    flags, last = [], [False] * 4
    for s in stamps:
        if s in diag:
            last = list(diag[s].faulty)
        flags.append(last)
    log['faulty'] = np.array(flags, dtype=bool).reshape(n, 4)
    log['excited'] = np.array([list(diag[s].excited) if s in diag else [False] * 4
                               for s in stamps], dtype=bool).reshape(n, 4)
    for key in ('mu_observable', 'sensor_fault'):
        log[key] = np.array([list(getattr(diag[s], key)) if s in diag else [False] * 4
                             for s in stamps], dtype=bool).reshape(n, 4)
    last = diag[stamps[-1]] if stamps and stamps[-1] in diag else None
    log['sensor_fault_kind'] = list(last.sensor_fault_kind) if last is not None else [''] * 4
    col('stiffness_factor', [diag[s].stiffness_factor if s in diag else math.nan
                             for s in stamps])
    log['torque_cmd_nm'] = np.array([list(cmd[s].effort) if s in cmd else nan4
                                     for s in stamps], dtype=float).reshape(n, 4)
    log['gains_used'] = np.array([list(status[s].gains_used) if s in status else nan4
                                  for s in stamps], dtype=float).reshape(n, 4)
    col('iterations', [status[s].solver_iterations if s in status else math.nan
                       for s in stamps])
    col('solve_time_s', [status[s].solve_time if s in status else math.nan for s in stamps])
    log['fallback'] = np.array([bool(status[s].fallback) if s in status else False
                                for s in stamps], dtype=bool)
    log['stamps_ns'] = stamps
    return log


def align_truth(truth: Mapping[int, Any], onboard: Any, max_lag_ns: int) -> dict[int, Any]:
    """Re-key truth samples to the onboard samples they became (--vehicle can).

    Behind CAN the vehicle ECU stamps its truth when it sends a cycle's frames and the bridge
    stamps the sample when the cycle has arrived, later on the same clock by a latency that
    varies (2 ms typical here, more than a period under load, when two cycles can arrive
    between two truth stamps). Each onboard stamp, in order, gets the oldest truth sample not
    yet given, at most ``max_lag_ns`` before it. A truth sample whose frames never made a
    sample is left out once it is older than that (the vehicle stepped, the graph never saw
    the step); until then the pairing is one period off.

    :param onboard: the stamps (ns) the bridge published samples with.
    """
    t_keys = sorted(truth)
    t_arr = np.array(t_keys, dtype=np.int64)
    out: dict[int, Any] = {}
    nxt = 0
    for o in sorted(int(v) for v in onboard):
        nxt = max(nxt, int(np.searchsorted(t_arr, o - max_lag_ns, side='left')))
        if nxt < len(t_keys) and t_keys[nxt] <= o:
            out[o] = truth[t_keys[nxt]]
            nxt += 1
    return out


class RunRecords:
    """Messages of a run keyed by header stamp, per :data:`LOG_TOPICS` store.

    A later message with the same stamp replaces the earlier one (as the live monitor does).
    """

    def __init__(self) -> None:
        self.truth: dict[int, Any] = {}
        self.diag: dict[int, Any] = {}
        self.cmd: dict[int, Any] = {}
        self.status: dict[int, Any] = {}
        self.ref: dict[int, Any] = {}

    def add(self, topic: str, msg: Any) -> None:
        """Keep a message of one of :data:`LOG_TOPICS`.

        :raises KeyError: for another topic.
        """
        getattr(self, LOG_TOPICS[topic])[stamp_ns(msg)] = msg

    def log(self, align_lag_ns: int = 0) -> dict[str, Any]:
        """The log of the messages kept so far (see :func:`build_log`).

        :param align_lag_ns: > 0 (a run through CAN): truth re-keyed to the onboard stamps
            (:func:`align_truth`, the driver reference marking each onboard sample).
        """
        truth = align_truth(self.truth, self.ref, align_lag_ns) if align_lag_ns else self.truth
        return build_log(truth, self.diag, self.cmd, self.status, self.ref)


def score(log: dict[str, Any], opts: Any, scenario: Any, duration: float,
          wall_s: float) -> dict[str, Any]:
    """Summary of a graph run with the keys and definitions of scripts/simulate.py.

    :param log: the run's log (:func:`build_log`).
    :param opts: the run's options (fourwia_bringup.options.build_parser's names).
    :param scenario: the scenario run (fourwia_plant.scenarios.Scenario).
    :param duration: simulated duration, s.
    :param wall_s: wall time of the run, s.
    :return: fourwia_eval.closed_loop.summarize's summary.
    """
    return summarize(log, scenario, controller=opts.controller,
                     faults=opts.fault, mu=opts.mu, driver_lag_s=opts.driver_lag,
                     duration_s=duration, wall_s=wall_s, rng_seed=opts.seed,
                     control_dt=1.0 / opts.rate, plant_tire=getattr(opts, 'plant_tire', None),
                     sensor_faults=getattr(opts, 'sensor_fault', None))
