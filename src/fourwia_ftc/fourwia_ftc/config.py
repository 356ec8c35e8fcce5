"""Controller configuration: a frozen dataclass read from config/controller.yaml."""

from __future__ import annotations

from dataclasses import dataclass, fields
import math
import os
from typing import Any

from fourwia_model.params import config_dir, read_param_file

MODES = ('ftc', 'no-reconfig', 'open-loop')
# ROS-only keys a controller parameter file may hold; the core accepts and ignores them.
_IGNORED_KEYS = ('use_sim_time',)


@dataclass(frozen=True)
class ControllerConfig:
    """All tunables of the controller; see config/controller.yaml for units and reasoning."""

    mode: str = 'ftc'
    friction_mu_nominal: float = 0.9
    friction_mu_min: float = 0.2
    friction_mu_max: float = 1.2
    friction_use_diagnosis: bool = False
    friction_max_spread: float = 0.1
    friction_min_excited_wheels: int = 2
    reference_yaw_lag_s: float = 0.1
    reference_lateral_lag_s: float = 0.1
    reference_friction_margin: float = 0.85
    reference_v_min_mps: float = 1.0
    reference_accel_limit_mps2: float = 3.0
    smc_k: tuple = (1.5, 0.5, 1.0)
    smc_phi: tuple = (0.3, 0.5, 0.05)
    smc_yaw_integral_gain_1ps: float = 1.0
    smc_yaw_integral_limit_radps: float = 0.05
    smc_wheel_accel_tau_s: float = 0.02
    smc_speed_filter_tau_s: float = 0.1
    smc_drift_filter_tau_s: float = 0.03
    smc_equivalent_control: bool = True
    alloc_q: tuple = (1.0, 0.01, 4.0)
    alloc_b: float = 1e-2
    alloc_u_min: float = 0.0
    alloc_friction_bounds: bool = True
    alloc_friction_margin: float = 0.95
    alloc_min_long_share: float = 0.3
    alloc_reach_tol: float = 0.05
    alloc_coupling_tol: float = 0.1
    alloc_priority_downweight: float = 1e-3
    alloc_clip_to_attainable: bool = True
    alloc_gain_floor_frac: float = 0.05
    alloc_osqp_eps_abs: float = 1e-10
    alloc_osqp_eps_rel: float = 1e-10
    alloc_osqp_max_iter: int = 10000
    alloc_osqp_rho: float = 1.0
    alloc_osqp_adaptive_rho_interval: int = 25
    alloc_osqp_check_termination: int = 5
    diag_k_filter_tau_s: float = 0.05
    diag_k_fall_tau_s: float = 0.0
    diag_k_max_frac: float = 1.0
    diag_probe_u: float = 1.0
    diag_probe_window_s: float = 2.0
    diag_yaw_guard: float = 0.6
    driver_speed_gain_1ps: float = 1.0
    path_feedback: bool = True
    path_heading_gain_1ps: float = 1.2
    path_lateral_gain_1ps2: float = 0.36
    path_correction_limit_radps: float = 0.03
    path_heading_error_limit_rad: float = 0.03
    path_lateral_error_limit_m: float = 1.0
    path_v_min_mps: float = 5.0
    path_pose_filter_tau_s: float = 0.5
    path_settle_s: float = 1.0

    def __post_init__(self) -> None:
        """Validate types and ranges; raise ValueError naming the field."""
        for f in fields(self):
            val = getattr(self, f.name)
            default = f.default
            if isinstance(default, bool):
                if not isinstance(val, bool):
                    raise ValueError(f'{f.name} must be true or false, got {val!r}')
            elif isinstance(default, int):
                if isinstance(val, bool) or not isinstance(val, int):
                    raise ValueError(f'{f.name} must be an integer, got {val!r}')
            elif isinstance(default, float):
                if isinstance(val, bool) or not isinstance(val, (int, float)) \
                        or not math.isfinite(val):
                    raise ValueError(f'{f.name} must be a finite number, got {val!r}')
                object.__setattr__(self, f.name, float(val))
        if self.mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {self.mode!r}')
        for name in ('smc_k', 'smc_phi', 'alloc_q'):
            val = tuple(float(x) for x in getattr(self, name))
            if len(val) != 3 or not all(math.isfinite(x) for x in val):
                raise ValueError(f'{name} must be 3 finite numbers, got {getattr(self, name)!r}')
            object.__setattr__(self, name, val)
        if min(self.smc_k) < 0.0:
            raise ValueError('smc_k must be >= 0')
        if min(self.smc_phi) <= 0.0:
            raise ValueError('smc_phi (boundary layers) must be > 0')
        if min(self.alloc_q) < 0.0 or max(self.alloc_q) <= 0.0:
            raise ValueError('alloc_q must be >= 0 with at least one positive weight')
        positive = ('alloc_b', 'reference_yaw_lag_s', 'reference_lateral_lag_s',
                    'reference_v_min_mps', 'reference_accel_limit_mps2', 'smc_wheel_accel_tau_s',
                    'smc_speed_filter_tau_s', 'smc_drift_filter_tau_s',
                    'diag_k_filter_tau_s', 'friction_mu_nominal', 'friction_mu_min',
                    'alloc_friction_margin', 'alloc_gain_floor_frac', 'alloc_osqp_eps_abs',
                    'alloc_osqp_eps_rel', 'alloc_osqp_rho', 'diag_k_max_frac',
                    'path_correction_limit_radps', 'path_heading_error_limit_rad',
                    'path_lateral_error_limit_m', 'path_v_min_mps', 'path_pose_filter_tau_s')
        for name in positive:
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0.0):
                raise ValueError(f'{name} must be a finite number > 0, got {val!r}')
        if not self.friction_mu_min <= self.friction_mu_nominal <= self.friction_mu_max:
            raise ValueError('need friction_mu_min <= friction_mu_nominal <= friction_mu_max')
        if not 0.0 < self.reference_friction_margin <= 1.0:
            raise ValueError('reference_friction_margin must be in (0, 1]')
        if not 0.0 <= self.alloc_min_long_share <= 1.0:
            raise ValueError('alloc_min_long_share must be in [0, 1]')
        if self.alloc_osqp_max_iter < 1:
            raise ValueError('alloc_osqp_max_iter must be >= 1')
        for name in ('smc_yaw_integral_gain_1ps', 'smc_yaw_integral_limit_radps'):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0.0):
                raise ValueError(f'{name} must be a finite number >= 0, got {val!r}')
        for name in ('diag_probe_u', 'diag_probe_window_s', 'diag_yaw_guard',
                     'diag_k_fall_tau_s',
                     'path_heading_gain_1ps', 'path_lateral_gain_1ps2', 'path_settle_s'):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0.0):
                raise ValueError(f'{name} must be a finite number >= 0, got {val!r}')
        if not math.isfinite(self.alloc_u_min):
            raise ValueError('alloc_u_min must be finite')


_FIELD_NAMES = {f.name for f in fields(ControllerConfig)}


def parameter_name(field: str) -> str:
    """The ROS parameter name of a ControllerConfig field: its key in config/controller.yaml
    (group, a dot, the rest: 'smc_k' -> 'smc.k', 'alloc_osqp_rho' -> 'alloc.osqp.rho').

    :param field: ControllerConfig field name
    """
    group, _, rest = field.partition('_')
    if not rest:
        return field
    if group == 'alloc' and rest.startswith('osqp_'):
        return 'alloc.osqp.' + rest[len('osqp_'):]
    return f'{group}.{rest}'


def config_from_dict(values: dict[str, Any]) -> ControllerConfig:
    """Build a ControllerConfig from a flat dict with dotted keys ('smc.k', 'alloc.osqp.rho').

    :param values: flat mapping (keys with dots or underscores); unknown keys raise ValueError
    """
    kwargs: dict[str, Any] = {}
    for key, val in values.items():
        name = key.replace('.', '_')
        if name not in _FIELD_NAMES:
            raise ValueError(f'unknown controller parameter {key!r}')
        kwargs[name] = tuple(val) if isinstance(val, list) else val
    return ControllerConfig(**kwargs)


def load_controller_config(path: str | None = None,
                           overrides: dict[str, Any] | None = None) -> ControllerConfig:
    """Load the controller parameters from a ROS 2 parameter file (its ``/**`` section).

    :param path: YAML file; default config/controller.yaml of fourwia_ftc
    :param overrides: flat dict applied on top of the file (same key style)
    :return: validated ControllerConfig
    :raises ValueError: not a ``/**`` parameter file, an unknown key or an invalid value
    """
    if path is None:
        path = os.path.join(config_dir('fourwia_ftc'), 'controller.yaml')
    values = {k: v for k, v in read_param_file(path).items() if k not in _IGNORED_KEYS}
    if overrides:
        values.update(overrides)
    return config_from_dict(values)
