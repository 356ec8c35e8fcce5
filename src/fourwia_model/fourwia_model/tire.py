"""Pacejka Magic Formula tire (paper eq. 10) scaled by friction, with combined slip.

Pure slip (eq. 10, no shifts S_h = S_v = 0)::

    F = D sin(C atan(B x - E (B x - atan(B x)))),  D = D_scale * mu * Fz,  B = B_ref * mu_ref / mu

so the peak grows with mu while the initial slope B*C*D (slip / cornering stiffness) does not
depend on mu: curves for different mu merge at small slip, as in the paper's Fig. 2.

Combined slip uses normalised slips (a similarity method): with s_pk and alpha_pk the pure-slip
peak positions (both proportional to mu), ``sx = s/s_pk``, ``sy = alpha/alpha_pk``,
``rho = hypot(sx, sy)``::

    Fx = (sx/rho) Fx0(rho s_pk),   Fy = -(sy/rho) Fy0(rho alpha_pk)

Because |Fx0| <= Dx and |Fy0| <= Dy, (Fx/Dx)^2 + (Fy/Dy)^2 <= (sx^2 + sy^2)/rho^2 = 1: the friction
ellipse is never exceeded, pure slip is reproduced exactly and small-slip stiffnesses are kept.

Signs (ISO 8855): Fx > 0 drives (s > 0); the slip angle alpha = atan(v_lat / v_long) in the wheel
frame and the lateral force opposes the lateral sliding, Fy = -C_alpha * alpha for small alpha.
"""

import math
import os
from typing import Tuple

import numpy as np

from .params import config_dir, read_param_file

ArrayLike = float | np.ndarray


def _peak_argument(c: float, e: float) -> float:
    """Return z = B*x at which D sin(C atan(z - E(z - atan z))) peaks (needs 1 < C < 2, E <= 1)."""
    target = math.tan(math.pi / (2.0 * c))
    lo, hi = 0.0, 1.0
    while hi - e * (hi - math.atan(hi)) < target:
        hi *= 2.0
        if hi > 1e9:
            raise ValueError(f'Magic Formula with C={c}, E={e} has no peak')
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid - e * (mid - math.atan(mid)) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


class TireModel:
    """Friction-scaled Magic Formula tire with friction-ellipse combined slip.

    All public methods accept floats or shape-(4,) (any broadcastable) arrays and return floats for
    scalar input, arrays otherwise.

    :param b_long: longitudinal stiffness factor B at mu_ref.
    :param c_long: longitudinal shape factor C (1 < C < 2).
    :param e_long: longitudinal curvature factor E (<= 1).
    :param b_lat: lateral stiffness factor B at mu_ref (per rad).
    :param c_lat: lateral shape factor C (1 < C < 2).
    :param e_lat: lateral curvature factor E (<= 1).
    :param d_scale_long: longitudinal peak = d_scale_long * mu * Fz.
    :param d_scale_lat: lateral peak = d_scale_lat * mu * Fz.
    :param mu_ref: friction at which the B values apply.
    :param mu_min_shape: floor of mu used in B = B_ref*mu_ref/mu only.
    :raises ValueError: on invalid coefficients.
    """

    def __init__(self, b_long: float = 12.0, c_long: float = 1.65, e_long: float = 0.0,
                 b_lat: float = 9.0, c_lat: float = 1.6, e_lat: float = 0.0,
                 d_scale_long: float = 1.0, d_scale_lat: float = 1.0, mu_ref: float = 1.0,
                 mu_min_shape: float = 0.05) -> None:
        values = dict(b_long=b_long, c_long=c_long, e_long=e_long, b_lat=b_lat, c_lat=c_lat,
                      e_lat=e_lat, d_scale_long=d_scale_long, d_scale_lat=d_scale_lat,
                      mu_ref=mu_ref, mu_min_shape=mu_min_shape)
        for name, value in values.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ValueError(f'tire parameter {name} must be a finite number, got {value!r}')
        for name in ('b_long', 'b_lat', 'd_scale_long', 'd_scale_lat', 'mu_ref', 'mu_min_shape'):
            if values[name] <= 0.0:
                raise ValueError(f'tire parameter {name} must be > 0, got {values[name]!r}')
        for name in ('c_long', 'c_lat'):
            if not 1.0 < values[name] < 2.0:
                raise ValueError(f'tire shape factor {name} must be in (1, 2) so the curve has a '
                                 f'peak, got {values[name]!r}')
        for name in ('e_long', 'e_lat'):
            if values[name] > 1.0:
                raise ValueError(f'tire curvature factor {name} must be <= 1, '
                                 f'got {values[name]!r}')
        self.b_long, self.c_long, self.e_long = float(b_long), float(c_long), float(e_long)
        self.b_lat, self.c_lat, self.e_lat = float(b_lat), float(c_lat), float(e_lat)
        self.d_scale_long, self.d_scale_lat = float(d_scale_long), float(d_scale_lat)
        self.mu_ref, self.mu_min_shape = float(mu_ref), float(mu_min_shape)
        # peak arguments z = B*x of the pure-slip curves (independent of mu)
        self._zx_pk = _peak_argument(self.c_long, self.e_long)
        self._zy_pk = _peak_argument(self.c_lat, self.e_lat)
        # sx = s * _kx_norm / mu_shape, sy = alpha * _ky_norm / mu_shape  (= s/s_pk,
        # alpha/alpha_pk)
        self._kx_norm = self.b_long * self.mu_ref / self._zx_pk
        self._ky_norm = self.b_lat * self.mu_ref / self._zy_pk
        # small-slip stiffness per unit load: B*C*D/Fz = B_ref*mu_ref*C*D_scale (mu >=
        # mu_min_shape)
        self.slip_stiffness_per_fz = self.b_long * self.mu_ref * self.c_long * self.d_scale_long
        self.cornering_stiffness_per_fz = self.b_lat * self.mu_ref * self.c_lat * self.d_scale_lat

    # ------------------------------------------------------------------ derived quantities
    def peak_slip_ratio(self, mu: float) -> float:
        """Slip ratio of the pure-longitudinal force peak at friction mu."""
        return self._zx_pk / (self.b_long * self.mu_ref / max(mu, self.mu_min_shape))

    def peak_slip_angle_rad(self, mu: float) -> float:
        """Slip angle (rad) of the pure-lateral force peak at friction mu."""
        return self._zy_pk / (self.b_lat * self.mu_ref / max(mu, self.mu_min_shape))

    def slip_stiffness_n(self, fz_n: ArrayLike) -> ArrayLike:
        """Initial slip stiffness dFx/ds at s = 0 (N per unit slip), for mu >= mu_min_shape."""
        return self.slip_stiffness_per_fz * np.maximum(fz_n, 0.0) if isinstance(fz_n, np.ndarray) \
            else self.slip_stiffness_per_fz * max(float(fz_n), 0.0)

    def cornering_stiffness_n_per_rad(self, fz_n: ArrayLike) -> ArrayLike:
        """Initial cornering stiffness -dFy/dalpha at alpha = 0 (N/rad), mu >= mu_min_shape."""
        return self.cornering_stiffness_per_fz * np.maximum(fz_n, 0.0) \
            if isinstance(fz_n, np.ndarray) \
            else self.cornering_stiffness_per_fz * max(float(fz_n), 0.0)

    def normalised_slip_scalar(self, s: float, alpha: float, mu: float) -> float:
        """rho = hypot(s / s_pk, alpha / alpha_pk) at friction mu: 1 at the force peak (-)."""
        m = mu if mu > self.mu_min_shape else self.mu_min_shape
        return math.hypot(s * self._kx_norm / m, alpha * self._ky_norm / m)

    # ------------------------------------------------------------------ scalar hot path
    def forces_scalar(self, s: float, alpha: float, fz: float, mu: float) -> Tuple[float, float]:
        """Combined-slip forces for plain floats, no validation (used inside the plant's step).

        :param s: slip ratio (-).
        :param alpha: slip angle (rad).
        :param fz: normal load (N); <= 0 gives zero force.
        :param mu: friction (-); <= 0 gives zero force.
        :returns: (fx_n, fy_n) in the wheel frame.
        """
        if fz <= 0.0 or mu <= 0.0:
            return 0.0, 0.0
        m = mu if mu > self.mu_min_shape else self.mu_min_shape
        sx = s * self._kx_norm / m
        sy = alpha * self._ky_norm / m
        rho = math.sqrt(sx * sx + sy * sy)
        if rho < 1e-9:  # linear limit of the expressions below
            scale = fz * mu / m
            return (self.slip_stiffness_per_fz * scale * s,
                    -self.cornering_stiffness_per_fz * scale * alpha)
        zx = self._zx_pk * rho
        ex = self.e_long
        phx = zx - ex * (zx - math.atan(zx)) if ex != 0.0 else zx
        fx0 = self.d_scale_long * mu * fz * math.sin(self.c_long * math.atan(phx))  # eq. 10
        zy = self._zy_pk * rho
        ey = self.e_lat
        phy = zy - ey * (zy - math.atan(zy)) if ey != 0.0 else zy
        fy0 = self.d_scale_lat * mu * fz * math.sin(self.c_lat * math.atan(phy))  # eq. 10
        return sx / rho * fx0, -sy / rho * fy0

    # ------------------------------------------------------------------ vectorised public API
    @staticmethod
    def _prepare(slip_ratio: ArrayLike, slip_angle_rad: ArrayLike, fz_n: ArrayLike,
                 mu: ArrayLike):
        s = np.asarray(slip_ratio, dtype=float)
        a = np.asarray(slip_angle_rad, dtype=float)
        fz = np.asarray(fz_n, dtype=float)
        m = np.asarray(mu, dtype=float)
        for name, arr in (('slip_ratio', s), ('slip_angle_rad', a), ('fz_n', fz), ('mu', m)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f'tire input {name} must be finite, got {arr!r}')
        if np.any(m < 0.0):
            raise ValueError(f'friction coefficient mu must be >= 0, got {m!r}')
        try:
            s, a, fz, m = np.broadcast_arrays(s, a, fz, m)
        except ValueError as exc:
            raise ValueError(f'tire inputs have incompatible shapes: {exc}') from None
        return s, a, fz, m

    def _forces_array(self, s: np.ndarray, a: np.ndarray, fz: np.ndarray, mu: np.ndarray):
        fz = np.maximum(fz, 0.0)  # no ground contact -> no force (defined safe behaviour)
        m = np.maximum(mu, self.mu_min_shape)
        sx = s * self._kx_norm / m
        sy = a * self._ky_norm / m
        rho = np.hypot(sx, sy)
        small = rho < 1e-9
        rho_safe = np.where(small, 1.0, rho)
        zx = self._zx_pk * rho
        phx = zx - self.e_long * (zx - np.arctan(zx))
        fx0 = self.d_scale_long * mu * fz * np.sin(self.c_long * np.arctan(phx))  # eq. 10
        zy = self._zy_pk * rho
        phy = zy - self.e_lat * (zy - np.arctan(zy))
        fy0 = self.d_scale_lat * mu * fz * np.sin(self.c_lat * np.arctan(phy))  # eq. 10
        scale = fz * mu / m
        fx = np.where(small, self.slip_stiffness_per_fz * scale * s, sx / rho_safe * fx0)
        fy = np.where(small, -self.cornering_stiffness_per_fz * scale * a, -sy / rho_safe * fy0)
        return fx, fy

    @staticmethod
    def _out(x: np.ndarray) -> ArrayLike:
        return float(x) if x.ndim == 0 else x

    def forces(self, slip_ratio: ArrayLike, slip_angle_rad: ArrayLike, fz_n: ArrayLike,
               mu: ArrayLike) -> Tuple[ArrayLike, ArrayLike]:
        """Combined-slip tire forces in the wheel frame.

        :param slip_ratio: longitudinal slip ratio (eq. 9), -.
        :param slip_angle_rad: slip angle (eq. 7 derived from geometry), rad.
        :param fz_n: normal load, N (negative is treated as 0: wheel off the ground).
        :param mu: tire-road friction coefficient (>= 0).
        :returns: (fx_n, fy_n).
        :raises ValueError: on NaN/inf input, negative mu or incompatible shapes.
        """
        s, a, fz, m = self._prepare(slip_ratio, slip_angle_rad, fz_n, mu)
        fx, fy = self._forces_array(s, a, fz, m)
        return self._out(fx), self._out(fy)

    def fx_pure(self, slip_ratio: ArrayLike, fz_n: ArrayLike, mu: ArrayLike) -> ArrayLike:
        """Pure longitudinal force (zero slip angle), N.

        :param slip_ratio: slip ratio, -.
        :param fz_n: normal load, N.
        :param mu: friction coefficient.
        """
        return self.forces(slip_ratio, 0.0, fz_n, mu)[0]

    def fy_pure(self, slip_angle_rad: ArrayLike, fz_n: ArrayLike, mu: ArrayLike) -> ArrayLike:
        """Pure lateral force (zero slip ratio), N; ISO sign: opposes alpha.

        :param slip_angle_rad: slip angle, rad.
        :param fz_n: normal load, N.
        :param mu: friction coefficient.
        """
        return self.forces(0.0, slip_angle_rad, fz_n, mu)[1]

    def dfx_dmu(self, slip_ratio: ArrayLike, slip_angle_rad: ArrayLike, fz_n: ArrayLike,
                mu: ArrayLike) -> ArrayLike:
        """Sensitivity of the combined longitudinal force to friction, dFx/dmu (N), eq. 21/25.

        Central difference with step 1e-5 (one-sided at mu < 1e-5). Positive for s > 0 (and
        negative for s < 0): the peak rises with mu while the small-slip slope stays.

        :param slip_ratio: slip ratio, -.
        :param slip_angle_rad: slip angle, rad.
        :param fz_n: normal load, N.
        :param mu: friction coefficient (>= 0).
        """
        s, a, fz, m = self._prepare(slip_ratio, slip_angle_rad, fz_n, mu)
        h = 1e-5
        lo = np.maximum(m - h, 0.0)
        hi = lo + 2.0 * h
        f_hi, _ = self._forces_array(s, a, fz, hi)
        f_lo, _ = self._forces_array(s, a, fz, lo)
        return self._out((f_hi - f_lo) / (2.0 * h))


def default_tire_yaml() -> str:
    """Path of the packaged tire.yaml."""
    return os.path.join(config_dir('fourwia_model'), 'tire.yaml')


def load_tire_model(path: str | None = None) -> TireModel:
    """Build a TireModel from a ROS parameter file (keys ``tire.*``).

    :param path: YAML path; None = packaged config/tire.yaml.
    :raises ValueError: on missing/invalid values.
    """
    flat = read_param_file(path or default_tire_yaml())
    keymap = {
        'tire.longitudinal.B': 'b_long', 'tire.longitudinal.C': 'c_long',
        'tire.longitudinal.E': 'e_long', 'tire.longitudinal.D_scale': 'd_scale_long',
        'tire.lateral.B': 'b_lat', 'tire.lateral.C': 'c_lat', 'tire.lateral.E': 'e_lat',
        'tire.lateral.D_scale': 'd_scale_lat', 'tire.mu_ref': 'mu_ref',
        'tire.mu_min_shape': 'mu_min_shape',
    }
    kwargs = {}
    for key, value in flat.items():
        if not key.startswith('tire.'):
            continue
        if key not in keymap:
            raise ValueError(f'unknown tire parameter {key!r}; known: {sorted(keymap)}')
        kwargs[keymap[key]] = float(value) if isinstance(value, int) and \
            not isinstance(value, bool) else value
    return TireModel(**kwargs)
