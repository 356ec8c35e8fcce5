"""3-DOF body + 4 wheel-spin vehicle model of the 4WIA car (paper eq. 1-3, 7-12).

States: global pose (x, y, psi), body velocities (vx, vy, yaw rate), wheel speeds omega[4] and the
actual motor torques T[4] (first-order response to k*u). Per substep:

1. motors: T += (k u - T)(1 - exp(-dt/tau)) (eq. 4 plus optional lag), u clamped to [u_min, u_max];
2. normal loads from the previous substep's accelerations (quasi-static load transfer);
3. per wheel: wheel-frame velocity, slip ratio (eq. 9), slip angle (eq. 7), combined tire forces
   (eq. 10), rolling resistance (eq. 12), optional additive tire-force disturbance;
4. wheel spin (eq. 11) I_w domega = T - R (Fx + F_roll), integrated LINEARISED-IMPLICIT:
   omega+ = omega + dt f / (1 + dt J), J = R^2 K_s / (I_w max(|V|, |omega R|, v_min)), with K_s
   the tire's small-slip stiffness. The wheel mode has time constant I_w V / (R^2 K_s): about
   3 ms at 15 km/h, 1.5 ms at 2 m/s and 0.36 ms at the 0.5 m/s regularisation floor, where
   explicit Euler at 1 ms diverges (|1 - dt/tau| = 1.8); at 2 m/s it is already inaccurate
   (dt/tau = 0.7). The implicit factor makes the update unconditionally stable on the tire's
   rising branch and keeps the exact equilibrium (f = 0 is unchanged by the factor).
   The longitudinal force handed to the body is the linearised tire force at the NEW wheel
   speed, i.e. eq. 5 with the discrete wheel acceleration, Fx = (T - I_w domega/dt)/R - F_roll
   (clipped to the friction ellipse): wheel and body exchange the same force, and while the car
   accelerates the force is right to O(dt) instead of carrying the backward-Euler lag (a 5 %
   force error at 2 m/s without this). The implicit update also extrapolates the wheel-centre
   speed to the end of the step with the previous substep's acceleration, so the end-of-step
   slip is not biased by a*dt/V;
5. body (eq. 1 with the full force sums of eq. 2 re-derived from geometry): explicit Euler for
   vx, vy, yaw rate (modes of >= 15 ms at low speed), then the pose with the updated velocities
   (semi-implicit Euler).

Default integration step 1 ms (PlantSim runs 5 substeps per 5 ms control period). The hot loop uses
plain floats and ``math`` (numpy on 4-vectors costs about 1 us per call, far too slow at 1 kHz);
eqs. 7-9 and 12 come from the scalar forms in ``fourwia_model.kinematics``.
"""

from dataclasses import dataclass, field
import math
from typing import Callable, List, Sequence

import numpy as np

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


def _arr4(value) -> np.ndarray:
    return np.array(value, dtype=float).reshape(4)


@dataclass
class VehicleState:
    """Full plant state (SI, ISO 8855 body frame, global pose in the ground frame).

    :param t_s: time, s (alias ``t``).
    :param x_m: global x position of the CG, m.
    :param y_m: global y position of the CG, m.
    :param psi_rad: heading, rad (CCW +).
    :param vx_mps: body longitudinal speed, m/s.
    :param vy_mps: body lateral speed, m/s.
    :param yaw_rate_radps: yaw rate, rad/s (CCW +).
    :param omega_radps: wheel speeds [4], rad/s.
    :param torque_nm: actual motor torques [4], Nm.
    :param ax_mps2: CG longitudinal acceleration (body frame) of the last step, m/s^2.
    :param ay_mps2: CG lateral acceleration (body frame) of the last step, m/s^2.
    """

    t_s: float = 0.0
    x_m: float = 0.0
    y_m: float = 0.0
    psi_rad: float = 0.0
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    yaw_rate_radps: float = 0.0
    omega_radps: np.ndarray = field(default_factory=lambda: np.zeros(4))
    torque_nm: np.ndarray = field(default_factory=lambda: np.zeros(4))
    ax_mps2: float = 0.0
    ay_mps2: float = 0.0

    def __post_init__(self) -> None:
        self.omega_radps = _arr4(self.omega_radps)
        self.torque_nm = _arr4(self.torque_nm)

    @property
    def t(self) -> float:
        """Time, s (same as t_s)."""
        return self.t_s

    @staticmethod
    def rolling(vx_mps: float, r_eff_m: float, **kwargs) -> 'VehicleState':
        """State driving straight at vx with free-rolling wheels (omega = vx / R).

        :param vx_mps: speed, m/s.
        :param r_eff_m: rolling radius, m.
        :param kwargs: other fields.
        """
        return VehicleState(vx_mps=vx_mps, omega_radps=np.full(4, vx_mps / r_eff_m), **kwargs)

    def copy(self) -> 'VehicleState':
        """Deep copy."""
        return VehicleState(self.t_s, self.x_m, self.y_m, self.psi_rad, self.vx_mps, self.vy_mps,
                            self.yaw_rate_radps, self.omega_radps.copy(), self.torque_nm.copy(),
                            self.ax_mps2, self.ay_mps2)


Disturbance = Callable[[float], Sequence[float]]


class TireForceDisturbance:
    """Bounded additive longitudinal tire-force error d_i(t), |d_i| <= d0 (Sec. 3.2, eq. 28-30).

    d_i(t) = A_s sin(2 pi f t + i pi/2) + r_i(t), where r_i is a piecewise-linear interpolation of
    uniform random knots in [-A_r, A_r] spaced ``hold_s`` apart (continuous, repeatable by seed).
    Hence |d_i| <= A_s + A_r = :attr:`bound_n`.

    :param sine_amplitude_n: A_s, N.
    :param sine_freq_hz: f, Hz.
    :param random_amplitude_n: A_r, N.
    :param random_hold_s: knot spacing of the random part, s.
    :param seed: random seed.
    """

    def __init__(self, sine_amplitude_n: float = 15.0, sine_freq_hz: float = 1.0,
                 random_amplitude_n: float = 10.0, random_hold_s: float = 0.2,
                 seed: int = 7) -> None:
        for name, value in (('sine_amplitude_n', sine_amplitude_n),
                            ('sine_freq_hz', sine_freq_hz),
                            ('random_amplitude_n', random_amplitude_n)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise ValueError(f'disturbance {name} must be a finite number >= 0, got {value!r}')
        if not (isinstance(random_hold_s, (int, float)) and random_hold_s > 0.0):
            raise ValueError(f'disturbance random_hold_s must be > 0, got {random_hold_s!r}')
        self.sine_amplitude_n = float(sine_amplitude_n)
        self.sine_freq_hz = float(sine_freq_hz)
        self.random_amplitude_n = float(random_amplitude_n)
        self.random_hold_s = float(random_hold_s)
        self._rng = np.random.default_rng(seed)
        self._knots: List[List[float]] = []
        self._extend(64)

    @property
    def bound_n(self) -> float:
        """The bound d0 on |d_i|, N."""
        return self.sine_amplitude_n + self.random_amplitude_n

    def _extend(self, n: int) -> None:
        a = self.random_amplitude_n
        new = self._rng.uniform(-a, a, size=(n, 4)) if a > 0.0 else np.zeros((n, 4))
        self._knots.extend(new.tolist())

    def __call__(self, t_s: float) -> List[float]:
        """Disturbance of the four wheels at time t, N."""
        if t_s < 0.0:
            t_s = 0.0
        pos = t_s / self.random_hold_s
        j = int(pos)
        while j + 1 >= len(self._knots):
            self._extend(len(self._knots))
        frac = pos - j
        k0, k1 = self._knots[j], self._knots[j + 1]
        w = 2.0 * math.pi * self.sine_freq_hz * t_s
        a = self.sine_amplitude_n
        return [a * math.sin(w + 0.5 * math.pi * i) + k0[i] + (k1[i] - k0[i]) * frac
                for i in range(4)]


class VehicleModel:
    """The 4WIA vehicle: body, wheels, motors, tires. See the module docstring for the integrator.

    :param params: vehicle parameters.
    :param tire: tire model (true tire of the plant).
    :param mu: true friction coefficient, scalar or per wheel [4].
    :param disturbance: optional callable t_s -> 4 additive longitudinal tire-force errors (N),
        used by the model-error scenario (paper Sec. 3.2, eq. 28-30).
    :param v_min: slip regularisation floor, m/s.
    :param tire_rear: optional different tire on the rear axle (None: ``tire`` on all wheels).
    """

    def __init__(self, params: VehicleParams, tire: TireModel,
                 mu: float | Sequence[float] = 0.8,
                 disturbance: Disturbance | None = None, v_min: float = V_MIN_MPS,
                 tire_rear: TireModel | None = None) -> None:
        self.params = params
        self.tire = tire
        self.tire_rear = tire_rear if tire_rear is not None else tire
        self.disturbance = disturbance
        self.v_min = float(v_min)
        if not self.v_min > 0.0:
            raise ValueError(f'v_min must be > 0, got {v_min!r}')
        self.set_mu(mu)
        p = params
        self._x = p.wheel_x_m
        self._y = p.wheel_y_m
        self._last = {'fx': [0.0] * 4, 'fy': [0.0] * 4, 'fz': [0.0] * 4, 'slip': [0.0] * 4,
                      'alpha': [0.0] * 4, 'froll': [0.0] * 4, 'dist': [0.0] * 4}

    def set_mu(self, mu: float | Sequence[float]) -> None:
        """Set the true friction (scalar or per wheel).

        :param mu: friction coefficient(s), >= 0.
        """
        arr = np.broadcast_to(np.asarray(mu, dtype=float), (4,))
        if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
            raise ValueError(f'mu must be finite and >= 0, got {mu!r}')
        self._mu = [float(v) for v in arr]

    @property
    def mu(self) -> np.ndarray:
        """True friction per wheel [4]."""
        return np.array(self._mu)

    # ------------------------------------------------------------------ truth for logging
    @property
    def last_fx_n(self) -> np.ndarray:
        """Longitudinal tire forces of the last substep (wheel frames, incl. disturbance), N."""
        return np.array(self._last['fx'])

    @property
    def last_fy_n(self) -> np.ndarray:
        """Lateral tire forces of the last substep (wheel frames), N."""
        return np.array(self._last['fy'])

    @property
    def last_fz_n(self) -> np.ndarray:
        """Normal loads of the last substep, N."""
        return np.array(self._last['fz'])

    @property
    def last_slip_ratio(self) -> np.ndarray:
        """Slip ratios of the last substep."""
        return np.array(self._last['slip'])

    @property
    def last_slip_angle_rad(self) -> np.ndarray:
        """Slip angles of the last substep, rad."""
        return np.array(self._last['alpha'])

    @property
    def last_froll_n(self) -> np.ndarray:
        """Rolling-resistance forces of the last substep (eq. 12), N."""
        return np.array(self._last['froll'])

    @property
    def last_disturbance_n(self) -> np.ndarray:
        """Additive tire-force disturbance of the last substep, N."""
        return np.array(self._last['dist'])

    # ------------------------------------------------------------------ public stepping
    @staticmethod
    def _check_inputs(u, delta_rad, gains, dt) -> tuple:
        ua = np.asarray(u, dtype=float)
        ka = np.asarray(gains, dtype=float)
        if ua.shape != (4,) or ka.shape != (4,):
            raise ValueError(f'u and gains must have shape (4,), got {ua.shape}, {ka.shape}')
        if not (np.all(np.isfinite(ua)) and np.all(np.isfinite(ka))):
            raise ValueError(f'u and gains must be finite, got u={ua!r}, gains={ka!r}')
        d = float(delta_rad)
        if not math.isfinite(d):
            raise ValueError(f'delta_rad must be finite, got {delta_rad!r}')
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be > 0, got {dt!r}')
        return ua.tolist(), d, ka.tolist()

    def step(self, state: VehicleState, u, delta_rad: float, gains, dt: float) -> VehicleState:
        """Advance one integration step (see module docstring).

        :param state: current state (not modified).
        :param u: control signals [4] (clamped to [u_min, u_max]).
        :param delta_rad: front road-wheel angle, rad.
        :param gains: true motor gains k[4] (Nm per unit u).
        :param dt: step, s (1e-3 recommended).
        :returns: new state.
        :raises ValueError: on bad input.
        """
        return self.advance(state, u, delta_rad, gains, dt, 1)

    def advance(self, state: VehicleState, u, delta_rad: float, gains, dt: float,
                n_substeps: int = 1) -> VehicleState:
        """Advance ``n_substeps`` integration steps of ``dt`` with inputs held.

        :param state: current state (not modified).
        :param u: control signals [4].
        :param delta_rad: front road-wheel angle, rad.
        :param gains: true motor gains k[4].
        :param dt: integration step, s.
        :param n_substeps: number of steps.
        :returns: new state.
        """
        ul, d, kl = self._check_inputs(u, delta_rad, gains, dt)
        st = self.pack(state)
        self.integrate(st, ul, d, lambda _t: kl, dt, int(n_substeps))
        return self.unpack(st)

    @staticmethod
    def pack(state: VehicleState) -> List[float]:
        """State -> flat float list [t, x, y, psi, vx, vy, r, w0..w3, T0..T3, ax, ay]."""
        om = state.omega_radps
        tq = state.torque_nm
        return [float(state.t_s), float(state.x_m), float(state.y_m), float(state.psi_rad),
                float(state.vx_mps), float(state.vy_mps), float(state.yaw_rate_radps),
                float(om[0]), float(om[1]), float(om[2]), float(om[3]),
                float(tq[0]), float(tq[1]), float(tq[2]), float(tq[3]),
                float(state.ax_mps2), float(state.ay_mps2)]

    @staticmethod
    def unpack(st: List[float]) -> VehicleState:
        """Flat float list -> VehicleState."""
        return VehicleState(st[0], st[1], st[2], st[3], st[4], st[5], st[6],
                            np.array(st[7:11]), np.array(st[11:15]), st[15], st[16])

    # ------------------------------------------------------------------ hot loop
    def integrate(self, st: List[float], u: List[float], delta: float,
                  gains_fn: Callable[[float], List[float]], dt: float, n: int) -> None:
        """Integrate in place on a packed state (no validation; used by PlantSim).

        :param st: packed state (modified).
        :param u: control signals [4] as floats.
        :param delta: road-wheel angle, rad.
        :param gains_fn: t_s -> true gains [4] (floats), evaluated each substep.
        :param dt: integration step, s.
        :param n: number of substeps.
        """
        p = self.params
        tire = self.tire
        m = p.mass_kg
        iz = p.i_z_kgm2
        iw = p.i_w_kgm2
        rad = p.r_eff_m
        ra, rb = p.roll_a, p.roll_b
        cdrag = p.aero_drag_coeff
        u_lo, u_hi = p.u_min, p.u_max
        a_mot = 1.0 if p.motor_tau_s <= 0.0 else 1.0 - math.exp(-dt / p.motor_tau_s)
        vmin = self.v_min
        xs, ys = self._x, self._y
        mus = self._mu
        tires = (tire, tire, self.tire_rear, self.tire_rear)
        ks_fzs = [tr.slip_stiffness_per_fz for tr in tires]
        mu_floors = [tr.mu_min_shape for tr in tires]
        forces_fns = [tr.forces_scalar for tr in tires]
        dxs = [tr.d_scale_long for tr in tires]
        dys = [tr.d_scale_lat for tr in tires]
        dist_fn = self.disturbance
        rolling_resistance = rolling_resistance_scalar
        slip_ratio = slip_ratio_scalar
        slip_angle = slip_angle_scalar
        cd, sd = math.cos(delta), math.sin(delta)
        uc = [u_lo if v < u_lo else (u_hi if v > u_hi else v) for v in u]
        normal_loads = normal_loads_scalar
        last = self._last
        lfx, lfy, lfz, lsl, lal, lfr, ldi = (last['fx'], last['fy'], last['fz'], last['slip'],
                                             last['alpha'], last['froll'], last['dist'])
        t, x, y, psi, vx, vy, r = st[0], st[1], st[2], st[3], st[4], st[5], st[6]
        om = st[7:11]
        tq = st[11:15]
        ax, ay = st[15], st[16]
        for _ in range(n):
            k = gains_fn(t)
            dist = dist_fn(t) if dist_fn is not None else (0.0, 0.0, 0.0, 0.0)
            # normal loads from the previous accelerations (quasi-static transfer, >= 0)
            fzs = normal_loads(p, ax, ay)
            fxb = 0.0
            fyb = 0.0
            mz = 0.0
            dvx_prev = ax + vy * r  # d(vx)/dt of the previous substep (eq. 1)
            dvy_prev = ay - vx * r  # d(vy)/dt of the previous substep (eq. 1)
            # wheel-centre velocities in the wheel frames (eq. 8)
            vls, vts = wheel_velocities_scalar(xs, ys, vx, vy, r, cd, sd)
            for i in range(4):
                fz = fzs[i]
                # motor (eq. 4 + first-order response)
                ti = tq[i] + (k[i] * uc[i] - tq[i]) * a_mot
                tq[i] = ti
                vl = vls[i]
                wi = om[i]
                vr = wi * rad
                s, den = slip_ratio(vr, vl, vmin)  # eq. 9
                alpha = slip_angle(vts[i], vl, vmin)  # eq. 7 (derived)
                mu_i = mus[i]
                fx, fy = forces_fns[i](s, alpha, fz, mu_i)  # eq. 10, combined slip
                fx += dist[i]
                froll = rolling_resistance(fz, vl, vr, ra, rb)  # eq. 12
                # wheel spin, eq. 11, linearised-implicit
                f = (ti - rad * (fx + froll)) / iw
                kscale = 1.0 if mu_i >= mu_floors[i] else mu_i / mu_floors[i]
                jac = rad * rad * ks_fzs[i] * fz * kscale / (iw * den)
                # the implicit update aims at the wheel-centre speed at the END of the step,
                # extrapolated with the previous substep's acceleration (removes an a*dt/V slip
                # lag)
                if i < 2:
                    dvl = (dvx_prev * cd + dvy_prev * sd) * dt
                else:
                    dvl = dvx_prev * dt
                wn = wi + dt * (f + jac * dvl / rad) / (1.0 + dt * jac)
                om[i] = wn
                # force passed to the body: the linearised tire force at the new wheel speed, i.e.
                # eq. 5 with the discrete wheel acceleration (wheel and body exchange the same
                # force)
                fx = (ti - iw * (wn - wi) / dt) / rad - froll  # eq. 5
                # keep it inside the friction ellipse (the linearisation may overshoot near the
                # peak)
                dmax_y = dys[i] * mu_i * fz
                if dmax_y > 0.0:
                    q = fy / dmax_y
                    q = 1.0 - q * q
                    lim = dxs[i] * mu_i * fz * (math.sqrt(q) if q > 0.0 else 0.0)
                else:
                    lim = 0.0
                if fx > lim:
                    fx = lim
                elif fx < -lim:
                    fx = -lim
                # body-frame forces (front rotated by delta), yaw moment from geometry
                if i < 2:
                    fbx = fx * cd - fy * sd
                    fby = fx * sd + fy * cd
                else:
                    fbx = fx
                    fby = fy
                fxb += fbx
                fyb += fby
                mz += xs[i] * fby - ys[i] * fbx
                lfx[i] = fx
                lfy[i] = fy
                lfz[i] = fz
                lsl[i] = s
                lal[i] = alpha
                lfr[i] = froll
                ldi[i] = dist[i]
            drag = cdrag * vx * (vx if vx >= 0.0 else -vx)
            ax = (fxb - drag) / m  # body-frame acceleration of the CG
            ay = fyb / m
            dvx = vy * r + ax  # eq. 1
            dvy = -vx * r + ay  # eq. 1
            dr = mz / iz  # eq. 1
            vx += dt * dvx
            vy += dt * dvy
            r += dt * dr
            cp, sp = math.cos(psi), math.sin(psi)
            x += dt * (vx * cp - vy * sp)
            y += dt * (vx * sp + vy * cp)
            psi += dt * r
            t += dt
        st[0], st[1], st[2], st[3], st[4], st[5], st[6] = t, x, y, psi, vx, vy, r
        st[7:11] = om
        st[11:15] = tq
        st[15], st[16] = ax, ay
