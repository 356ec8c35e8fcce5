"""Per-wheel in-wheel-motor fault diagnosis (paper Sec. 3): the composition, pure Python.

For each wheel i at every sample (wheel order fl, fr, rl, rr), from the sensor sample, the
applied command u and nominal parameters only:

1. wheel quantities (``fourwia_model.kinematics``, eqs. 7-9 and the load transfer) from the
   fused vehicle speed, low-passed (:mod:`.conditioning`);
2. observer eq. 13 with the adaptive term eq. 17, exact ZOH step (:mod:`.observer`);
3. friction update eq. 24 with the scheduled gain and mu_bar of eq. 33 (:mod:`.friction`);
4. gain estimate eq. 33, e_k eq. 34, threshold eq. 36, detectability eq. 39 (:mod:`.gain`);
5. the decision: excitation, common-slip rejection, debounce, latch, isolation
   (:mod:`.decision`).

Beyond the paper: the wheel-speed sensor checks before everything (:mod:`.sensor_check`), the
common tire-stiffness factor beside mu (:mod:`.stiffness`), eq. 33 at the upper friction clamp
where mu_bar is not observable, several faults with a loss-only rule, and the friction
observability of each mu_hat.

The design reasoning is in docs/design.md, sections "Diagnosis" and "Beyond the paper".
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from fourwia_diagnosis.conditioning import InputFilter, SpeedFusion
from fourwia_diagnosis.config import DiagnosisConfig, load_diagnosis_config
from fourwia_diagnosis.decision import (
    DecisionRules,
    DecisionState,
    decide,
    excited_wheels,
    loss_only,
    reject_common_slip,
    withdraw_flags,
)
from fourwia_diagnosis.friction import (
    FrictionLaw,
    largest_slip_wheel,
    select_mu_bar,
)
from fourwia_diagnosis.gain import bounds, update_gains
from fourwia_diagnosis.observer import WheelSpeedObservers
from fourwia_diagnosis.sensor_check import SensorCheckRules, SensorChecks
from fourwia_diagnosis.stiffness import StiffnessLaw
from fourwia_model.contracts import DiagnosisOutput, SensorSample
from fourwia_model.kinematics import (
    V_MIN_MPS,
    normal_loads_scalar,
    rolling_resistance_scalar,
    slip_angle_scalar,
    slip_ratio_scalar,
    wheel_velocities_scalar,
)
from fourwia_model.params import VehicleParams
from fourwia_model.tire import TireModel

__all__ = ['FaultDiagnoser']

_N = 4
RHO_STEADY_MAX = 1.2
"""Largest normalised slip at which a friction estimate is trusted (see _mu_observable)."""


def _wheel_list(value: Any, name: str) -> list:
    """Four finite floats from a sequence / array, else ValueError."""
    try:
        out = [float(x) for x in value]
    except (TypeError, ValueError) as err:
        raise ValueError(f'{name}: expected 4 numbers (fl, fr, rl, rr), got {value!r} '
                         f'({err})') from None
    if len(out) != _N:
        raise ValueError(f'{name}: expected 4 values (fl, fr, rl, rr), got {len(out)}')
    for x in out:
        if not math.isfinite(x):
            raise ValueError(f'{name}: non-finite value in {out}')
    return out


def _finite_scalar(value: Any, name: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name}: not a number ({value!r})') from None
    if not math.isfinite(out):
        raise ValueError(f'{name}: non-finite value {out}')
    return out


class FaultDiagnoser:
    """The four per-wheel estimators of Sec. 3 and the fault decision.

    Sees only the sensor sample, the applied command u and nominal parameters / tire model.
    """

    def __init__(self, params: VehicleParams, tire: TireModel,
                 config: DiagnosisConfig | None = None, dt_s: float = 0.005) -> None:
        """Create a diagnoser.

        :param params: nominal vehicle parameters (i_w_kgm2, r_eff_m, k0, roll_a, roll_b, wheel
            positions, load-transfer data).
        :param tire: nominal tire model (``forces_scalar``, ``slip_stiffness_per_fz``,
            ``normalised_slip_scalar``).
        :param config: gains and rules; default ``load_diagnosis_config()``.
        :param dt_s: nominal sample period (s); the observer is discretised for it.
        :raises ValueError: on a non-positive dt_s, I_w, R or k0, or bad gains.
        """
        dt_s = _finite_scalar(dt_s, 'dt_s')
        if dt_s <= 0.0:
            raise ValueError(f'dt_s must be > 0, got {dt_s}')
        self._params = params
        self._cfg = cfg = config if config is not None else load_diagnosis_config()
        self._dt = dt_s
        self._i_w = _finite_scalar(params.i_w_kgm2, 'params.i_w_kgm2')
        self._r = _finite_scalar(params.r_eff_m, 'params.r_eff_m')
        self._k0 = _finite_scalar(params.k0, 'params.k0')
        self._roll_a = _finite_scalar(params.roll_a, 'params.roll_a')
        self._roll_b = _finite_scalar(params.roll_b, 'params.roll_b')
        if self._i_w <= 0.0 or self._r <= 0.0 or self._k0 <= 0.0:
            raise ValueError('params: i_w_kgm2, r_eff_m and k0 must be > 0')
        self._wx = [float(x) for x in params.wheel_x_m]
        self._wy = [float(y) for y in params.wheel_y_m]
        self._ks_per_fz = float(tire.slip_stiffness_per_fz)
        forces = tire.forces_scalar
        self._forces = forces
        # normalised combined slip (1 = the force peak) for the friction observability
        self._rho = tire.normalised_slip_scalar
        self._fx_unit = lambda s, a, fz, mu: forces(s, a, fz, mu)[0]
        self._stiffness = StiffnessLaw(cfg.stiffness_rate_per_s, cfg.stiffness_floor_nm ** 2,
                                       cfg.sensitivity_floor_nm ** 2, cfg.stiffness_min,
                                       cfg.stiffness_max)
        self._observers = WheelSpeedObservers(self._i_w, cfg.l_nms_per_rad,
                                              cfg.gamma_nm_per_rad, dt_s)
        self._friction = FrictionLaw(cfg.friction_rate_per_s, cfg.sensitivity_floor_nm ** 2,
                                     cfg.mu_min, cfg.mu_max)
        self._rules = DecisionRules.for_period(cfg.debounce_s, cfg.clear_s, cfg.latch,
                                               cfg.single_fault, dt_s)
        self._rd0 = self._r * cfg.d0_n
        self._sensor = SensorChecks(
            SensorCheckRules.for_vehicle(self._k0, float(params.u_max), self._i_w, dt_s),
            self._r, self._i_w, self._k0, dt_s)
        self._speed = SpeedFusion(cfg.speed_fusion_tau_s)
        self._inputs = InputFilter(cfg.input_filter_tau_s)
        self.reset()

    # ------------------------------------------------------------------ public API
    @property
    def config(self) -> DiagnosisConfig:
        """The configuration in use."""
        return self._cfg

    @property
    def dt_s(self) -> float:
        """Nominal sample period (s)."""
        return self._dt

    def reset(self, mu0: float | Sequence[float] | None = None,
              phi0: float | Sequence[float] | None = None) -> None:
        """Restart all estimates and clear all flags.

        :param mu0: initial mu_hat (scalar or 4 values); default ``mu_init``, or ``mu_known``
            when ``known_mu`` (then mu0, if given, is the fixed known friction).
        :param phi0: initial phi (N m, scalar or 4 values); default 0.
        :raises ValueError: on a non-finite or non-positive mu0, or a non-finite phi0.
        """
        cfg = self._cfg
        if mu0 is None:
            mu = np.full(_N, cfg.mu_known if cfg.known_mu else cfg.mu_init)
        else:
            mu = np.broadcast_to(np.asarray(mu0, dtype=float), (_N,)).copy()
            if not np.isfinite(mu).all() or (mu <= 0.0).any():
                raise ValueError(f'reset: mu0 must be finite and > 0, got {mu0!r}')
            if not cfg.known_mu:
                mu = np.clip(mu, cfg.mu_min, cfg.mu_max)
        if phi0 is None:
            phi = np.zeros(_N)
        else:
            phi = np.broadcast_to(np.asarray(phi0, dtype=float), (_N,)).copy()
            if not np.isfinite(phi).all():
                raise ValueError(f'reset: phi0 must be finite, got {phi0!r}')
        self._mu = [float(x) for x in mu]
        self._kappa = 1.0
        self._fx = self._fx_unit
        self._sensor.reset()
        self._observable_prev = [False] * _N
        self._torque_since: list[float | None] = [None] * _N
        self._w_dot_prev = [0.0] * _N
        self._observers.reset([float(x) for x in phi])
        self._k_hat = [self._k0] * _N
        self._k_top = [self._k0] * _N
        self._speed.reset()
        self._inputs.reset()
        self._t_prev: float | None = None
        self._t_start: float | None = None
        self._decision = DecisionState()
        self._last: DiagnosisOutput | None = None

    @property
    def last_output(self) -> DiagnosisOutput | None:
        """The output of the latest update, None before the first."""
        return self._last

    def update(self, sample: SensorSample, u: Sequence[float]) -> DiagnosisOutput:
        """Process one sensor sample.

        :param sample: SensorSample (t_s, omega_radps[4], vx_mps, vy_mps, yaw_rate_radps,
            ax_mps2, ay_mps2, delta_rad).
        :param u: the four control signals applied during the period ending at sample.t_s.
        :return: the diagnosis at sample.t_s; a sample with the same stamp as the previous one
            (a held sample of a slower sensor) returns the previous output unchanged.
        :raises ValueError: on NaN / inf, a wrong number of wheels, or time going backwards.
        """
        t = _finite_scalar(sample.t_s, 'sample.t_s')
        omega = _wheel_list(sample.omega_radps, 'sample.omega_radps')
        u_list = _wheel_list(u, 'u')
        vx = _finite_scalar(sample.vx_mps, 'sample.vx_mps')
        vy = _finite_scalar(sample.vy_mps, 'sample.vy_mps')
        yaw_rate = _finite_scalar(sample.yaw_rate_radps, 'sample.yaw_rate_radps')
        ax = _finite_scalar(sample.ax_mps2, 'sample.ax_mps2')
        ay = _finite_scalar(sample.ay_mps2, 'sample.ay_mps2')
        delta = _finite_scalar(sample.delta_rad, 'sample.delta_rad')
        if self._repeated(t):
            return self._last
        vx_hat = self._speed.update(t, vx, vy * yaw_rate + ax)
        v_long, v_lat = wheel_velocities_scalar(self._wx, self._wy, vx_hat, vy, yaw_rate,
                                                math.cos(delta), math.sin(delta))  # eq. 8
        r = self._r
        slip = [0.0] * _N
        alpha = [0.0] * _N
        for i in range(_N):
            slip[i] = slip_ratio_scalar(omega[i] * r, v_long[i], V_MIN_MPS)[0]    # eq. 9
            alpha[i] = slip_angle_scalar(v_lat[i], v_long[i], V_MIN_MPS)         # eq. 7
        fz = list(normal_loads_scalar(self._params, ax, ay))   # static + load transfer
        return self._core(t, omega, slip, alpha, fz, v_long, u_list)

    def update_wheels(self, t_s: float, omega_radps: Sequence[float], slip: Sequence[float],
                      slip_angle_rad: Sequence[float], fz_n: Sequence[float],
                      v_long_mps: Sequence[float], u: Sequence[float]) -> DiagnosisOutput:
        """Process one sample given per-wheel quantities (``update`` computes them).

        :param t_s: sample time (s).
        :param omega_radps: measured wheel speeds (rad/s).
        :param slip: slip ratios, eq. 9 (-).
        :param slip_angle_rad: slip angles, eq. 7 (rad).
        :param fz_n: nominal normal loads (N).
        :param v_long_mps: wheel-centre speeds along each wheel (m/s).
        :param u: applied control signals (-), torque T0 = k0 u.
        :raises ValueError: as :meth:`update`.
        """
        t = _finite_scalar(t_s, 't_s')
        args = [_wheel_list(v, name) for v, name in (
            (omega_radps, 'omega_radps'), (slip, 'slip'), (slip_angle_rad, 'slip_angle_rad'),
            (fz_n, 'fz_n'), (v_long_mps, 'v_long_mps'), (u, 'u'))]
        if self._repeated(t):
            return self._last
        return self._core(t, *args)

    # ------------------------------------------------------------------ the estimator
    def _mu_observable(self, s: list, al: list, mu: list, sens_mu: list, phi: list,
                       use: list) -> list[bool]:
        """Per wheel: is mu_hat backed by the data? (see docs/design.md, "Honest friction")

        All of: the slip has bent the curve (normalised combined slip rho >= rho_min, so the
        force is no longer the linear K s that any mu, or a stiffness factor, explains) but is
        not past the peak (rho <= RHO_STEADY_MAX: a wheel does not run steadily beyond its
        force peak; a model that puts it there explains a weak force with a wrong low mu, e.g.
        a tire softer than the model's), the
        force is sensitive to mu (R |dFx/dmu| >= mu_observable_nm), the friction law has settled
        (|phi| <= R d0 / 2), mu_hat is inside its clamps, and the wheel is not flagged (motor or
        sensor). Known friction: always True.
        """
        cfg = self._cfg
        if cfg.known_mu:
            return [True] * _N
        kap = self._kappa
        half_rd0 = 0.5 * self._rd0
        out = []
        for i in range(_N):
            rho = self._rho(kap * s[i], kap * al[i], mu[i])
            out.append(use[i] and cfg.mu_min < mu[i] < cfg.mu_max and abs(phi[i]) <= half_rd0
                       and abs(sens_mu[i]) >= cfg.mu_observable_nm
                       and cfg.mu_observable_rho <= rho <= RHO_STEADY_MAX)
        return out

    def _scaled_fx(self, kappa: float):
        """Fx of the nominal tire with its slope scaled by kappa (module .stiffness)."""
        forces = self._forces
        return lambda s, a, fz, mu: forces(kappa * s, kappa * a, fz, mu)[0]

    def _repeated(self, t: float) -> bool:
        """True for a repeated stamp (a held sample: nothing new); ValueError if time goes back."""
        if self._t_prev is None:
            return False
        if t == self._t_prev and self._last is not None:
            return True
        if not t > self._t_prev:
            raise ValueError(f'sample time must increase: {t} after {self._t_prev}')
        return False

    def _core(self, t: float, omega: list, slip: list, alpha: list, fz_raw: list,
              v_long: list, u: list) -> DiagnosisOutput:
        cfg = self._cfg
        n = _N
        obs = self._observers
        if self._t_prev is None:
            dt = self._dt
            self._t_start = t
            obs.start(omega)
        else:
            dt = t - self._t_prev
        step = obs.discretisation(dt)
        # wheel-speed sensor checks on the raw readings (module .sensor_check)
        sensor_bad = self._sensor.update(t, omega, v_long, u, self._w_dot_prev)
        filt = self._inputs.update(slip, alpha, fz_raw, v_long, dt)
        self._t_prev = t
        s, al, fz, vl = filt.slip, filt.alpha_rad, filt.fz_n, filt.v_long_mps

        r = self._r
        k0 = self._k0
        mu = self._mu
        mu_bar_used = True      # eq. 33 uses the reference wheel's mu_hat
        if cfg.known_mu:
            mu_bar = mu[0]
            ref = largest_slip_wheel(s)
        else:
            mu_bar, ref = select_mu_bar(mu, s, [not bad for bad in sensor_bad])
            if not self._observable_prev[ref]:
                # mu_bar is not a measurement (the slips are where every mu explains the
                # force): eq. 33 uses the upper clamp, the most linear curve, so a wheel at a
                # higher slip is not charged with the bend of a wrong low mu (a false loss)
                mu_bar = cfg.mu_max
                mu_bar_used = False

        # nominal forces: tire (eq. 10) at mu_hat and mu_bar, rolling resistance (eq. 12)
        fx = self._fx
        ra, rb = self._roll_a, self._roll_b
        fx_hat = [0.0] * n
        fx_bar = [0.0] * n
        fx_top = [0.0] * n           # at the upper clamp: the most linear, largest force
        mu_top = cfg.mu_max
        f_roll = [0.0] * n
        kslip = [1.0] * n
        abs_t0 = [0.0] * n
        b = [0.0] * n
        for i in range(n):
            si, ai, fzi = s[i], al[i], fz[i]
            fh = fx(si, ai, fzi, mu[i])
            fx_hat[i] = fh
            fx_bar[i] = fh if mu_bar == mu[i] else fx(si, ai, fzi, mu_bar)
            fx_top[i] = fx_bar[i] if mu_bar == mu_top else fx(si, ai, fzi, mu_top)
            # small-slip stiffness R dFx/ds at s = 0 (N m per unit slip, independent of mu):
            # expresses residuals as slip offsets for the common-slip rejection
            kslip[i] = max(r * self._ks_per_fz * self._kappa * fzi, 1.0)
            fr = rolling_resistance_scalar(fzi, vl[i], omega[i] * r, ra, rb)
            f_roll[i] = fr
            t0 = k0 * u[i]                        # nominal torque T0 (N m)
            abs_t0[i] = abs(t0)
            b[i] = t0 - r * (fh + fr)             # known torque balance of eq. 13

        w_dot = obs.step(step, b, omega, dt)     # eq. 13 + eq. 17
        self._w_dot_prev = w_dot
        phi = obs.phi

        sens_mu = [0.0] * n
        if cfg.known_mu:
            new_mu = list(mu)
        else:                                    # eq. 24, scheduled gain, clamp
            new_mu = self._friction.update(fx, s, al, fz, mu, fx_hat, phi, r, dt, sens_mu)
        self._mu = new_mu
        # the common stiffness factor where mu is not observable (module .stiffness)
        use = [not (f or bad) for f, bad in zip(self._decision.faulty, sensor_bad)]
        kappa = self._stiffness.update(self._kappa, fx_hat, phi, sens_mu, use, r, dt)
        if kappa != self._kappa:
            self._kappa = kappa
            self._fx = self._scaled_fx(kappa)

        # gain estimate eq. 33 (low-passed, held where |k0 u| < min_torque_nm), e_k eq. 34,
        # bounds eq. 36 / 39
        g_k = (1.0 - math.exp(-dt / cfg.k_hat_filter_tau_s)) if cfg.k_hat_filter_tau_s > 0.0 \
            else 1.0
        two_rd0 = 2.0 * self._rd0
        min_t0 = max(cfg.min_torque_nm, 1e-9)
        k_hat = self._k_hat
        e_k = update_gains(k_hat, g_k, abs_t0, min_t0, self._i_w, w_dot, r, fx_bar, f_roll, u,
                           k0)
        # the same estimate at the upper friction clamp (the second-fault confirmation)
        k_top = self._k_top
        update_gains(k_top, g_k, abs_t0, min_t0, self._i_w, w_dot, r, fx_top, f_roll, u, k0)
        thr, det = bounds(abs_t0, two_rd0)

        # decision
        warm = (t - self._t_start) >= cfg.warmup_s
        # mu_bar converged (the reference wheel's torque balance is explained); moot when eq. 33
        # does not use it (the reference's friction is not observable: the upper clamp is used)
        ref_ok = cfg.known_mu or not mu_bar_used or \
            abs(phi[ref]) <= cfg.reference_residual_max * self._rd0
        excited = excited_wheels(warm, ref_ok, abs_t0, u, cfg.min_torque_nm)
        settle = 4.0 * cfg.k_hat_filter_tau_s
        since = self._torque_since
        for i in range(n):
            if sensor_bad[i]:
                excited[i] = False          # its sensor is faulty: cannot tell its motor
            # a wheel that just got torque again has a k_hat held from long ago: cannot tell
            # until its low-pass has settled (4 time constants)
            if abs_t0[i] >= cfg.min_torque_nm:
                if since[i] is None:
                    since[i] = t
            else:
                since[i] = None
            if excited[i] and t - since[i] + 1e-9 < settle and t - self._t_start > settle:
                excited[i] = False
        raw = [(k_hat[i] - k0) * u[i] for i in range(n)]      # (k_hat - k0) u, N m
        resid = reject_common_slip(raw, kslip, use) if cfg.common_slip_rejection else raw
        ratio = [abs(resid[i]) / two_rd0 for i in range(n)]
        if cfg.loss_only:
            # the loss must show without the common-slip correction too (the correction assumes
            # a common slip offset; a common stiffness error with uneven torques makes it charge
            # the least-loaded wheel with a loss): the decision ratio is the smaller of the two
            ratio = loss_only(ratio, resid, u)
            raw_ratio = loss_only([abs(x) / two_rd0 for x in raw], raw, u)
            ratio = [min(a, b) for a, b in zip(ratio, raw_ratio)]
        state = self._decision
        # a further fault must be a loss at the upper friction clamp, with and without the
        # common-slip correction (the correction moves with the other wheels' errors)
        raw_top = [(k_top[i] - k0) * u[i] for i in range(n)]
        # (the wheels beyond the bound now are fault candidates: not in the median either)
        use_top = [use[i] and ratio[i] <= 1.0 for i in range(n)]
        rej_top = reject_common_slip(raw_top, kslip, use_top) if cfg.common_slip_rejection \
            else raw_top
        further = [all(x[i] * u[i] < 0.0 and abs(x[i]) > two_rd0 for x in (raw_top, rej_top))
                   for i in range(n)]
        exceeding = decide(state, self._rules, t, ratio, excited, further)
        if any(sensor_bad):
            withdraw_flags(state, sensor_bad)   # the sensor explains what the motor test saw
        observable = self._mu_observable(s, al, new_mu, sens_mu, phi, use)
        self._observable_prev = observable
        out = DiagnosisOutput(
            t_s=t, mu_hat=np.array(new_mu), k_hat=np.array(k_hat), phi_nm=np.array(phi),
            e_k=np.array(e_k), threshold=np.array(thr), faulty=np.array(state.faulty),
            excited=np.array(excited), omega_hat_radps=np.array(obs.omega_hat),
            isolated_wheel=state.isolated, detection_time_s=state.t_detect_s, mu_bar=mu_bar,
            reference_wheel=ref, exceeding=np.array(exceeding), detectability=np.array(det),
            omega_dot_hat_radps2=np.array(w_dot), slip=np.array(s),
            residual_nm=np.array(resid), decision_ratio=np.array(ratio),
            stiffness_factor=self._kappa, mu_sensitivity_nm=np.array(sens_mu),
            mu_observable=np.array(observable),
            sensor_fault=np.array(sensor_bad), sensor_fault_kind=self._sensor.kinds,
            sensor_fault_time_s=np.array(self._sensor.detected_at))
        self._last = out
        return out
