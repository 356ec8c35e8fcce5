"""Sensors: the measurements the paper assumes (Sec. 2.1) with configurable noise, bias and rate.

Channels: wheel speeds [4], Vx, Vy, yaw rate, ax, ay (body-frame CG accelerations), road-wheel
angle and the pose (x, y, psi; e.g. GPS, for path plots). Each channel gets
``value + bias + std * N(0, 1)`` drawn from the caller's seeded ``numpy.random.Generator``
(repeatable). 'perfect' = zero noise and bias.
"""

import math
import os
from typing import Dict

import numpy as np

from fourwia_model.contracts import SensorSample
from fourwia_model.params import config_dir, read_param_file

from .vehicle import VehicleState

CHANNELS = ('omega_radps', 'vx_mps', 'vy_mps', 'yaw_rate_radps', 'ax_mps2', 'ay_mps2', 'delta_rad',
            'x_m', 'y_m', 'psi_rad')
DEFAULT_NOISE_STD = {'omega_radps': 0.02, 'vx_mps': 0.05, 'vy_mps': 0.02, 'yaw_rate_radps': 0.002,
                     'ax_mps2': 0.05, 'ay_mps2': 0.05, 'delta_rad': 0.0005, 'x_m': 0.02,
                     'y_m': 0.02, 'psi_rad': 0.002}


class SensorModel:
    """Noisy, biased, sampled measurements of a VehicleState.

    :param noise_std: channel -> standard deviation (missing channels: 0). ``omega_radps`` may be a
        scalar or 4 values.
    :param bias: channel -> constant bias (missing: 0); ``omega_radps`` scalar or 4 values.
    :param rate_hz: sample rate, Hz (> 0).
    :raises ValueError: unknown channel, negative std, non-finite values, rate <= 0.
    """

    def __init__(self, noise_std: Dict[str, float | list] | None = None,
                 bias: Dict[str, float | list] | None = None,
                 rate_hz: float = 200.0) -> None:
        self.noise_std = self._table('noise_std', noise_std or {})
        self.bias = self._table('bias', bias or {})
        if np.any(self.noise_std < 0.0):
            raise ValueError('sensor noise std must be >= 0')
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f'sensor rate_hz must be > 0, got {rate_hz!r}')
        self.rate_hz = float(rate_hz)
        self._any_noise = bool(np.any(self.noise_std > 0.0))

    @staticmethod
    def _table(what: str, values: Dict[str, float | list]) -> np.ndarray:
        """Pack into a 13-vector: omega[4], then the 9 scalar channels in CHANNELS order."""
        out = np.zeros(13)
        for key, value in values.items():
            if key not in CHANNELS:
                raise ValueError(f'unknown sensor channel {key!r} in {what}; known: {CHANNELS}')
            arr = np.asarray(value, dtype=float)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f'sensor {what}.{key} must be finite, got {value!r}')
            if key == 'omega_radps':
                if arr.ndim > 1 or arr.size not in (1, 4):
                    raise ValueError(f'sensor {what}.{key} must be a scalar or 4 values, '
                                     f'got {value!r}')
                out[0:4] = np.broadcast_to(arr.reshape(-1), (4,))
            else:
                if arr.ndim != 0:
                    raise ValueError(f'sensor {what}.{key} must be a scalar, got {value!r}')
                out[4 + CHANNELS.index(key) - 1] = float(arr)
        return out

    @classmethod
    def perfect(cls, rate_hz: float = 200.0) -> 'SensorModel':
        """Noise- and bias-free sensors.

        :param rate_hz: sample rate, Hz.
        """
        return cls({}, {}, rate_hz)

    @classmethod
    def default(cls, rate_hz: float = 200.0) -> 'SensorModel':
        """The default realistic-but-small noise of config/sensors.yaml, no bias.

        :param rate_hz: sample rate, Hz.
        """
        return cls(dict(DEFAULT_NOISE_STD), {}, rate_hz)

    @property
    def is_perfect(self) -> bool:
        """True when noise and bias are all zero."""
        return not self._any_noise and not bool(np.any(self.bias != 0.0))

    def sample(self, state: VehicleState, delta: float,
               rng: np.random.Generator | None = None) -> SensorSample:
        """Measure a state.

        :param state: true state.
        :param delta: true road-wheel angle, rad.
        :param rng: seeded generator for the noise (None: no noise, bias only).
        :returns: SensorSample stamped with state.t_s.
        """
        om = state.omega_radps
        truth = np.array([om[0], om[1], om[2], om[3], state.vx_mps, state.vy_mps,
                          state.yaw_rate_radps, state.ax_mps2, state.ay_mps2, float(delta),
                          state.x_m, state.y_m, state.psi_rad])
        meas = truth + self.bias
        if self._any_noise and rng is not None:
            meas = meas + self.noise_std * rng.standard_normal(13)
        v = meas.tolist()
        return SensorSample(float(state.t_s), meas[0:4].copy(), v[4], v[5], v[6], v[7], v[8],
                            v[9], v[10], v[11], v[12])


def default_sensors_yaml() -> str:
    """Path of the packaged sensors.yaml."""
    return os.path.join(config_dir('fourwia_plant'), 'sensors.yaml')


def load_sensor_model(path: str | None = None, preset: str | None = None) -> SensorModel:
    """Build a SensorModel from a ROS parameter file (keys ``sensors.*``).

    :param path: YAML path; None = packaged config/sensors.yaml.
    :param preset: 'default' or 'perfect'; None = the file's ``sensors.preset``.
    :raises ValueError: sensors.preset or sensors.rate_hz missing, an unknown sensors.* key,
        unknown preset or bad values.
    """
    path = path or default_sensors_yaml()
    flat = read_param_file(path)
    for key in ('sensors.preset', 'sensors.rate_hz'):
        if key not in flat:
            raise ValueError(f'{path}: {key} missing')
    for key in flat:
        if key.startswith('sensors.') and key not in ('sensors.preset', 'sensors.rate_hz') \
                and not key.startswith(('sensors.noise_std.', 'sensors.bias.')):
            raise ValueError(f'{path}: unknown key {key}')
    chosen = preset if preset is not None else flat['sensors.preset']
    rate = float(flat['sensors.rate_hz'])
    if chosen == 'perfect':
        return SensorModel.perfect(rate)
    if chosen != 'default':
        raise ValueError(f"unknown sensor preset {chosen!r}; use 'default' or 'perfect'")
    noise = {k[len('sensors.noise_std.'):]: v for k, v in flat.items()
             if k.startswith('sensors.noise_std.')}
    bias = {k[len('sensors.bias.'):]: v for k, v in flat.items() if k.startswith('sensors.bias.')}
    return SensorModel(noise, bias, rate)
