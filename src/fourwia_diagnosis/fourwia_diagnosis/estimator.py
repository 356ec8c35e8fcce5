"""Per-wheel in-wheel-motor fault diagnosis (paper Sec. 3), pure Python (numpy only).

What runs for each wheel i at every sample (wheel order fl, fr, rl, rr):

1. Wheel quantities from the sensor sample and nominal parameters only: wheel-centre speeds,
   slip ratio, slip angle (the eq. 7-9 formulas of ``fourwia_model.kinematics``, written out in
   floats for speed; a test checks they agree) and the normal load from static load plus the
   transfer due to the measured ax, ay (``kinematics.normal_loads_scalar``). The body speed vx
   used there is the measured vx fused with the integrated ax + vy r (complementary filter,
   ``speed_fusion_tau_s``): at 15 km/h a speed error of 1 cm/s is a slip error of 0.0024,
   about 90 N of apparent force. Slip, slip angle, load and wheel-centre speed then pass a
   first-order low-pass (``input_filter_tau_s``) before the tire model.
2. Wheel-speed observer, eq. 13, with the adaptive term phi, eq. 17::

       I_w d(omega_hat)/dt = k0 u - R (Fx_hat(mu_hat) + Froll_hat) + l (omega - omega_hat) + phi
       d(phi)/dt = gamma (omega - omega_hat)

   Its error dynamics (eq. 18) are I_w e'' + l e' + gamma e = (k - k0) u', natural frequency
   sqrt(gamma / I_w), damping l / (2 sqrt(gamma I_w)). The pair (omega_hat, phi) is linear in
   its state with inputs (the known torque balance, the measured omega), so it is discretised
   exactly under a zero-order hold over the sample period: x+ = Ad x + Bd [b, omega], with
   [Ad Bd] from the matrix exponential of the augmented system. The update is therefore stable
   for any dt (the discrete poles are exp(s dt) of the continuous ones). The angular
   acceleration used by eq. 33 is the observer's, the mean of d(omega_hat)/dt over the period
   (omega_hat+ - omega_hat) / dt, never a difference of the noisy measured speed.
3. Friction update, eq. 24: d(mu_hat)/dt = -L phi. The paper takes L > 0 constant, which is the
   right sign while dFx/dmu > 0 (driving); by eq. 25 phi then decays at the rate L S with
   S = R dFx_hat/dmu, and S varies by three orders of magnitude (about 600 N m per unit mu with
   mu_hat far below the truth, 1-15 N m at moderate slip on a tire whose curves merge at small
   slip). Here L is scheduled as L = rate S / (S^2 + S0^2): where |S| >> S0, phi decays at
   ``friction_rate_per_s`` whatever the operating point (a Newton step on eq. 20); where
   |S| << S0 the force says little about mu and the update slows as (S / S0)^2 instead of
   amplifying noise; the sign follows dFx/dmu, so it stays right when braking. Eq. 26 still
   holds: dV/dt = -rate S^2 / (S^2 + S0^2) phi^2 <= 0. S comes from the nominal tire model
   (forward difference). mu_hat is clamped to [mu_min, mu_max]; since mu_hat is the integrator
   state itself, clamping it is the anti-windup (no hidden state winds up against the bound).
   ``known_mu`` fixes mu_hat (paper Fig. 3: phi alone diagnoses).
4. mu_bar (eq. 33): of the four mu_hat, the three that agree best (smallest max - min), and of
   those the one of the wheel with the largest |slip|, where the force says most about mu.
5. Gain estimate, eq. 33: k_hat = (I_w omega_dot_hat + R (Fx_hat(mu_bar) + Froll_hat)) / u
   (updated only while |k0 u| >= min_torque_nm, held below; the raw quotient clamped to
   [-1, 3] k0),
   then a first-order low-pass (``k_hat_filter_tau_s``); e_k = (k_hat - k0) / k0, eq. 34;
   threshold 2 R d0 / |T0| (eq. 36) and detectability bound 4 R d0 / |T0| (eq. 39), T0 = k0 u.
6. Decision. A wheel is *excited* (a decision can be made) when: the warm-up after reset is over;
   |T0| >= ``min_torque_nm``; and, with unknown friction, the reference wheel that gave mu_bar
   has |phi| <= ``reference_residual_max`` R d0 (mu_bar has converged: a healthy wheel's
   residual is then within R d0, half the eq. 36 bound). Not excited = 'cannot tell': the
   counters hold, nothing is raised or cleared.
   Test: the residual (k_hat - k0) u = e_k T0 (N m) against 2 R d0, i.e. |e_k| > 2 R d0 / |T0|
   (eq. 36). With ``common_slip_rejection`` (default) the residual first loses the part common
   to the other three wheels: an error of the measured vehicle speed shifts all four slip ratios
   by the same offset ds and each residual by about R K_i ds, K_i = dFx/ds at small slip
   (proportional to the load, independent of mu; speed errors matter at small slip, where the
   force is nearly linear). With the residuals expressed as slip offsets (divided by R K_i),
   the median of the *other three* wheels estimates ds (under the single-fault assumption at
   most one of them is faulty) and R K_i * median is subtracted. At 15 km/h with the default
   sensors this common part is most of the healthy residual (a 5 mm/s speed error is 45 N of
   apparent force); a single faulty wheel keeps its residual, since the median of the other
   three is healthy. With two faulty wheels the median is corrupted (healthy wheels may then
   show as ``exceeding``): the single-fault assumption of the paper.
   Debounce: a residual above the bound on ``debounce_s`` worth of consecutive excited samples
   raises the flag (one excited sample inside the bound restarts the count).
   Latching: with ``latch`` the flag stays until reset(); without it, ``clear_s`` of consecutive
   excited samples inside the threshold clears it.
   Isolation (single fault, the paper's assumption): the first wheel to pass the debounce is the
   isolated wheel; if several pass at the same sample, the one with the largest residual / bound.
   With ``single_fault`` only that wheel is flagged ``faulty``; any other wheel passing the
   debounce is reported in ``exceeding`` (a multiple-fault or model-error suspicion) but not
   flagged. Without ``single_fault`` every wheel passing the debounce is flagged.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from fourwia_diagnosis.config import DiagnosisConfig, load_diagnosis_config
from fourwia_model import kinematics
from fourwia_model.contracts import DiagnosisOutput

__all__ = [
    'DiagnosisConfig', 'DiagnosisOutput', 'FaultDiagnoser', 'discretise_observer',
    'load_diagnosis_config', 'select_mu_bar',
]

_N = 4
_DMU = 1e-3            # forward-difference step for dFx/dmu (-)
_ROLL_SIGN_EPS_MPS = 0.1   # wheel surface speed over which rolling resistance changes sign (m/s)
_K_RAW_MIN = -1.0      # clamp of the raw eq. 33 quotient, in units of k0: a motor cannot deliver
_K_RAW_MAX = 3.0       # less than -k0 or more than 3 k0 (well outside any real gain error)


def _plant_kinematics() -> tuple[Any, float]:
    """The shared normal-load function (float version) and slip regularisation floor (m/s)."""
    from fourwia_model import kinematics
    return (getattr(kinematics, 'normal_loads_scalar', kinematics.normal_loads),
            float(kinematics.V_MIN_MPS))


def _expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (small matrices)."""
    norm = float(np.abs(a).sum(axis=1).max())
    squarings = max(0, int(math.ceil(math.log2(norm))) + 2) if norm > 0.25 else 0
    scaled = a / (2.0 ** squarings)
    eye = np.eye(a.shape[0])
    result = eye.copy()
    term = eye.copy()
    for k in range(1, 20):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def discretise_observer(i_w_kgm2: float, l_nms_per_rad: float, gamma_nm_per_rad: float,
                        dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of the eq. 13 / eq. 17 observer.

    Continuous state x = [omega_hat, phi], inputs w = [b, omega] with b the known torque balance
    k0 u - R (Fx_hat + Froll_hat) (N m) and omega the measured wheel speed (rad/s)::

        d(omega_hat)/dt = (-l omega_hat + phi + b + l omega) / I_w     # eq. 13
        d(phi)/dt       = -gamma omega_hat + gamma omega                # eq. 17

    :param i_w_kgm2: wheel inertia I_w (kg m^2).
    :param l_nms_per_rad: gain l (N m s/rad).
    :param gamma_nm_per_rad: gain gamma (N m/rad).
    :param dt_s: sample period (s).
    :return: (Ad, Bd), each 2x2, with x+ = Ad x + Bd w.
    """
    for name, value in (('i_w_kgm2', i_w_kgm2), ('l_nms_per_rad', l_nms_per_rad),
                        ('gamma_nm_per_rad', gamma_nm_per_rad), ('dt_s', dt_s)):
        if not math.isfinite(value) or value <= 0.0:
            raise ValueError(f'discretise_observer: {name} must be finite and > 0, got {value}')
    aug = np.zeros((4, 4))
    aug[0, 0] = -l_nms_per_rad / i_w_kgm2
    aug[0, 1] = 1.0 / i_w_kgm2
    aug[1, 0] = -gamma_nm_per_rad
    aug[0, 2] = 1.0 / i_w_kgm2
    aug[0, 3] = l_nms_per_rad / i_w_kgm2
    aug[1, 3] = gamma_nm_per_rad
    m = _expm(aug * dt_s)
    return m[:2, :2].copy(), m[:2, 2:].copy()


def select_mu_bar(mu_hat: Sequence[float], slip: Sequence[float]) -> tuple[float, int]:
    """mu_bar of eq. 33: the three estimates that agree best, then the largest-slip wheel's.

    :param mu_hat: four friction estimates.
    :param slip: four slip ratios (their magnitude ranks the wheels).
    :return: (mu_bar, index of the wheel it came from).
    """
    best_spread = math.inf
    best_excluded = 0
    for excluded in range(_N):
        trio = [mu_hat[j] for j in range(_N) if j != excluded]
        spread = max(trio) - min(trio)
        if spread < best_spread:
            best_spread = spread
            best_excluded = excluded
    ref = -1
    ref_slip = -1.0
    for j in range(_N):
        if j != best_excluded and abs(slip[j]) > ref_slip:
            ref_slip = abs(slip[j])
            ref = j
    return float(mu_hat[ref]), ref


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

    def __init__(self, params: Any, tire: Any, config: DiagnosisConfig | None = None,
                 dt_s: float = 0.005) -> None:
        """Create a diagnoser.

        :param params: nominal VehicleParams (i_w_kgm2, r_eff_m, k0, roll_a, roll_b, ...).
        :param tire: nominal TireModel (``forces(slip, alpha, fz, mu) -> (fx, fy)``).
        :param config: gains and rules; default ``load_diagnosis_config()``.
        :param dt_s: nominal sample period (s); the observer is discretised for it.
        """
        dt_s = _finite_scalar(dt_s, 'dt_s')
        if dt_s <= 0.0:
            raise ValueError(f'dt_s must be > 0, got {dt_s}')
        self._params = params
        self._tire = tire
        self._cfg = config if config is not None else load_diagnosis_config()
        self._dt = dt_s
        self._i_w = _finite_scalar(params.i_w_kgm2, 'params.i_w_kgm2')
        self._r = _finite_scalar(params.r_eff_m, 'params.r_eff_m')
        self._k0 = _finite_scalar(params.k0, 'params.k0')
        self._roll_a = _finite_scalar(getattr(params, 'roll_a', 0.0), 'params.roll_a')
        self._roll_b = _finite_scalar(getattr(params, 'roll_b', 0.0), 'params.roll_b')
        if self._i_w <= 0.0 or self._r <= 0.0 or self._k0 <= 0.0:
            raise ValueError('params: i_w_kgm2, r_eff_m and k0 must be > 0')
        self._wx = [float(x) for x in getattr(params, 'wheel_x_m', (0.0,) * _N)]
        self._wy = [float(y) for y in getattr(params, 'wheel_y_m', (0.0,) * _N)]
        self._normal_loads, self._v_min = kinematics.normal_loads_scalar, kinematics.V_MIN_MPS
        ks = getattr(tire, 'slip_stiffness_per_fz', None)
        if ks is None:   # a tire model without the attribute: slope at s = 0 for unit load
            ks = float(tire.forces(1e-5, 0.0, 1.0, 1.0)[0]) / 1e-5
        self._ks_per_fz = float(ks)
        scalar = getattr(tire, 'forces_scalar', None)
        if scalar is not None:
            self._fx = lambda s, a, fz, mu: scalar(s, a, fz, mu)[0]
        else:
            self._fx = lambda s, a, fz, mu: float(tire.forces(s, a, fz, mu)[0])
        cfg = self._cfg
        self._disc_cache: dict[float, tuple[tuple[float, ...], tuple[float, ...]]] = {}
        self._disc = self._discretisation(dt_s)
        self._n_debounce = max(1, int(round(cfg.debounce_s / dt_s)))
        self._n_clear = max(1, int(round(cfg.clear_s / dt_s)))
        self._rd0 = self._r * cfg.d0_n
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
        self._phi = [float(x) for x in phi]
        self._w_hat = [0.0] * _N
        self._k_hat = [self._k0] * _N
        self._filt: list | None = None   # rows: slip, alpha, fz, v_long (filtered)
        self._vx_hat: float | None = None
        self._n_vx = 0
        self._t_vx: float | None = None
        self._t_prev: float | None = None
        self._t_start: float | None = None
        self._above = [0] * _N
        self._below = [0] * _N
        self._faulty = [False] * _N
        self._isolated = -1
        self._t_detect = math.nan
        self._last: DiagnosisOutput | None = None

    @property
    def last_output(self) -> DiagnosisOutput | None:
        """The output of the latest update, None before the first."""
        return self._last

    def update(self, sample: Any, u: Sequence[float]) -> DiagnosisOutput:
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
        vx_hat = self._fuse_speed(t, vx, vy * yaw_rate + ax)
        # Wheel-centre velocities (eq. 8 generalised), slip (eq. 9), slip angle (eq. 7 from
        # geometry): the formulas of fourwia_model.kinematics in plain floats (equality tested).
        cd, sd = math.cos(delta), math.sin(delta)
        r = self._r
        v_min = self._v_min
        slip = [0.0] * _N
        alpha = [0.0] * _N
        v_long = [0.0] * _N
        for i in range(_N):
            vbx = vx_hat - yaw_rate * self._wy[i]
            vby = vy + yaw_rate * self._wx[i]
            if i < 2:
                vl = vbx * cd + vby * sd
                vt = -vbx * sd + vby * cd
            else:
                vl = vbx
                vt = vby
            vr = omega[i] * r
            den = max(abs(vl), abs(vr), v_min)
            slip[i] = (vr - vl) / den                       # eq. 9
            alpha[i] = math.atan(vt / max(abs(vl), v_min))  # eq. 7 (derived)
            v_long[i] = vl
        fz = list(self._normal_loads(self._params, ax, ay))   # static + load transfer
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
        """
        t = _finite_scalar(t_s, 't_s')
        args = [_wheel_list(v, name) for v, name in (
            (omega_radps, 'omega_radps'), (slip, 'slip'), (slip_angle_rad, 'slip_angle_rad'),
            (fz_n, 'fz_n'), (v_long_mps, 'v_long_mps'), (u, 'u'))]
        if self._repeated(t):
            return self._last
        return self._core(t, *args)

    # ------------------------------------------------------------------ the estimator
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
        if self._t_prev is None:
            dt = self._dt
            self._t_start = t
            filt = [list(slip), list(alpha), list(fz_raw), list(v_long)]
            self._w_hat = list(omega)
            disc = self._disc
        else:
            dt = t - self._t_prev
            disc = self._disc if abs(dt - self._dt) < 1e-9 else self._discretisation(dt)
            filt = self._filt
            tau = cfg.input_filter_tau_s
            g = 1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0
            for row, new in zip(filt, (slip, alpha, fz_raw, v_long)):
                for i in range(n):
                    row[i] += g * (new[i] - row[i])
        self._filt = filt
        self._t_prev = t
        s, al, fz, vl = filt

        r = self._r
        k0 = self._k0
        mu = self._mu
        if cfg.known_mu:
            mu_bar = mu[0]
            ref = max(range(n), key=lambda j: abs(s[j]))
        else:
            mu_bar, ref = select_mu_bar(mu, s)

        (a11, a12, a21, a22), (b11, b12, b21, b22) = disc
        forces = self._fx
        i_w = self._i_w
        ra, rb = self._roll_a, self._roll_b
        rate = cfg.friction_rate_per_s
        s0_sq = cfg.sensitivity_floor_nm ** 2
        mu_lo, mu_hi = cfg.mu_min, cfg.mu_max
        g_k = (1.0 - math.exp(-dt / cfg.k_hat_filter_tau_s)) if cfg.k_hat_filter_tau_s > 0.0 \
            else 1.0
        two_rd0 = 2.0 * self._rd0
        min_t0 = max(cfg.min_torque_nm, 1e-9)
        k_lo, k_hi = _K_RAW_MIN * k0, _K_RAW_MAX * k0
        w_hat, phi, k_hat = self._w_hat, self._phi, self._k_hat
        new_mu = list(mu)
        e_k = [0.0] * n
        thr = [math.inf] * n
        det = [math.inf] * n
        w_dot = [0.0] * n
        abs_t0 = [0.0] * n
        kslip = [1.0] * n
        for i in range(n):
            si, ai, fzi = s[i], al[i], fz[i]
            fx_hat = forces(si, ai, fzi, mu[i])
            fx_bar = fx_hat if mu_bar == mu[i] else forces(si, ai, fzi, mu_bar)
            # small-slip stiffness R dFx/ds at s = 0 (N m per unit slip, independent of mu):
            # expresses residuals as slip offsets for the common-slip rejection
            kslip[i] = max(r * self._ks_per_fz * fzi, 1.0)
            # eq. 12, opposing the wheel's rolling direction (sign smoothed over 0.1 m/s)
            rs = omega[i] * r / _ROLL_SIGN_EPS_MPS
            rs = 1.0 if rs > 1.0 else (-1.0 if rs < -1.0 else rs)
            f_roll = fzi * (ra + rb * vl[i] * vl[i]) * rs
            t0 = k0 * u[i]
            # observer eq. 13 + adaptation eq. 17, exact zero-order-hold step
            b = t0 - r * (fx_hat + f_roll)
            w_old = w_hat[i]
            w_new = a11 * w_old + a12 * phi[i] + b11 * b + b12 * omega[i]
            phi[i] = a21 * w_old + a22 * phi[i] + b21 * b + b22 * omega[i]
            w_hat[i] = w_new
            wd = (w_new - w_old) / dt
            w_dot[i] = wd
            # friction update eq. 24, L = rate S / (S^2 + S0^2); the clamp is the anti-windup
            if not cfg.known_mu:
                sens = r * (forces(si, ai, fzi, mu[i] + _DMU) - fx_hat) / _DMU   # R dFx/dmu
                m = mu[i] - rate * sens / (sens * sens + s0_sq) * phi[i] * dt
                new_mu[i] = mu_lo if m < mu_lo else (mu_hi if m > mu_hi else m)
            # gain estimate eq. 33 (low-passed), normalised error eq. 34, bounds eq. 36 / 39
            # Updated only where the command carries information (|k0 u| >= min_torque_nm):
            # below that the quotient is noise over a small number, so the estimate is held,
            # and the raw quotient is clamped to the physical range [k_raw_min, k_raw_max] k0.
            at0 = abs(t0)
            if at0 >= min_t0:
                k_raw = (i_w * wd + r * (fx_bar + f_roll)) / u[i]
                k_raw = k_lo if k_raw < k_lo else (k_hi if k_raw > k_hi else k_raw)
                k_hat[i] += g_k * (k_raw - k_hat[i])
            e_k[i] = (k_hat[i] - k0) / k0
            abs_t0[i] = at0
            if at0 > 0.0:
                thr[i] = two_rd0 / at0
                det[i] = 2.0 * two_rd0 / at0
        self._mu = new_mu

        # excitation: False = 'cannot tell'
        warm = (t - self._t_start) >= cfg.warmup_s
        ref_ok = cfg.known_mu or abs(phi[ref]) <= cfg.reference_residual_max * self._rd0
        excited = [warm and ref_ok and abs_t0[i] >= cfg.min_torque_nm and abs(u[i]) > 1e-9
                   for i in range(n)]
        # decision residual (N m): (k_hat - k0) u, minus the common slip offset of the others
        resid = [(k_hat[i] - k0) * u[i] for i in range(n)]
        if cfg.common_slip_rejection:
            offs = [resid[i] / kslip[i] for i in range(n)]
            resid = [resid[i] - kslip[i] * sorted(offs[j] for j in range(n) if j != i)[1]
                     for i in range(n)]
        ratio = [abs(resid[i]) / two_rd0 for i in range(n)]
        exceeding = self._decide(t, ratio, excited)
        out = DiagnosisOutput(
            t_s=t, mu_hat=np.array(new_mu), k_hat=np.array(k_hat), phi_nm=np.array(phi),
            e_k=np.array(e_k), threshold=np.array(thr), faulty=np.array(self._faulty),
            excited=np.array(excited), omega_hat_radps=np.array(w_hat),
            isolated_wheel=self._isolated, detection_time_s=self._t_detect, mu_bar=mu_bar,
            reference_wheel=ref, exceeding=np.array(exceeding), detectability=np.array(det),
            omega_dot_hat_radps2=np.array(w_dot), slip=np.array(s),
            residual_nm=np.array(resid), decision_ratio=np.array(ratio))
        self._last = out
        return out

    # ------------------------------------------------------------------ internals
    def _fuse_speed(self, t: float, vx_meas: float, dvx_dt: float) -> float:
        """Complementary filter of the measured vx with the integrated d(vx)/dt = ax + vy r.

        The slip ratio divides by the wheel-centre speed, so speed noise of a few cm/s is tens of
        newtons of apparent force at low speed; low-passing vx alone would lag by a tau while
        accelerating, the accelerometer path removes that lag.
        """
        tau = self._cfg.speed_fusion_tau_s
        if self._vx_hat is None or self._t_vx is None or tau <= 0.0:
            self._vx_hat = vx_meas
            self._n_vx = 1
        else:
            dt = t - self._t_vx
            pred = self._vx_hat + dt * dvx_dt
            # running mean (gain 1/n) until the steady gain is reached, so the start-up error
            # decays as 1/sqrt(n) instead of with tau
            self._n_vx += 1
            gain = max(1.0 - math.exp(-dt / tau), 1.0 / self._n_vx)
            self._vx_hat = pred + gain * (vx_meas - pred)
        self._t_vx = t
        return self._vx_hat

    def _discretisation(self, dt: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        key = round(dt, 9)
        cached = self._disc_cache.get(key)
        if cached is None:
            ad, bd = discretise_observer(self._i_w, self._cfg.l_nms_per_rad,
                                         self._cfg.gamma_nm_per_rad, dt)
            cached = (tuple(float(x) for x in ad.ravel()), tuple(float(x) for x in bd.ravel()))
            if len(self._disc_cache) < 16:
                self._disc_cache[key] = cached
        return cached

    def _decide(self, t: float, ratio: list, excited: list) -> list:
        """Debounce, latch / clear and isolate; returns the debounced 'exceeding' flags."""
        cfg = self._cfg
        for i in range(_N):
            if not excited[i]:
                continue                       # cannot tell: hold the counters
            if ratio[i] > 1.0:
                self._above[i] += 1
                self._below[i] = 0
            else:
                self._below[i] += 1
                self._above[i] = 0
        exceeding = [a >= self._n_debounce for a in self._above]
        if not cfg.latch:
            for i in range(_N):
                if self._faulty[i] and self._below[i] >= self._n_clear:
                    self._faulty[i] = False
                    if self._isolated == i:
                        self._isolated = -1
                        self._t_detect = math.nan
        candidates = [i for i in range(_N) if exceeding[i] and not self._faulty[i]]
        if candidates:
            if cfg.single_fault:
                if self._isolated < 0:
                    best = max(candidates, key=lambda j: ratio[j] if excited[j] else 0.0)
                    self._faulty[best] = True
                    self._isolated = best
                    self._t_detect = t
            else:
                for i in candidates:
                    self._faulty[i] = True
                if self._isolated < 0:
                    self._isolated = max(candidates,
                                         key=lambda j: ratio[j] if excited[j] else 0.0)
                    self._t_detect = t
        return exceeding
