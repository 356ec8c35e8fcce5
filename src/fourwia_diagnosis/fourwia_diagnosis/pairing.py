"""Which control signals were applied over the period before a sensor sample (pure; used by
the node and by the in-process loop alike).

**The rule: the sample says it.** Each sample carries the torque setpoint the motor drivers
executed over the period ending at its stamp (``SensorSample.applied_torque_nm``: the plant's
k0 u after its clamp, hold or safe ramp; on CAN the command whose counter the inverter echoed).
:func:`applied_control` turns it into u = T / k0 (clipped as the drivers clip). Nothing is
assumed about when the controller answered: a late controller, a held command or the plant's
safe ramp are diagnosed with what was really applied, and no sample waits for a command. A
sample without the field, with the wrong number of values or with a value unknown (NaN) is
"cannot tell" (reasons ``applied_missing``, ``applied_bad_length``, ``applied_unknown``).

**The old rule, for recordings made before the field existed** (:class:`CommandPairing`,
diagnosis_node ``applied_source: previous_command``): the sample stamped t_k is diagnosed with
the command stamped t_{k-1} (zero for the first sample of a run). It is right only while every
command reaches the plant within one period; a controller one period late makes it pair
sample k with command k-1 while the plant applied k-2 (test_late_controller.py shows the
wrong k_hat it gives). Samples are answered in stamp order; one whose command has not come
waits, and is given up ("cannot tell", ``missing_command``) once a newer sample is here
(realtime) or after ``max_wait_s`` (lockstep, where the command is only late).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fourwia_model.actuators import applied_u

MAX_COMMANDS = 200
"""Commands kept (the oldest are dropped first)."""


def applied_control(sample: Any, k0: float, u_min: float, u_max: float
                    ) -> tuple[np.ndarray | None, str]:
    """The control signals a sample says were applied over the period before it.

    :param sample: a SensorSample (its ``applied_torque_nm``, N m).
    :param k0: nominal motor gain, N m per unit u.
    :param u_min: lower control-signal limit (-).
    :param u_max: upper control-signal limit (-).
    :return: (u [4], '') or (None, reason): ``applied_missing`` (not reported),
        ``applied_bad_length`` (not four values), ``applied_unknown`` (a value not finite).
    """
    torque = getattr(sample, 'applied_torque_nm', None)
    if torque is None:
        return None, 'applied_missing'
    torque = np.asarray(torque, dtype=float)
    if torque.shape != (4,):
        return None, 'applied_bad_length'
    if not np.all(np.isfinite(torque)):
        return None, 'applied_unknown'
    return applied_u(torque, k0, u_min, u_max), ''


@dataclass
class PendingSample:
    """A sample waiting for its command.

    :param t_ns: sample stamp (ns).
    :param sample: the SensorSample, or None when it cannot be used.
    :param prev_ns: stamp of the command it needs (ns); None for the first sample.
    :param reason: why it cannot be used ('' when it can).
    :param since_s: wall time it arrived (s).
    """

    t_ns: int
    sample: Any
    prev_ns: int | None
    reason: str
    since_s: float


@dataclass
class Paired:
    """A sample ready to be answered.

    :param t_ns: sample stamp (ns).
    :param sample: the SensorSample; None = answer "cannot tell" (see ``reason``).
    :param u: the control signals applied before it [4] (None with ``sample`` None).
    :param reason: '' or why it is "cannot tell" (e.g. ``missing_command``).
    :param prev_ns: stamp of the command it needed (ns), None for the first sample.
    :param waited_s: wall time it waited for its command (s).
    """

    t_ns: int
    sample: Any
    u: np.ndarray | None
    reason: str
    prev_ns: int | None
    waited_s: float = 0.0


@dataclass
class CommandPairing:
    """The pairing state: commands by stamp and the samples waiting for theirs."""

    commands: OrderedDict[int, np.ndarray] = field(default_factory=OrderedDict)
    pending: OrderedDict[int, PendingSample] = field(default_factory=OrderedDict)
    prev_ns: int | None = None          # stamp of the newest sample taken (ns)
    newest_cmd_ns: int | None = None    # stamp of the newest command (ns)

    def add_sample(self, t_ns: int, sample: Any, reason: str = '', now_s: float = 0.0) -> None:
        """Queue a sample (stamps increasing); ``sample`` None = unusable for ``reason``."""
        self.pending[t_ns] = PendingSample(t_ns, sample, self.prev_ns, reason, now_s)
        self.prev_ns = t_ns

    def add_command(self, t_ns: int, u: np.ndarray) -> None:
        """Record the control signals u [4] applied from stamp t_ns (ns) on."""
        self.commands[t_ns] = u
        if self.newest_cmd_ns is None or t_ns > self.newest_cmd_ns:
            self.newest_cmd_ns = t_ns
        while len(self.commands) > MAX_COMMANDS:
            self.commands.popitem(last=False)

    def pop_ready(self, now_s: float = 0.0, max_wait_s: float | None = None) -> list[Paired]:
        """The waiting samples that can be answered now, in order.

        :param now_s: wall time (s).
        :param max_wait_s: None (realtime): a sample without its command is given up as soon
            as a newer one is waiting; a number (lockstep): only after waiting this long (s).
        :return: the samples to answer; the first one still waiting stays queued.
        """
        out = []
        pending = self.pending
        while pending:
            p = next(iter(pending.values()))
            if p.sample is None:
                pending.popitem(last=False)
                out.append(Paired(p.t_ns, None, None, p.reason, p.prev_ns))
                continue
            if p.prev_ns is None:
                u = np.zeros(4)   # the first sample: nothing was applied before it
                waited = 0.0
            elif p.prev_ns in self.commands:
                u = self.commands[p.prev_ns]
                waited = now_s - p.since_s
            elif (max_wait_s is None and len(pending) > 1) or (
                    max_wait_s is not None and now_s - p.since_s > max_wait_s):
                # the command for this one never came: the plant applied something unseen
                pending.popitem(last=False)
                out.append(Paired(p.t_ns, None, None, 'missing_command', p.prev_ns))
                continue
            else:
                break
            pending.popitem(last=False)
            out.append(Paired(p.t_ns, p.sample, u, '', p.prev_ns, waited))
        return out
