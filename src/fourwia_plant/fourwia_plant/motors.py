"""In-wheel motor / driver pairs: T_i = k_i u_i (paper eq. 4) and fault schedules of k_i.

A fault scales the gain of one wheel by ``factor`` from ``onset_s`` on, with shape
  * 'step': k = factor*k0 for t >= onset;
  * 'ramp': k goes linearly from k0 at onset to factor*k0 at onset + ramp_s;
  * 'intermittent': within each period_s after onset, the first duty*period_s is faulty, the rest
    healthy.
An optional ``end_s`` ends the fault (healthy again). Several faults on one wheel multiply.

Text form (CLI, scenario YAML): ``'<wheel>:<factor>@<onset_s>[:<shape>[:<p1>[:<p2>]]]'``, e.g.
``'rl:0.6@3'``, ``'rr:0.3@2.3:ramp:1.0'`` (ramp_s), ``'rr:0@2:intermittent:0.5:0.5'`` (period_s,
duty); several separated by commas; ``'none'`` = no fault (:func:`parse_faults`).
"""

from dataclasses import dataclass, field
import math
from typing import List, Sequence

import numpy as np

from fourwia_model import WHEELS

SHAPES = ('step', 'ramp', 'intermittent')


@dataclass(frozen=True)
class Fault:
    """One gain fault.

    :param wheel: wheel index 0..3 (fl, fr, rl, rr).
    :param factor: gain multiplier when fully developed (>= 0; 0.6, 0.3, 0 in the paper).
    :param onset_s: onset time, s.
    :param shape: 'step', 'ramp' or 'intermittent'.
    :param ramp_s: ramp duration for 'ramp', s.
    :param period_s: period for 'intermittent', s.
    :param duty: faulty fraction of each period for 'intermittent' (0..1].
    :param end_s: time the fault disappears (inf = never), s.
    """

    wheel: int
    factor: float
    onset_s: float
    shape: str = 'step'
    ramp_s: float = 0.0
    period_s: float = 0.0
    duty: float = 0.5
    end_s: float = math.inf

    def __post_init__(self) -> None:
        if isinstance(self.wheel, bool) or not isinstance(self.wheel, (int, np.integer)) \
                or not 0 <= int(self.wheel) <= 3:
            raise ValueError(f'fault wheel must be an index 0..3 ({WHEELS}), got {self.wheel!r}')
        for name in ('factor', 'onset_s', 'ramp_s', 'period_s', 'duty'):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f'fault {name} must be a finite number, got {value!r}')
        if self.factor < 0.0:
            raise ValueError(f'fault factor must be >= 0, got {self.factor}')
        if self.onset_s < 0.0:
            raise ValueError(f'fault onset_s must be >= 0, got {self.onset_s}')
        if self.shape not in SHAPES:
            raise ValueError(f'fault shape must be one of {SHAPES}, got {self.shape!r}')
        if self.shape == 'ramp' and self.ramp_s <= 0.0:
            raise ValueError(f'ramp fault needs ramp_s > 0, got {self.ramp_s}')
        if self.shape == 'intermittent':
            if self.period_s <= 0.0:
                raise ValueError(f'intermittent fault needs period_s > 0, got {self.period_s}')
            if not 0.0 < self.duty <= 1.0:
                raise ValueError(f'intermittent fault needs 0 < duty <= 1, got {self.duty}')
        if not self.end_s > self.onset_s:
            raise ValueError(f'fault end_s ({self.end_s}) must be after onset_s ({self.onset_s})')

    def multiplier(self, t_s: float) -> float:
        """Gain multiplier of this fault at time t (1 = healthy).

        :param t_s: time, s.
        """
        if t_s < self.onset_s or t_s >= self.end_s:
            return 1.0
        tau = t_s - self.onset_s
        if self.shape == 'step':
            return self.factor
        if self.shape == 'ramp':
            frac = min(tau / self.ramp_s, 1.0)
            return 1.0 + (self.factor - 1.0) * frac
        phase = math.fmod(tau, self.period_s)
        return self.factor if phase < self.duty * self.period_s else 1.0

    def to_string(self) -> str:
        """Text form accepted by :func:`parse_fault`."""
        text = f'{WHEELS[self.wheel]}:{self.factor:g}@{self.onset_s:g}'
        if self.shape == 'ramp':
            text += f':ramp:{self.ramp_s:g}'
        elif self.shape == 'intermittent':
            text += f':intermittent:{self.period_s:g}:{self.duty:g}'
        return text


@dataclass
class FaultSchedule:
    """A list of faults; gives the true gains k[4] at any time.

    :param faults: the faults.
    """

    faults: List[Fault] = field(default_factory=list)

    def gains(self, t_s: float, k0: float | Sequence[float]) -> np.ndarray:
        """True motor gains at time t.

        :param t_s: time, s.
        :param k0: nominal gain (scalar or per wheel [4]).
        :returns: k[4].
        """
        base = np.broadcast_to(np.asarray(k0, dtype=float), (4,)).copy()
        for f in self.faults:
            base[f.wheel] *= f.multiplier(t_s)
        return base

    def multipliers(self, t_s: float) -> List[float]:
        """Per-wheel gain multipliers (plain floats; plant hot path).

        :param t_s: time, s.
        """
        out = [1.0, 1.0, 1.0, 1.0]
        for f in self.faults:
            out[f.wheel] *= f.multiplier(t_s)
        return out

    def add(self, fault: Fault) -> None:
        """Append a fault.

        :param fault: the fault.
        """
        if not isinstance(fault, Fault):
            raise ValueError(f'expected a Fault, got {fault!r}')
        self.faults.append(fault)

    def first_onset_s(self) -> float | None:
        """Earliest onset time, or None without faults."""
        return min((f.onset_s for f in self.faults), default=None)

    def to_string(self) -> str:
        """Text form accepted by :func:`parse_faults`."""
        return ','.join(f.to_string() for f in self.faults) if self.faults else 'none'


def _wheel_index(name: str) -> int:
    key = name.strip().lower()
    if key in WHEELS:
        return WHEELS.index(key)
    if key.isdigit() and 0 <= int(key) <= 3:
        return int(key)
    raise ValueError(f'unknown wheel {name!r}; use one of {WHEELS}')


def parse_fault(spec: str) -> Fault:
    """Parse ``'<wheel>:<factor>@<onset_s>[:<shape>[:<p1>[:<p2>]]]'`` into a Fault.

    :param spec: e.g. 'rr:0.3@2.3', 'rl:0.6@3:ramp:1', 'rr:0@2:intermittent:0.5:0.5'.
    :raises ValueError: on a malformed string (the caller handles 'none').
    """
    if not isinstance(spec, str):
        raise ValueError(f'fault spec must be a string, got {spec!r}')
    text = spec.strip()
    try:
        head, rest = text.split(':', 1)
        value, tail = rest.split('@', 1)
        parts = tail.split(':')
        wheel = _wheel_index(head)
        factor = float(value)
        onset = float(parts[0])
        shape = parts[1].strip().lower() if len(parts) > 1 else 'step'
        nums = [float(x) for x in parts[2:]]
    except ValueError as exc:
        raise ValueError(f'bad fault spec {spec!r} ({exc}); expected e.g. "rr:0.3@2.3", '
                         '"rl:0.6@3:ramp:1.0", "rr:0@2:intermittent:0.5:0.5"') from None
    if shape == 'step':
        if nums:
            raise ValueError(f'bad fault spec {spec!r}: step takes no parameters')
        return Fault(wheel, factor, onset)
    if shape == 'ramp':
        if len(nums) != 1:
            raise ValueError(f'bad fault spec {spec!r}: ramp needs one parameter ramp_s')
        return Fault(wheel, factor, onset, 'ramp', ramp_s=nums[0])
    if shape == 'intermittent':
        if len(nums) not in (1, 2):
            raise ValueError(f'bad fault spec {spec!r}: intermittent needs period_s[:duty]')
        duty = nums[1] if len(nums) == 2 else 0.5
        return Fault(wheel, factor, onset, 'intermittent', period_s=nums[0], duty=duty)
    raise ValueError(f'bad fault spec {spec!r}: unknown shape {shape!r}; use one of {SHAPES}')


def parse_faults(spec: str | Sequence[str] | None) -> FaultSchedule:
    """Parse a comma-separated list (or a list) of fault specs; 'none', '' or None -> no faults.

    :param spec: fault text(s).
    """
    if spec is None:
        return FaultSchedule([])
    items = spec.split(',') if isinstance(spec, str) else list(spec)
    faults = []
    for item in items:
        if not isinstance(item, str):
            raise ValueError(f'fault spec must be a string, got {item!r}')
        if item.strip().lower() in ('', 'none'):
            continue
        faults.append(parse_fault(item))
    return FaultSchedule(faults)


class MotorSet:
    """Four motors: clamp u to [u_min, u_max], T_cmd = k u (eq. 4), optional first-order response.

    :param u_min: lower control-signal limit.
    :param u_max: upper control-signal limit.
    :param tau_s: torque response time constant, s (0 = instantaneous).
    """

    def __init__(self, u_min: float, u_max: float, tau_s: float) -> None:
        self.u_min, self.u_max, self.tau_s = float(u_min), float(u_max), float(tau_s)

    def clamp(self, u: float) -> float:
        """Clamp one control signal to the driver's range."""
        return self.u_min if u < self.u_min else (self.u_max if u > self.u_max else u)

    def response_factor(self, dt_s: float) -> float:
        """Exact discrete first-order factor 1 - exp(-dt/tau) (1 when tau = 0)."""
        return 1.0 if self.tau_s <= 0.0 else 1.0 - math.exp(-dt_s / self.tau_s)
