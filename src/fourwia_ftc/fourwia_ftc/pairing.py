"""Pairing of state samples with diagnoses: for the sample stamped t_k the controller uses the
diagnosis of the previous sample t_{k-1} (the diagnosis of t_k runs in parallel with the cycle,
as it would onboard).

In lockstep a complete sample waits (``PendingSample``) until exactly that diagnosis is here, so
runs are repeatable; in realtime it takes the newest diagnosis there is and never waits. A
sample that arrives while an older one still waits sends the older one on first (a newer sample
must not be held up by an older one). The in-process loop (fourwia_eval.closed_loop) pairs its
samples with this class in lockstep, as the controller node does.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

from fourwia_model.contracts import DiagnosisOutput, SensorSample


@dataclass
class PendingSample:
    """A complete state sample waiting to be answered.

    :ivar t_ns: its stamp, ns
    :ivar sample: the sample, or None when invalid (answered with the safe command)
    :ivar reference: (desired speed m/s, road-wheel angle rad) of the driver, same stamp
    :ivar prev_ns: stamp of the sample before it (whose diagnosis it is paired with), or None
    :ivar since_wall_s: wall time it became complete, s
    :ivar reason: why it is invalid ('' when valid)
    """

    t_ns: int
    sample: SensorSample | None
    reference: tuple[float, float]
    prev_ns: int | None
    since_wall_s: float
    reason: str = ''


class DiagnosisPairing:
    """Diagnoses by stamp (the last ``keep``), the newest one, and the sample waiting for one.

    :param lockstep: wait for the previous sample's diagnosis (True) or take the newest (False)
    :param keep: how many diagnoses to keep by stamp
    """

    def __init__(self, lockstep: bool, keep: int = 50) -> None:
        self.lockstep = bool(lockstep)
        self.keep = int(keep)
        self.diagnoses: OrderedDict[int, DiagnosisOutput] = OrderedDict()
        self.latest: DiagnosisOutput | None = None      # newest by diagnosis time
        self.newest_ns: int | None = None               # newest diagnosis stamp, ns
        self.pending: PendingSample | None = None
        self.prev_ns: int | None = None                 # stamp of the last sample queued

    def add_diagnosis(self, t_ns: int, diag: DiagnosisOutput) -> bool:
        """Store the diagnosis of stamp t_ns; True when the pending sample waited for it."""
        if self.newest_ns is None or t_ns > self.newest_ns:
            self.newest_ns = t_ns
        self.diagnoses[t_ns] = diag
        while len(self.diagnoses) > self.keep:
            self.diagnoses.popitem(last=False)
        if self.latest is None or diag.t_s >= self.latest.t_s:
            self.latest = diag
        return self.pending is not None and self.pending.prev_ns == t_ns

    def queue(self, t_ns: int, sample: SensorSample | None, reference: tuple[float, float],
              wall_s: float, reason: str = '') -> PendingSample | None:
        """Make the complete sample t_ns the pending one.

        :return: the sample that was still waiting (answer it first), or None
        """
        older = self.pending
        prev_ns, self.prev_ns = self.prev_ns, t_ns
        self.pending = PendingSample(t_ns, sample, reference, prev_ns, wall_s, reason)
        return older

    def ready(self) -> bool:
        """The pending sample can be answered now (always in realtime)."""
        p = self.pending
        return p is not None and (not self.lockstep or p.prev_ns is None
                                  or p.prev_ns in self.diagnoses or p.sample is None)

    def overdue(self, wall_s: float, wait_s: float) -> bool:
        """The pending sample has waited longer than wait_s (wall)."""
        return self.pending is not None and wall_s - self.pending.since_wall_s > wait_s

    def pop(self) -> PendingSample:
        """Take the pending sample (there must be one)."""
        p, self.pending = self.pending, None
        return p

    def diagnosis_for(self, p: PendingSample) -> DiagnosisOutput | None:
        """The diagnosis a sample is answered with: lockstep, that of the sample before it if
        here; otherwise (and for an invalid sample) the newest."""
        if self.lockstep and p.prev_ns is not None and p.sample is not None:
            diag = self.diagnoses.get(p.prev_ns)
            if diag is not None:
                return diag
        if self.lockstep and self.latest is not None and p.sample is not None \
                and self.latest.t_s >= p.sample.t_s:
            # the diagnosis of this very sample (or a later one) came first: not one the
            # controller could have had before it (the run's first sample with the three nodes
            # in one process); the newest one before it, if any
            older = [d for ts, d in self.diagnoses.items() if ts < p.t_ns]
            return older[-1] if older else None
        return self.latest
