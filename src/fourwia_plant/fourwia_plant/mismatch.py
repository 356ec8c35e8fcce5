"""Plant-side departures from the nominal model: a true tire that differs from the model's, and
wheel-speed sensor faults. Simulator only: the diagnoser and controller keep the nominal model and
see the faulty readings as a car's would be.

Tire mismatch (``--plant-tire``): scale factors on the plant's true Magic Formula coefficients
(eq. 10), ``KEY=FACTOR[,KEY=FACTOR...]`` with KEY one of ``B``, ``C``, ``D``, ``E`` (both the
longitudinal and the lateral curve; D scales the peak factor ``D_scale``), optionally prefixed by
an axle: ``front.B=0.8,rear.D=1.2``. Factors multiply; ``B=0.9,front.B=0.9`` gives front B 0.81.
A scaled C must stay in (1, 2) and a scaled E <= 1 (the curve must keep its peak). The packaged
tire has E = 0, so an E factor changes nothing for it.

Sensor faults (``--sensor-fault``): ``WHEEL:KIND:VALUE@SECONDS``, from SECONDS on:

* ``bias``: the wheel-speed reading is offset by VALUE rad/s;
* ``scale``: the reading is multiplied by VALUE (e.g. 1.05: a wrong tooth count or tire radius);
* ``stuck``: the reading freezes at VALUE rad/s, or at its value at the onset with VALUE ``hold``;
* ``dropout``: each sample is lost with probability VALUE in (0, 1]; a lost sample reads 0 rad/s,
  as a wheel-speed sensor that stops sending pulses does (1 = a dead sensor). The draws come from
  their own seeded generator, so the sensor noise is the same with and without the fault.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

from fourwia_model import WHEELS
from fourwia_model.tire import TireModel

TIRE_KEYS = ('B', 'C', 'D', 'E')
AXLES = ('front', 'rear')
SENSOR_FAULT_KINDS = ('bias', 'scale', 'stuck', 'dropout')
_TIRE_ARGS = ('b_long', 'c_long', 'e_long', 'b_lat', 'c_lat', 'e_lat', 'd_scale_long',
              'd_scale_lat', 'mu_ref', 'mu_min_shape')
_ATTRS = {'B': ('b_long', 'b_lat'), 'C': ('c_long', 'c_lat'), 'D': ('d_scale_long', 'd_scale_lat'),
          'E': ('e_long', 'e_lat')}


def parse_plant_tire(spec: str | None) -> dict[str, dict[str, float]]:
    """``'B=0.8,rear.D=1.2'`` -> {'front': {'B': 0.8, 'C': 1, 'D': 1, 'E': 1}, 'rear': {...}}.

    :param spec: the option text; None or '' or 'nominal' = no mismatch (all factors 1)
    :raises ValueError: unknown key or axle, a factor that is not a finite number > 0
    """
    out = {axle: dict.fromkeys(TIRE_KEYS, 1.0) for axle in AXLES}
    if spec is None or not str(spec).strip() or str(spec).strip().lower() == 'nominal':
        return out
    for item in str(spec).split(','):
        item = item.strip()
        if not item:
            continue
        key, sep, value = item.partition('=')
        key = key.strip()
        axle, dot, name = key.rpartition('.')
        axles = AXLES if not dot else (axle.strip().lower(),)
        name = name.strip().upper()
        if not sep or name not in TIRE_KEYS or any(a not in AXLES for a in axles):
            raise ValueError(f'bad --plant-tire item {item!r}: expected [front.|rear.]KEY=FACTOR '
                             f'with KEY one of {", ".join(TIRE_KEYS)}, e.g. "B=0.8,rear.D=1.2"')
        try:
            factor = float(value)
        except ValueError:
            raise ValueError(f'bad --plant-tire item {item!r}: factor {value!r} is not a number'
                             ) from None
        if not (math.isfinite(factor) and factor > 0.0):
            raise ValueError(f'bad --plant-tire item {item!r}: factor must be > 0')
        for a in axles:
            out[a][name] *= factor
    return out


def scaled_tire(tire: TireModel, factors: dict[str, float]) -> TireModel:
    """The tire with its B, C, D, E scaled by factors (missing keys: 1).

    :raises ValueError: when a scaled coefficient leaves its valid range (C in (1, 2), E <= 1)
    """
    kwargs = {name: getattr(tire, name) for name in _TIRE_ARGS}
    for key, factor in factors.items():
        for attr in _ATTRS[key]:
            kwargs[attr] = kwargs[attr] * float(factor)
    try:
        return TireModel(**kwargs)
    except ValueError as exc:
        raise ValueError(f'--plant-tire {factors}: {exc}') from None


def plant_tires(spec: str | None, tire: TireModel) -> tuple[TireModel, TireModel]:
    """(front, rear) true tires of the plant for a ``--plant-tire`` spec.

    :param spec: see :func:`parse_plant_tire`
    :param tire: the nominal tire the factors apply to
    """
    factors = parse_plant_tire(spec)
    return scaled_tire(tire, factors['front']), scaled_tire(tire, factors['rear'])


def is_nominal(spec: str | None) -> bool:
    """True when the spec changes no coefficient."""
    factors = parse_plant_tire(spec)
    return all(v == 1.0 for axle in factors.values() for v in axle.values())


@dataclass(frozen=True)
class SensorFault:
    """One wheel-speed sensor fault (see the module doc).

    :param wheel: wheel index 0..3 (fl, fr, rl, rr)
    :param kind: 'bias', 'scale', 'stuck' or 'dropout'
    :param value: rad/s (bias, stuck), factor (scale), probability (dropout); NaN = stuck 'hold'
    :param onset_s: onset time, s (>= 0)
    """

    wheel: int
    kind: str
    value: float
    onset_s: float

    def __post_init__(self) -> None:
        if not (isinstance(self.wheel, int) and 0 <= self.wheel <= 3):
            raise ValueError(f'sensor fault wheel must be 0..3 ({WHEELS}), got {self.wheel!r}')
        if self.kind not in SENSOR_FAULT_KINDS:
            raise ValueError(f'sensor fault kind must be one of {SENSOR_FAULT_KINDS}, '
                             f'got {self.kind!r}')
        if not (math.isfinite(self.onset_s) and self.onset_s >= 0.0):
            raise ValueError(f'sensor fault onset must be >= 0 s, got {self.onset_s!r}')
        if self.kind == 'stuck' and math.isnan(self.value):
            return
        if not math.isfinite(self.value):
            raise ValueError(f'sensor fault value must be finite, got {self.value!r}')
        if self.kind == 'dropout' and not 0.0 < self.value <= 1.0:
            raise ValueError(f'dropout probability must be in (0, 1], got {self.value!r}')
        if self.kind == 'scale' and self.value <= 0.0:
            raise ValueError(f'sensor scale factor must be > 0, got {self.value!r}')

    @property
    def spec(self) -> str:
        """The text form (what parse_sensor_fault reads)."""
        value = 'hold' if math.isnan(self.value) else f'{self.value:g}'
        return f'{WHEELS[self.wheel]}:{self.kind}:{value}@{self.onset_s:g}'


def parse_sensor_fault(spec: str) -> SensorFault:
    """``'rr:bias:1.5@3'`` -> SensorFault.

    :raises ValueError: on a malformed spec, with the expected form
    """
    text = str(spec).strip()
    form = ('expected WHEEL:KIND:VALUE@SECONDS with KIND bias|scale|stuck|dropout, e.g. '
            '"rr:bias:1.5@3", "fl:stuck:hold@2", "rl:dropout:0.2@1"')
    try:
        head, at, onset = text.rpartition('@')
        wheel, kind, value = head.split(':')
        wheel = wheel.strip().lower()
        kind = kind.strip().lower()
        if not at or wheel not in WHEELS:
            raise ValueError('wheel')
        onset_s = float(onset)
        val = math.nan if (kind == 'stuck' and value.strip().lower() == 'hold') else float(value)
    except ValueError:
        raise ValueError(f'bad --sensor-fault {spec!r}: {form}') from None
    try:
        return SensorFault(WHEELS.index(wheel), kind, val, onset_s)
    except ValueError as exc:
        raise ValueError(f'bad --sensor-fault {spec!r}: {exc}') from None


def parse_sensor_faults(specs: str | Sequence | None) -> list[SensorFault]:
    """Specs (a string, comma-separated, or a list of strings / SensorFault) -> list.

    None, '' or 'none' = no sensor fault.
    """
    if specs is None:
        return []
    if isinstance(specs, (str, SensorFault)):
        specs = [specs]
    out = []
    for item in specs:
        if isinstance(item, SensorFault):
            out.append(item)
            continue
        for part in str(item).split(','):
            part = part.strip()
            if part and part.lower() != 'none':
                out.append(parse_sensor_fault(part))
    return out


class SensorFaultInjector:
    """Applies sensor faults to the wheel-speed readings of each sample.

    :param faults: the faults
    :param seed: seed of the dropout draws (their own generator)
    """

    def __init__(self, faults: Sequence[SensorFault], seed: int = 0) -> None:
        self.faults = list(faults)
        self._seed = int(seed)
        self.reset()

    def reset(self) -> None:
        """Back to t = 0 (held stuck values forgotten, dropout draws restarted)."""
        self._rng = np.random.default_rng([self._seed, 0x5E45])
        self._held: dict[int, float] = {}

    def __bool__(self) -> bool:
        return bool(self.faults)

    def apply(self, t_s: float, omega: np.ndarray) -> np.ndarray:
        """The faulty readings at time t_s (omega is not modified).

        :param t_s: sample time, s
        :param omega: the healthy readings [4], rad/s
        """
        out = np.array(omega, dtype=float)
        for n, f in enumerate(self.faults):
            if t_s + 1e-9 < f.onset_s:
                continue
            i = f.wheel
            if f.kind == 'bias':
                out[i] += f.value
            elif f.kind == 'scale':
                out[i] *= f.value
            elif f.kind == 'stuck':
                if n not in self._held:
                    self._held[n] = float(out[i]) if math.isnan(f.value) else f.value
                out[i] = self._held[n]
            elif self._rng.random() < f.value:   # dropout
                out[i] = 0.0
        return out

    def active(self, t_s: float) -> list[SensorFault]:
        """The faults in effect at t_s."""
        return [f for f in self.faults if t_s + 1e-9 >= f.onset_s]


__all__ = ['SensorFault', 'SensorFaultInjector', 'parse_plant_tire', 'parse_sensor_fault',
           'parse_sensor_faults', 'plant_tires', 'scaled_tire', 'is_nominal']
