"""FaultTolerantController: reference model + sliding-mode control + allocation (Sec. 4).

One update per control period (200 Hz by default). The controller sees only the sensor sample,
the driver's desired speed and road-wheel angle, the diagnosis output and nominal parameters /
tire model; never the plant's true friction, gains or forces.

Friction used (mu for F_y-hat, the yaw-rate limit and the friction bounds): friction.mu_nominal,
unless friction.use_diagnosis is set (off by default, see controller.yaml for why); then, once
the diagnosis is "excited" on at least friction.min_excited_wheels healthy wheels whose mu_hat
agree within friction.max_spread, its mu_bar (eq. 33's friction, or the median of those wheels'
mu_hat when mu_bar is absent), clipped to [mu_min, mu_max]; held when the excitation goes away
("cannot tell" keeps what was known).

Gains used in B (mode 'ftc'): k0 for every wheel the diagnosis has not flagged; for a flagged
wheel, its k_hat (eq. 33) clipped to [0, k_max_frac*k0] and low-passed (diag.k_filter_tau_s),
updated only while that wheel is excited (held otherwise), rising with diag.k_filter_tau_s but
falling with diag.k_fall_tau_s (0 = at once), and not rising at all while the yaw loop is
outside its boundary layer (the yaw guard below): believing a flagged wheel stronger than it is
makes the allocation lean on it and turns the car where the other side cannot turn it back
(both left motors dead on the straight line: an estimate still at 6 N m per u while the truth
was 0 made 6.5 m of drift), believing it weaker only leaves some of its torque to the SMC's
feedback; for diag.probe_window_s after its
flag, a flagged wheel keeps a small lower bound diag.probe_u on its command so that its estimate
stays excited and converges. The probe is a service to the diagnosis and yields to the car: it
lets go of a wheel (for the rest of that flag's window) as soon as

* the diagnosis gives that wheel a healthy verdict (excited, |e_k| <= threshold) while the fault
  memory still holds its flag: a flag raised by mistake (or a fault that went away) is not held
  at the probe floor; the estimate is excited anyway, so nothing is lost;
* the yaw loop has left its boundary layer (the yaw guard: |S_3| of the previous cycle >
  diag.yaw_guard * Phi_3): the allocation accounts for the probe torque through k_hat in B,
  so a wheel whose k_hat says "dead" and that is dead costs nothing (the torque goes nowhere,
  whatever the other wheels do); the harm is a wheel that delivers more than k_hat says (a
  mistaken flag, an estimate still settling), whose unexpected yaw moment the healthy wheels
  may be unable to cancel (both wheels of one side lost: only yaw-neutral commands remain). A
  yaw error outside the layer is the sign of it, and yaw has priority over the estimate's
  excitation.
Mode 'no-reconfig': always k0.
Mode 'open-loop': the speed-following driver of baselines.py, no allocation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import time

import numpy as np

from fourwia_model.actuators import clip_u, u_to_torque

from .allocation import ControlAllocator
from .baselines import SpeedFollowingDriver
from .config import MODES, ControllerConfig
from .path_feedback import PathFeedback
from .reference import ReferenceModel
from .smc import SlidingModeController, VehicleTerms


@dataclass
class ControlOutput:
    """One controller cycle.

    :ivar t_s: time of the sample answered, s
    :ivar u: control signals fl, fr, rl, rr (motor-driver input; torque = k * u)
    :ivar torque_cmd_nm: k0 * u (fourwia_model.actuators.u_to_torque), N m
    :ivar v: virtual control [ax (m/s^2), ay (m/s^2), yaw accel (rad/s^2)] from the SMC
    :ivar achieved: B u with the gains used, same units
    :ivar reference: (vx_ref m/s, vy_ref m/s, yaw_rate_ref rad/s)
    :ivar sliding_surface: S = x - x_ref (eq. 41), [m/s, m/s, rad/s]
    :ivar residual: |v - B u|, plain norm of the physical units
    :ivar residual_weighted: |Q^(1/2)(v - B u)| in the allocator's normalised units
    :ivar gains_used: k in B, N m per unit control signal
    :ivar u_lo: lower bounds used; u_hi: upper bounds used (friction-aware)
    :ivar axis_weights: allocation weights actually used [ax, ay, yaw]
    :ivar mu_used: friction the controller used
    :ivar iterations: OSQP iterations of the allocation (0 when no solver ran)
    :ivar solve_time_s: allocation wall time, s
    :ivar update_time_s: whole update wall time, s
    :ivar fallback: None, or why the fallback command was sent
    :ivar status: solver status, 'open-loop', or 'fallback'
    :ivar mode: controller mode
    :ivar safe_mode: True when the node sent the safe command (inputs stale / invalid)
    :ivar friction_limited: True when the yaw-rate reference was clipped by friction
    :ivar path_correction_radps: yaw-rate correction of the path feedback inside reference[2]
        (path_feedback.py), rad/s
    """

    t_s: float
    u: np.ndarray
    torque_cmd_nm: np.ndarray
    v: np.ndarray
    achieved: np.ndarray
    reference: tuple
    sliding_surface: tuple
    residual: float
    residual_weighted: float
    gains_used: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray
    axis_weights: np.ndarray
    mu_used: float
    iterations: int
    solve_time_s: float
    update_time_s: float = 0.0
    fallback: str | None = None
    status: str = ''
    mode: str = 'ftc'
    safe_mode: bool = False
    friction_limited: bool = False
    path_correction_radps: float = 0.0
    extra: dict = field(default_factory=dict)


def _vec4(name: str, value) -> list[float]:
    if isinstance(value, np.ndarray) and value.shape == (4,):
        return value.astype(float).tolist()
    try:
        out = [float(x) for x in value]
    except TypeError:
        raise ValueError(f'{name} must be a sequence of 4 numbers, got {value!r}') from None
    if len(out) != 4:
        raise ValueError(f'{name} must have 4 entries (fl, fr, rl, rr), got {len(out)}')
    return out


class FaultTolerantController:
    """The fault-tolerant controller of paper Sec. 4 and its two baselines.

    :param params: nominal VehicleParams
    :param tire: nominal TireModel
    :param config: ControllerConfig (default: load_controller_config())
    :param dt_s: control period, s
    :param mode: 'ftc', 'no-reconfig' or 'open-loop' (default: config.mode)
    :param setup_once: allocation solver set up once and warm-started (True) or per call
        (False, benchmark only)
    """

    def __init__(self, params, tire, config: ControllerConfig | None = None,
                 dt_s: float = 0.005, mode: str | None = None, setup_once: bool = True) -> None:
        if config is None:
            from .config import load_controller_config
            config = load_controller_config()
        mode = config.mode if mode is None else mode
        if mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f'dt_s must be > 0, got {dt_s!r}')
        self.params = params
        self.cfg = config
        self.mode = mode
        self.dt_s = float(dt_s)
        self.k0 = float(params.k0)
        self.u_max = float(params.u_max)
        self.u_min = max(float(config.alloc_u_min), float(params.u_min))
        if self.u_min >= self.u_max:
            raise ValueError(f'u_min {self.u_min} must be below u_max {self.u_max}')
        self.reference = ReferenceModel(params, tire, config, dt_s)
        self.terms = VehicleTerms(params, tire, config, dt_s)
        self.smc = SlidingModeController(config, dt_s)
        self.allocator = ControlAllocator(params, config, setup_once=setup_once)
        self.driver = SpeedFollowingDriver(params, config)
        self.path = PathFeedback(config, dt_s)
        self.g = float(params.g_mps2)
        self._k_nominal = np.full(4, self.k0)
        self._k_alpha = 1.0 - math.exp(-self.dt_s / config.diag_k_filter_tau_s)
        fall = config.diag_k_fall_tau_s
        self._k_alpha_fall = 1.0 if fall <= 0.0 else 1.0 - math.exp(-self.dt_s / fall)
        self._vx_alpha = 1.0 - math.exp(-self.dt_s / config.smc_speed_filter_tau_s)
        self._f_alpha = 1.0 - math.exp(-self.dt_s / config.smc_drift_filter_tau_s)
        self.reset()

    def reset(self) -> None:
        """Forget all internal state (filters, friction and gain estimates, warm start)."""
        self.reference.reset()
        self.terms.reset()
        self.smc.reset()
        self.path.reset()
        self._mu = self.cfg.friction_mu_nominal
        self._k_used = [self.k0] * 4
        self._k_flagged = [False] * 4
        self._flag_t = [0.0] * 4
        self._probe_off = [False] * 4
        self._s3_prev = 0.0
        self._t_now = 0.0
        self._u_prev = np.zeros(4)
        self._w_key = None
        self._w_cache = None
        self._vx_f = None
        self._f_filt = None
        self._ax_prev = 0.0
        self._vyr_prev = 0.0

    # ------------------------------------------------------------------ diagnosis use
    def _friction(self, diag) -> float:
        cfg = self.cfg
        if diag is None or not cfg.friction_use_diagnosis:
            return self._mu
        try:
            mu_hat = [float(x) for x in diag.mu_hat]
            excited = [bool(x) for x in diag.excited]
            faulty = [bool(x) for x in diag.faulty]
        except (AttributeError, TypeError):
            return self._mu
        good = [mu_hat[i] for i in range(4)
                if excited[i] and not faulty[i] and math.isfinite(mu_hat[i])]
        if (len(good) >= cfg.friction_min_excited_wheels
                and max(good) - min(good) <= cfg.friction_max_spread):
            if math.isfinite(float(diag.mu_bar)):
                mu = float(diag.mu_bar)
            else:
                mu = float(np.median(good))
            self._mu = min(max(mu, cfg.friction_mu_min), cfg.friction_mu_max)
        return self._mu

    def _gains(self, diag) -> tuple[list[float], bool]:
        """Gains for B and whether any differs from nominal."""
        if self.mode != 'ftc' or diag is None:
            return [self.k0] * 4, False
        faulty, k_hat, excited = diag.faulty, diag.k_hat, diag.excited
        k_max = self.cfg.diag_k_max_frac * self.k0
        yaw_lost = self._yaw_lost()
        for i in range(4):
            if not bool(faulty[i]):
                self._k_flagged[i] = False
                self._k_used[i] = self.k0
                continue
            k = float(k_hat[i])
            if not math.isfinite(k):
                continue  # hold
            k = min(max(k, 0.0), k_max)
            if not self._k_flagged[i]:
                self._k_flagged[i] = True
                self._flag_t[i] = self._t_now
                self._probe_off[i] = False
                self._k_used[i] = k
            elif bool(excited[i]):
                if k > self._k_used[i]:
                    if not yaw_lost:              # no rise while the car turns away
                        self._k_used[i] += self._k_alpha * (k - self._k_used[i])
                else:
                    self._k_used[i] += self._k_alpha_fall * (k - self._k_used[i])
        return list(self._k_used), any(self._k_flagged)

    def _yaw_lost(self) -> bool:
        """The yaw loop was outside its boundary layer in the previous cycle
        (|S_3| > diag.yaw_guard * Phi_3)."""
        return abs(self._s3_prev) > self.cfg.diag_yaw_guard * self.cfg.smc_phi[2]

    @staticmethod
    def _withdrawn(diag, i: int) -> bool:
        """The diagnosis gives wheel i a healthy verdict (excited, |e_k| <= threshold) although
        it is flagged (held by the fault memory): the flag was a mistake or is being cleared."""
        try:
            return bool(diag.excited[i]) and abs(float(diag.e_k[i])) <= float(diag.threshold[i])
        except (AttributeError, TypeError, IndexError, ValueError):
            return False

    # ------------------------------------------------------------------ main entry
    def update(self, sample, desired_speed_mps: float, driver_delta_rad: float,
               diag=None) -> ControlOutput:
        """One control cycle.

        :param sample: SensorSample (t_s, omega_radps[4], vx_mps, vy_mps, yaw_rate_radps,
            ax_mps2, ay_mps2, delta_rad)
        :param desired_speed_mps: driver's desired speed, m/s
        :param driver_delta_rad: driver's road-wheel angle, rad (+ left)
        :param diag: DiagnosisOutput or None (no diagnosis yet: nominal everything)
        :raises ValueError: on a non-finite or wrongly sized input
        """
        t0 = time.perf_counter()
        omega = _vec4('sample.omega_radps', sample.omega_radps)
        vx = float(sample.vx_mps)
        vy = float(sample.vy_mps)
        r = float(sample.yaw_rate_radps)
        ax = float(sample.ax_mps2)
        ay = float(sample.ay_mps2)
        delta = float(sample.delta_rad)
        vd = float(desired_speed_mps)
        dd = float(driver_delta_rad)
        if not math.isfinite(vx + vy + r + ax + ay + delta + vd + dd + sum(omega)):
            raise ValueError('controller input is not finite (sensor sample, desired speed or '
                             'steering)')
        bad = getattr(diag, 'sensor_fault', None) if diag is not None else None
        if bad is not None and any(bool(b) for b in bad):
            # the diagnosis found this wheel's speed sensor faulty: its reading would enter the
            # drift estimate (wheel acceleration, slip); the wheel's free-rolling speed from the
            # vehicle speed and yaw rate takes its place (the motor itself is fine)
            kin = self.terms.free_rolling_omega(vx, vy, r, delta)
            omega = [kin[i] if bool(bad[i]) else omega[i] for i in range(4)]
        cfg = self.cfg
        if cfg.path_feedback and self.mode != 'open-loop' and not math.isfinite(
                float(sample.x_m) + float(sample.y_m) + float(sample.psi_rad)):
            raise ValueError('controller input is not finite (pose x, y, psi: path feedback)')
        self._t_now = float(sample.t_s)
        mu = self._friction(diag)
        x_ref, dx_ref, limited = self.reference.update(vx, vd, dd, mu)
        r_c = 0.0
        if cfg.path_feedback and self.mode != 'open-loop':
            r_c = self.path.update(float(sample.x_m), float(sample.y_m), float(sample.psi_rad),
                                   vx, vy, r, x_ref[2])
            r_lim = cfg.reference_friction_margin * mu * self.g / max(
                vx, cfg.reference_v_min_mps)
            r_total = min(max(x_ref[2] + r_c, -r_lim), r_lim)
            r_c = r_total - x_ref[2]
            x_ref = (x_ref[0], x_ref[1], r_total)
        terms = self.terms.evaluate(vx, vy, r, delta, omega, ax, ay, mu)
        gains, degraded = self._gains(diag)

        # per-wheel bounds: motor limits, then friction (share of the friction circle left by F_y)
        lo = [self.u_min] * 4
        hi = [self.u_max] * 4
        if cfg.alloc_friction_bounds:
            share_min = cfg.alloc_min_long_share
            margin = cfg.alloc_friction_margin
            k_floor = cfg.alloc_gain_floor_frac * self.k0
            rr = self.terms.r
            for i in range(4):
                cap = mu * terms['fz'][i]
                fy = terms['fy'][i]
                fx_avail = math.sqrt(max(cap * cap - fy * fy, (share_min * cap) ** 2))
                u_f = rr * margin * fx_avail / max(gains[i], k_floor)
                if u_f < hi[i]:
                    hi[i] = u_f
                if -u_f > lo[i]:
                    lo[i] = -u_f
                if hi[i] < lo[i]:
                    hi[i] = lo[i]
        if self.mode == 'ftc' and degraded:
            probe = cfg.diag_probe_u
            yaw_lost = self._yaw_lost()
            for i in range(4):
                if not (self._k_flagged[i]
                        and self._t_now - self._flag_t[i] < cfg.diag_probe_window_s):
                    continue
                if yaw_lost or self._withdrawn(diag, i):
                    self._probe_off[i] = True      # let go for the rest of this flag's window
                if not self._probe_off[i]:
                    lo[i] = max(lo[i], min(probe, hi[i]))  # keep eq. 33 excited
        u_lo = np.array(lo)
        u_hi = np.array(hi)

        if self.mode == 'open-loop':
            u_each = self.driver.control_signal(vx, vd, dx_ref[0])
            u = clip_u(np.full(4, u_each), self.u_min, self.u_max)
            b_mat = self.allocator.effectiveness_matrix(delta, self._k_nominal)
            achieved = b_mat @ u
            surf = (vx - x_ref[0], vy - x_ref[1], r - x_ref[2])
            self._u_prev = u
            return ControlOutput(
                t_s=float(sample.t_s), u=u, torque_cmd_nm=u_to_torque(u, self.k0),
                v=achieved.copy(), achieved=achieved, reference=x_ref, sliding_surface=surf,
                residual=0.0, residual_weighted=0.0, gains_used=self._k_nominal.copy(), u_lo=u_lo,
                u_hi=u_hi, axis_weights=np.zeros(3), mu_used=mu, iterations=0,
                solve_time_s=0.0, update_time_s=time.perf_counter() - t0, fallback=None,
                status='open-loop', mode=self.mode, friction_limited=limited)

        # complementary speed filter: integrate the measured (ax + vy r), pull to the measured vx
        if self._vx_f is None:
            self._vx_f = vx
        else:
            self._vx_f += self.dt_s * (self._ax_prev + self._vyr_prev)
            self._vx_f += self._vx_alpha * (vx - self._vx_f)
        self._ax_prev = ax
        self._vyr_prev = vy * r
        f_raw = terms['f_hat']
        if self._f_filt is None:
            self._f_filt = list(f_raw)
        else:
            a = self._f_alpha
            ff = self._f_filt
            ff[0] += a * (f_raw[0] - ff[0])
            ff[1] += a * (f_raw[1] - ff[1])
            ff[2] += a * (f_raw[2] - ff[2])
        v, surf = self.smc.control((self._vx_f, vy, r), x_ref, dx_ref, self._f_filt)
        self._s3_prev = surf[2]
        k_arr = np.array(gains)
        b_mat = self.allocator.effectiveness_matrix(delta, k_arr)
        weights = None
        if degraded:
            # the priority check is a discrete decision that depends on the gains and weakly on
            # the steering: recompute it only when either moved (gains by 5 % of k0, steering by
            # 0.02 rad)
            step = 0.05 * self.k0
            key = (tuple(round(g / step) for g in gains), round(delta / 0.02))
            if key != self._w_key:
                b_nom = self.allocator.effectiveness_matrix(delta, self._k_nominal)
                self._w_cache = self.allocator.priority_weights(b_mat, b_nom)
                self._w_key = key
            weights = self._w_cache
        res = self.allocator.allocate(v, b_mat, u_lo, u_hi, weights=weights)
        self._u_prev = res.u
        return ControlOutput(
            t_s=float(sample.t_s), u=res.u, torque_cmd_nm=u_to_torque(res.u, self.k0), v=v,
            achieved=res.achieved, reference=x_ref, sliding_surface=surf,
            residual=res.residual, residual_weighted=res.residual_weighted, gains_used=k_arr,
            u_lo=u_lo, u_hi=u_hi, axis_weights=res.weights, mu_used=mu,
            iterations=res.iterations, solve_time_s=res.solve_time_s,
            update_time_s=time.perf_counter() - t0, fallback=res.fallback, status=res.status,
            mode=self.mode, friction_limited=limited, path_correction_radps=r_c)

    def safe_output(self, t_s: float, reason: str) -> ControlOutput:
        """Defined command for a node whose inputs are stale or invalid: zero drive torque.

        Zero torque (the car coasts, no yaw moment is added) is the one command that is safe
        without knowing the state.

        :param t_s: time stamp, s
        :param reason: why (goes to fallback)
        """
        z3 = np.zeros(3)
        z4 = np.zeros(4)
        u = clip_u(z4, self.u_min, self.u_max)
        return ControlOutput(
            t_s=float(t_s), u=u, torque_cmd_nm=u_to_torque(u, self.k0), v=z3, achieved=z3.copy(),
            reference=(float('nan'),) * 3, sliding_surface=(float('nan'),) * 3, residual=0.0,
            residual_weighted=0.0, gains_used=np.array(self._k_used), u_lo=u.copy(),
            u_hi=u.copy(), axis_weights=np.zeros(3), mu_used=self._mu, iterations=0,
            solve_time_s=0.0, fallback=reason, status='safe', mode=self.mode, safe_mode=True)
