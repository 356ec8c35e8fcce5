"""The controller's fault memory: a wheel once flagged faulty stays flagged (with its last k_hat)
until the diagnosis gives it a healthy verdict for clear_s.

A restarted diagnosis starts with no flags and says "cannot tell" while it warms up; without the
memory the controller would drive a failed motor again until the fault is found anew. A
remembered wheel the diagnosis no longer flags is either

* *forgotten*: the diagnosis cannot tell (not excited) or sees it beyond the threshold without
  flagging it (a restart): it stays flagged with the remembered k_hat, and the wheel is probed
  again (``reprobe``: the caller restarts its controller core, so that the wheel gets the probe
  torque and the diagnosis can see it). While a fault is forgotten, a fault the diagnosis
  declares on another wheel is not used: a diagnosis that has lost the first fault isolates
  against a wrong picture of the car (its common-slip rejection assumes the other wheels
  healthy);
* *withdrawn*: the diagnosis gives it a healthy verdict (excited, |e_k| <= threshold): the flag
  was a mistake or the fault went away. It stays flagged until that verdict has lasted clear_s
  (debounce), but with the diagnosis' live k_hat (excited, so current), it does not block flags
  on other wheels, and it is not re-probed (the controller also lets go of its probe bound,
  see controller.py).

Several wheels may be flagged at once (the diagnosis may flag two together): each flagged wheel
is remembered as long as no remembered fault is forgotten. With the diagnosis' latched flags
nothing of this happens in a normal run: the diagnosis output passes unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

from fourwia_model.contracts import DiagnosisOutput


@dataclass
class MemoryEvent:
    """Something the caller should log once.

    :ivar key: event key (for rate-limited logging)
    :ivar text: the message
    :ivar level: 'info' or 'warning'
    """

    key: str
    text: str
    level: str = 'warning'


@dataclass
class FaultMemory:
    """Fault memory of the controller (see the module doc).

    :ivar clear_s: time a remembered wheel must be healthy (excited, |e_k| <= threshold) in the
        diagnosis before it is forgotten, s (>= 0)
    :ivar remembered: wheel index -> last k_hat while flagged, N m per unit u
    :ivar healthy_since: per wheel, diagnosis time the healthy verdict began (None: not healthy)
    :ivar forgotten: the diagnosis does not flag a remembered fault (at the last update)
    :ivar reprobe: the caller should restart its controller core (set when the diagnosis
        forgets a remembered fault; the caller clears it)
    """

    clear_s: float = 0.5   # also the default of controller_node fault_memory_clear_s
    remembered: dict[int, float] = field(default_factory=dict)
    healthy_since: list[float | None] = field(default_factory=lambda: [None] * 4)
    forgotten: bool = False
    reprobe: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.clear_s) and self.clear_s >= 0.0):
            raise ValueError(f'clear_s must be >= 0, got {self.clear_s!r}')

    def take_reprobe(self) -> bool:
        """True once after the diagnosis forgot a remembered fault: the caller restarts its
        controller core so that the wheel is probed again."""
        reprobe, self.reprobe = self.reprobe, False
        return reprobe

    def apply(self, diag: DiagnosisOutput) -> tuple[DiagnosisOutput, list[MemoryEvent]]:
        """The diagnosis as the controller uses it, and the events to log.

        :param diag: the diagnosis output of one stamp (not modified)
        :return: (diag itself when the memory changes nothing, else a corrected copy with
            faulty, k_hat and isolated_wheel from the memory; events)
        """
        events: list[MemoryEvent] = []
        if not self.remembered and not diag.faulty.any():
            return diag, events
        faulty = diag.faulty.copy()
        k_hat = diag.k_hat.copy()
        isolated = int(diag.isolated_wheel)
        memory = self.remembered

        def healthy(i: int) -> bool:
            return bool(diag.excited[i]) and abs(diag.e_k[i]) <= diag.threshold[i]

        forgot = [i for i in memory if not faulty[i] and not healthy(i)]
        ignored = []
        for i in range(4):
            if faulty[i]:
                if forgot and i not in memory:
                    faulty[i] = False             # not used: see the module doc
                    ignored.append(i)
                    continue
                memory[i] = float(k_hat[i])
                self.healthy_since[i] = None
            elif i in memory:
                if healthy(i):
                    if self.healthy_since[i] is None:
                        self.healthy_since[i] = diag.t_s
                        events.append(MemoryEvent(
                            f'withdrawn{i}', f'wheel {i}: the diagnosis calls it healthy; '
                            f'flag kept for {self.clear_s:g} s, live gain estimate used', 'info'))
                    if diag.t_s - self.healthy_since[i] >= self.clear_s:
                        del memory[i]
                        self.healthy_since[i] = None
                        events.append(MemoryEvent(
                            f'cleared{i}', f'wheel {i}: healthy per the diagnosis for '
                            f'{self.clear_s:g} s; fault memory cleared', 'info'))
                        continue
                    memory[i] = float(k_hat[i])   # excited: the live estimate
                else:
                    self.healthy_since[i] = None
                faulty[i] = True
                k_hat[i] = memory[i]
        if ignored:
            events.append(MemoryEvent('ignored', f'diagnosis flags wheel(s) {ignored} but has '
                                      f'not found the remembered fault of wheel {forgot[0]} '
                                      'again: not used'))
        if forgot and not self.forgotten:
            self.reprobe = True
            events.append(MemoryEvent('forgot', f'diagnosis no longer flags wheel {forgot[0]} '
                                      '(restarted?): kept from memory, probed again'))
        self.forgotten = bool(forgot)
        if memory and (isolated < 0 or isolated not in memory):
            isolated = min(memory)
        if (isolated == diag.isolated_wheel and (faulty == diag.faulty).all()
                and (k_hat == diag.k_hat).all()):
            return diag, events
        return replace(diag, faulty=faulty, k_hat=k_hat, isolated_wheel=isolated), events
