"""Scenarios of the paper's Sec. 5 as data (config/scenarios/<name>.yaml).

Each file is a ROS parameter file (section ``/plant_node``) with keys ``scenario.*``: name,
description, mu, v0_mps, duration_s, speed_profile.{t_s, v_mps} (piecewise linear, held at the
ends), steering_profile.{t_s, delta_rad} (front road-wheel angle, piecewise linear), an optional
steering_sine.{start_s, period_s, amplitude_rad} (one full sine period added: a single lane
change), faults (text, see motors.parse_faults), constant_torque_nm (diag-* only; absent = closed
loop), k0_override, known_mu, tire_force_disturbance.* (diag-model-error) and driver.* (eq. 47).
"""

from bisect import bisect_right
from dataclasses import dataclass, field
import math
import os
from typing import Any, Dict, List, Sequence, Tuple

import numpy as np

from fourwia_model.params import config_dir, read_param_file

from .motors import FaultSchedule, parse_faults

SCENARIO_NAMES = ('diag-known-mu', 'diag-unknown-mu', 'diag-model-error', 'j-turn', 'lane-change',
                  'straight-line')


def _table(name: str, t: Sequence[float], v: Sequence[float]) -> Tuple[Tuple[float, ...], ...]:
    ta = np.asarray(t, dtype=float)
    va = np.asarray(v, dtype=float)
    if ta.ndim != 1 or ta.shape != va.shape or ta.size < 1:
        raise ValueError(f'{name}: time and value lists must be 1-D of equal non-zero length')
    if not (np.all(np.isfinite(ta)) and np.all(np.isfinite(va))):
        raise ValueError(f'{name}: values must be finite')
    if np.any(np.diff(ta) <= 0.0):
        raise ValueError(f'{name}: times must be strictly increasing')
    return tuple(ta.tolist()), tuple(va.tolist())


def _interp(ts: Tuple[float, ...], vs: Tuple[float, ...], t: float) -> float:
    if t <= ts[0]:
        return vs[0]
    if t >= ts[-1]:
        return vs[-1]
    j = bisect_right(ts, t)
    t0, t1 = ts[j - 1], ts[j]
    return vs[j - 1] + (vs[j] - vs[j - 1]) * (t - t0) / (t1 - t0)


def _slope(ts: Tuple[float, ...], vs: Tuple[float, ...], t: float) -> float:
    if t < ts[0] or t >= ts[-1] or len(ts) < 2:
        return 0.0
    j = bisect_right(ts, t)
    return (vs[j] - vs[j - 1]) / (ts[j] - ts[j - 1])


@dataclass
class Scenario:
    """One driving scenario (SI units).

    :param name: scenario name.
    :param mu: true tire-road friction.
    :param v0_mps: initial speed, m/s.
    :param duration_s: duration, s.
    :param speed_profile: (t_s tuple, v_mps tuple) desired speed, piecewise linear.
    :param steering_profile: (t_s tuple, delta_rad tuple) front road-wheel angle, piecewise linear.
    :param faults: default fault schedule.
    :param constant_torque_nm: per-wheel open-loop torque command (diag-*), None = closed loop.
    :param k0_override: nominal motor gain for this scenario (None = vehicle.yaml).
    :param tire_force_disturbance: None or kwargs of vehicle.TireForceDisturbance.
    :param driver: None or CorrectiveDriver settings (eq. 47).
    :param known_mu: the estimator is given the true friction as configuration (Fig. 3 case).
    :param steering_sine: None or {start_s, period_s, amplitude_rad}: one sine period added.
    :param description: text.
    """

    name: str
    mu: float
    v0_mps: float
    duration_s: float
    speed_profile: Tuple[Tuple[float, ...], Tuple[float, ...]]
    steering_profile: Tuple[Tuple[float, ...], Tuple[float, ...]]
    faults: FaultSchedule = field(default_factory=FaultSchedule)
    constant_torque_nm: float | None = None
    k0_override: float | None = None
    tire_force_disturbance: Dict[str, float] | None = None
    driver: Dict[str, Any] | None = None
    known_mu: bool = False
    steering_sine: Dict[str, float] | None = None
    description: str = ''

    def __post_init__(self) -> None:
        for name in ('mu', 'v0_mps', 'duration_s'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f'scenario {self.name}: {name} must be a finite number')
        if self.mu < 0.0 or self.duration_s <= 0.0 or self.v0_mps < 0.0:
            raise ValueError(f'scenario {self.name}: need mu >= 0, v0_mps >= 0, duration_s > 0')
        self.speed_profile = _table(f'{self.name}.speed_profile', *self.speed_profile)
        self.steering_profile = _table(f'{self.name}.steering_profile', *self.steering_profile)
        if self.constant_torque_nm is not None and not math.isfinite(self.constant_torque_nm):
            raise ValueError(f'scenario {self.name}: constant_torque_nm must be finite')
        if self.k0_override is not None and not self.k0_override > 0.0:
            raise ValueError(f'scenario {self.name}: k0_override must be > 0')
        if self.steering_sine is not None:
            for key in ('start_s', 'period_s', 'amplitude_rad'):
                if key not in self.steering_sine:
                    raise ValueError(f'scenario {self.name}: steering_sine needs {key}')
            if not self.steering_sine['period_s'] > 0.0:
                raise ValueError(f'scenario {self.name}: steering_sine.period_s must be > 0')

    def desired_speed(self, t_s: float) -> float:
        """Desired speed at time t (m/s), linear interpolation, held at the ends."""
        return _interp(*self.speed_profile, t_s)

    def desired_accel(self, t_s: float) -> float:
        """Slope of the desired-speed profile at time t (m/s^2), for feed-forward."""
        return _slope(*self.speed_profile, t_s)

    def steering(self, t_s: float) -> float:
        """Scenario front road-wheel angle at time t (rad), without driver correction."""
        delta = _interp(*self.steering_profile, t_s)
        sine = self.steering_sine
        if sine is not None:
            tau = t_s - sine['start_s']
            if 0.0 <= tau <= sine['period_s']:
                delta += sine['amplitude_rad'] * math.sin(2.0 * math.pi * tau / sine['period_s'])
        return delta


def scenario_dir() -> str:
    """Directory of the packaged scenario files."""
    return os.path.join(config_dir('fourwia_plant'), 'scenarios')


def list_scenarios() -> List[str]:
    """Names of the packaged scenarios (files in config/scenarios)."""
    try:
        files = os.listdir(scenario_dir())
    except FileNotFoundError:
        return []
    return sorted(f[:-5] for f in files if f.endswith('.yaml'))


def _sub(flat: Dict[str, Any], prefix: str) -> Dict[str, Any]:
    return {k[len(prefix):]: v for k, v in flat.items() if k.startswith(prefix)}


def scenario_from_params(flat: Dict[str, Any], source: str = '') -> Scenario:
    """Build a Scenario from a flat parameter dict with keys ``scenario.*``.

    :param flat: flat dict (see :func:`fourwia_model.params.read_param_file`).
    :param source: where it came from, for error messages.
    :raises ValueError: missing or invalid keys.
    """
    sc = _sub(flat, 'scenario.')
    required = ('name', 'mu', 'v0_mps', 'duration_s')
    for key in required:
        if key not in sc:
            raise ValueError(f'{source}: scenario.{key} missing')
    name = str(sc['name'])
    v0 = float(sc['v0_mps'])
    dur = float(sc['duration_s'])
    speed = (sc.get('speed_profile.t_s', [0.0]), sc.get('speed_profile.v_mps', [v0]))
    steer = (sc.get('steering_profile.t_s', [0.0]), sc.get('steering_profile.delta_rad', [0.0]))
    sine = _sub(sc, 'steering_sine.') or None
    dist = _sub(sc, 'tire_force_disturbance.') or None
    driver = _sub(sc, 'driver.') or None
    known = set(required) | {'description', 'faults', 'constant_torque_nm', 'k0_override',
                             'known_mu'}
    for key in sc:
        if key not in known and key.split('.')[0] not in (
                'speed_profile', 'steering_profile', 'steering_sine', 'tire_force_disturbance',
                'driver'):
            raise ValueError(f'{source}: unknown key scenario.{key}')
    ct = sc.get('constant_torque_nm')
    k0o = sc.get('k0_override')
    return Scenario(
        name=name, mu=float(sc['mu']), v0_mps=v0, duration_s=dur, speed_profile=speed,
        steering_profile=steer, faults=parse_faults(sc.get('faults', 'none')),
        constant_torque_nm=None if ct is None else float(ct),
        k0_override=None if k0o is None else float(k0o),
        tire_force_disturbance=None if dist is None else {k: float(v) for k, v in dist.items()},
        driver=driver, known_mu=bool(sc.get('known_mu', False)),
        steering_sine=None if sine is None else {k: float(v) for k, v in sine.items()},
        description=str(sc.get('description', '')))


def load_scenario(name: str) -> Scenario:
    """Load a packaged scenario by name, or a scenario YAML by path.

    :param name: one of :data:`SCENARIO_NAMES` (or a path ending in .yaml).
    :raises ValueError: unknown name (the message lists the known ones) or invalid file.
    """
    if not isinstance(name, str):
        raise ValueError(f'scenario name must be a string, got {name!r}')
    if name.endswith('.yaml') and os.path.isfile(name):
        path = name
    else:
        path = os.path.join(scenario_dir(), f'{name}.yaml')
        if not os.path.isfile(path):
            raise ValueError(f'unknown scenario {name!r}; known: {", ".join(list_scenarios())}')
    return scenario_from_params(read_param_file(path), path)
