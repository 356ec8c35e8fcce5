"""Configuration of the per-wheel fault diagnoser (paper Sec. 3).

The values live in ``config/diagnosis.yaml``, the ROS 2 parameter file (``/**`` section) of
``diagnosis_node``; the pure core reads the same file with
:func:`fourwia_model.params.read_param_file` (dotted names for groups).
Every field below has its unit in its name or docstring; the YAML file gives the reasoning.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import math
import os
from typing import Any, Mapping

from fourwia_model.params import config_dir, read_param_file

# YAML key -> DiagnosisConfig field name.
_KEY_TO_FIELD = {
    'observer.l_nms_per_rad': 'l_nms_per_rad',
    'observer.gamma_nm_per_rad': 'gamma_nm_per_rad',
    'friction.adaptation_rate_per_s': 'friction_rate_per_s',
    'friction.sensitivity_floor_nm': 'sensitivity_floor_nm',
    'friction.mu_min': 'mu_min',
    'friction.mu_max': 'mu_max',
    'friction.mu_init': 'mu_init',
    'friction.known_mu': 'known_mu',
    'friction.mu_known': 'mu_known',
    'stiffness.adaptation_rate_per_s': 'stiffness_rate_per_s',
    'stiffness.factor_min': 'stiffness_min',
    'stiffness.factor_max': 'stiffness_max',
    'stiffness.sensitivity_floor_nm': 'stiffness_floor_nm',
    'friction.observable_sensitivity_nm': 'mu_observable_nm',
    'model.d0_n': 'd0_n',
    'inputs.filter_tau_s': 'input_filter_tau_s',
    'inputs.speed_fusion_tau_s': 'speed_fusion_tau_s',
    'gain.k_hat_filter_tau_s': 'k_hat_filter_tau_s',
    'decision.min_torque_nm': 'min_torque_nm',
    'decision.warmup_s': 'warmup_s',
    'decision.reference_residual_max': 'reference_residual_max',
    'decision.debounce_s': 'debounce_s',
    'decision.latch': 'latch',
    'decision.clear_s': 'clear_s',
    'decision.single_fault': 'single_fault',
    'decision.common_slip_rejection': 'common_slip_rejection',
}
_FIELD_TO_KEY = {v: k for k, v in _KEY_TO_FIELD.items()}
# ROS-only keys that the core accepts and ignores.
_IGNORED_KEYS = {'rate_hz', 'use_sim_time'}


@dataclass(frozen=True)
class DiagnosisConfig:
    """Gains and decision rules of the diagnoser.

    :param l_nms_per_rad: observer output-injection gain l of eq. 13 (N m s/rad).
    :param gamma_nm_per_rad: adaptation gain gamma of eq. 17 (N m/rad).
    :param friction_rate_per_s: convergence rate of phi under the friction law where the force is
        sensitive to mu (1/s); the gain L of eq. 24 is scheduled as
        L = rate S / (S^2 + S0^2), S = R_eff dFx_hat/dmu (see the estimator module docstring).
    :param sensitivity_floor_nm: S0 above (N m per unit of mu): where |S| << S0 the force says
        little about mu and the update slows down as (S / S0)^2 instead of amplifying noise.
    :param mu_min: lower bound of mu_hat (-).
    :param mu_max: upper bound of mu_hat (-).
    :param mu_init: mu_hat after reset() when no mu0 is given (-).
    :param known_mu: True: mu_hat is fixed (no eq. 24), phi alone diagnoses (paper Fig. 3).
    :param mu_known: the friction used when known_mu is True and reset() gets no mu0 (-).
    :param stiffness_rate_per_s: convergence rate of the common tire-stiffness factor kappa
        (1/s; 0: kappa stays 1, the paper's accurate-model case); see the estimator docstring.
    :param stiffness_min: lower bound of kappa (-).
    :param stiffness_max: upper bound of kappa (-).
    :param stiffness_floor_nm: sensitivity floor of the kappa update (N m per unit kappa).
    :param mu_observable_nm: |S| = R |dFx/dmu| (N m per unit mu) above which a wheel's mu_hat is
        reported observable (``mu_observable``).
    :param d0_n: modelling-error bound d0 of eq. 30 (N).
    :param input_filter_tau_s: first-order low-pass time constant on slip, slip angle, normal
        load and wheel-centre speed fed to the tire model (s); 0 disables.
    :param speed_fusion_tau_s: time constant of the complementary filter fusing measured vx with
        the integrated ax + vy r (s); 0 uses the raw vx.
    :param k_hat_filter_tau_s: first-order low-pass time constant on k_hat of eq. 33 (s); 0
        disables.
    :param min_torque_nm: below this commanded |k0 u| a wheel is 'cannot tell' (N m).
    :param warmup_s: after reset the diagnoser says 'cannot tell' for this long (s).
    :param reference_residual_max: unknown friction only: 'cannot tell' while the reference
        wheel's |phi| exceeds this fraction of R_eff d0 (mu_bar not converged) (-).
    :param debounce_s: |e_k| must exceed the eq. 36 threshold on consecutive excited samples for
        this long before the flag is raised (s).
    :param latch: True: a raised flag stays until reset(); False: the clearing rule applies.
    :param clear_s: with latch False, a flag clears after this long of excited samples inside the
        threshold (s).
    :param single_fault: True (paper): at most one wheel is flagged; others that also exceed are
        reported in ``exceeding`` only.
    :param common_slip_rejection: True: before the eq. 36 test, remove from each wheel's residual
        the slip offset common to the other three (median), the signature of a vehicle-speed
        error (see the estimator module docstring).
    """

    l_nms_per_rad: float = 90.0
    gamma_nm_per_rad: float = 675.0
    friction_rate_per_s: float = 2.0
    sensitivity_floor_nm: float = 5.0
    mu_min: float = 0.05
    mu_max: float = 1.2
    mu_init: float = 0.05
    known_mu: bool = False
    mu_known: float = 0.8
    stiffness_rate_per_s: float = 2.0
    stiffness_min: float = 0.5
    stiffness_max: float = 2.0
    stiffness_floor_nm: float = 20.0
    mu_observable_nm: float = 30.0
    d0_n: float = 25.0
    input_filter_tau_s: float = 0.02
    speed_fusion_tau_s: float = 0.5
    k_hat_filter_tau_s: float = 0.05
    min_torque_nm: float = 20.0
    warmup_s: float = 0.5
    reference_residual_max: float = 1.0
    debounce_s: float = 0.1
    latch: bool = True
    clear_s: float = 0.5
    single_fault: bool = True
    common_slip_rejection: bool = True

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool):
                continue
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f'diagnosis config: {f.name} must be a finite number, '
                                 f'got {value!r}')
        positive = ('l_nms_per_rad', 'gamma_nm_per_rad', 'friction_rate_per_s', 'd0_n',
                    'mu_max', 'sensitivity_floor_nm', 'stiffness_min', 'stiffness_floor_nm',
                    'mu_observable_nm')
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise ValueError(f'diagnosis config: {name} must be > 0, '
                                 f'got {getattr(self, name)}')
        non_negative = ('mu_min', 'input_filter_tau_s', 'speed_fusion_tau_s',
                        'k_hat_filter_tau_s', 'min_torque_nm', 'warmup_s', 'debounce_s',
                        'clear_s', 'reference_residual_max', 'stiffness_rate_per_s')
        for name in non_negative:
            if getattr(self, name) < 0.0:
                raise ValueError(f'diagnosis config: {name} must be >= 0, '
                                 f'got {getattr(self, name)}')
        if not self.mu_min < self.mu_max:
            raise ValueError(f'diagnosis config: need mu_min < mu_max, got {self.mu_min}, '
                             f'{self.mu_max}')
        if not self.stiffness_min <= 1.0 <= self.stiffness_max:
            raise ValueError('diagnosis config: need stiffness factor_min <= 1 <= factor_max, '
                             f'got {self.stiffness_min}, {self.stiffness_max}')
        for name in ('mu_init', 'mu_known'):
            if not self.mu_min <= getattr(self, name) <= self.mu_max:
                raise ValueError(f'diagnosis config: {name}={getattr(self, name)} outside '
                                 f'[mu_min, mu_max] = [{self.mu_min}, {self.mu_max}]')

    def observer_natural_frequency(self, i_w_kgm2: float) -> float:
        """Natural frequency of the error dynamics of eq. 18 (rad/s).

        :param i_w_kgm2: wheel rotational inertia (kg m^2).
        """
        return math.sqrt(self.gamma_nm_per_rad / i_w_kgm2)

    def observer_damping(self, i_w_kgm2: float) -> float:
        """Damping ratio l / (2 sqrt(gamma I_w)) of eq. 18 (-).

        :param i_w_kgm2: wheel rotational inertia (kg m^2).
        """
        return self.l_nms_per_rad / (2.0 * math.sqrt(self.gamma_nm_per_rad * i_w_kgm2))

    def replace(self, **changes: Any) -> DiagnosisConfig:
        """Return a copy with fields changed (validated again).

        :param changes: field name -> new value.
        """
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in changes:
            if name not in values:
                raise ValueError(f'diagnosis config: unknown field {name!r}')
        values.update(changes)
        return DiagnosisConfig(**values)


def default_config_path() -> str:
    """Path of this package's diagnosis.yaml (installed share dir, else the source tree)."""
    return os.path.join(config_dir('fourwia_diagnosis'), 'diagnosis.yaml')


def config_from_parameters(params: Mapping[str, Any], strict: bool = True) -> DiagnosisConfig:
    """Build a DiagnosisConfig from flat ROS-style keys (``observer.l_nms_per_rad``, ...).

    :param params: flat key -> value mapping (the ``/**`` section of diagnosis.yaml: this
        node's keys only, plus the ROS-only ``rate_hz`` and ``use_sim_time``).
    :param strict: True: an unknown key raises ValueError; False: it is ignored.
    """
    values: dict[str, Any] = {}
    for key, value in params.items():
        if key in _KEY_TO_FIELD:
            values[_KEY_TO_FIELD[key]] = value
        elif key in _IGNORED_KEYS:
            continue
        elif strict:
            raise ValueError(f'diagnosis config: unknown parameter {key!r}; known: '
                             f'{sorted(_KEY_TO_FIELD)}')
    for name, value in values.items():
        default = getattr(DiagnosisConfig, name)
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ValueError(f'diagnosis config: {_FIELD_TO_KEY[name]} must be true/false, '
                                 f'got {value!r}')
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'diagnosis config: {_FIELD_TO_KEY[name]} must be a number, '
                             f'got {value!r}')
        else:
            values[name] = float(value)
    return DiagnosisConfig(**values)


def load_diagnosis_config(path: str | None = None,
                          overrides: Mapping[str, Any] | None = None) -> DiagnosisConfig:
    """Load the diagnoser configuration from a ROS 2 parameter file.

    :param path: YAML file; default ``config/diagnosis.yaml`` of this package.
    :param overrides: flat ROS keys or DiagnosisConfig field names overriding the file.
    """
    params = read_param_file(path or default_config_path())
    for key, value in (overrides or {}).items():
        params[_FIELD_TO_KEY.get(key, key)] = value
    return config_from_parameters(params)
