"""Driver corrective steering after a fault (paper eq. 47).

    sigma_c = 0                                        if t - t_f <= tau3
    sigma_c = h * eps / (1 + tau1 s) * exp(-tau2 s)    if t - t_f >  tau3

eps is the lateral error between the target path and a preview point ``preview_m`` ahead of the CG
along the vehicle heading (single-point preview driver; the paper refers to a driver-vehicle model
for eps): for a straight target line y = y_ref, eps = y_ref - (y + preview_m sin(psi)). A positive
eps (car right of the path) steers left (positive road-wheel angle). The first-order filter is
discretised exactly at the call period dt; the dead time tau2 is a FIFO of round(tau2/dt) samples.
"""

from collections import deque
import math


class CorrectiveDriver:
    """Eq. 47 corrective steering for a straight target line.

    :param tau1_s: first-order lag of the steering action, s (paper 0.02).
    :param tau2_s: dead time, s (paper 0.02).
    :param tau3_s: response lag after the fault onset, s (paper 1 or 2).
    :param gain_h_radpm: gain h, rad of road-wheel angle per m of path error.
    :param preview_m: preview distance for eps, m.
    :param dt_s: call period, s.
    :param y_ref_m: lateral position of the target line, m.
    :param max_correction_rad: saturation of the corrective road-wheel angle, rad.
    :param enabled: False = always 0.
    :raises ValueError: on invalid settings.
    """

    def __init__(self, tau1_s: float = 0.02, tau2_s: float = 0.02, tau3_s: float = 1.0,
                 gain_h_radpm: float = 0.01, preview_m: float = 15.0, dt_s: float = 0.005,
                 y_ref_m: float = 0.0, max_correction_rad: float = 0.1,
                 enabled: bool = True) -> None:
        values = dict(tau1_s=tau1_s, tau2_s=tau2_s, tau3_s=tau3_s, gain_h_radpm=gain_h_radpm,
                      preview_m=preview_m, dt_s=dt_s, y_ref_m=y_ref_m,
                      max_correction_rad=max_correction_rad)
        for name, value in values.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ValueError(f'driver {name} must be a finite number, got {value!r}')
        for name in ('tau1_s', 'tau2_s', 'tau3_s', 'gain_h_radpm', 'preview_m'):
            if values[name] < 0.0:
                raise ValueError(f'driver {name} must be >= 0, got {values[name]!r}')
        if dt_s <= 0.0 or max_correction_rad <= 0.0:
            raise ValueError('driver dt_s and max_correction_rad must be > 0')
        self.tau1_s, self.tau2_s, self.tau3_s = float(tau1_s), float(tau2_s), float(tau3_s)
        self.gain_h_radpm, self.preview_m = float(gain_h_radpm), float(preview_m)
        self.dt_s, self.y_ref_m = float(dt_s), float(y_ref_m)
        self.max_correction_rad = float(max_correction_rad)
        self.enabled = bool(enabled)
        self._a = 1.0 if self.tau1_s <= 0.0 else 1.0 - math.exp(-self.dt_s / self.tau1_s)
        self._n_delay = int(round(self.tau2_s / self.dt_s))
        self.reset()

    @classmethod
    def from_config(cls, cfg: dict | None, dt_s: float,
                    tau3_override_s: float | None = None) -> 'CorrectiveDriver':
        """Build from a scenario's ``driver`` dict (None = disabled driver).

        :param cfg: dict with tau1_s, tau2_s, tau3_s, gain_h_radpm, preview_m, enabled, ...
        :param dt_s: call period, s.
        :param tau3_override_s: replaces tau3_s (the lag under study) if given.
        """
        cfg = dict(cfg or {'enabled': False})
        enabled = bool(cfg.pop('enabled', True))
        if tau3_override_s is not None:
            cfg['tau3_s'] = tau3_override_s
        known = {'tau1_s', 'tau2_s', 'tau3_s', 'gain_h_radpm', 'preview_m', 'y_ref_m',
                 'max_correction_rad'}
        unknown = set(cfg) - known
        if unknown:
            raise ValueError(f'unknown driver settings {sorted(unknown)}; known: {sorted(known)}')
        return cls(dt_s=dt_s, enabled=enabled, **{k: float(v) for k, v in cfg.items()})

    def reset(self) -> None:
        """Forget the filter and delay states."""
        self._filt = 0.0
        self._fifo = deque([0.0] * self._n_delay)
        self.last_error_m = 0.0
        self.last_output_rad = 0.0

    def path_error_m(self, y_m: float, psi_rad: float) -> float:
        """eps: target line minus the preview point's lateral position, m."""
        return self.y_ref_m - (y_m + self.preview_m * math.sin(psi_rad))

    def step(self, t: float, y_m: float, psi_rad: float, t_fault: float | None) -> float:
        """Corrective road-wheel angle for this period (call once per dt_s).

        :param t: time, s.
        :param y_m: lateral position of the CG, m.
        :param psi_rad: heading, rad.
        :param t_fault: fault onset time t_f (None = no fault: no correction).
        :returns: sigma_c, rad.
        """
        eps = self.path_error_m(y_m, psi_rad)
        self.last_error_m = eps
        if not self.enabled or t_fault is None or t - t_fault <= self.tau3_s:  # eq. 47, first case
            self.last_output_rad = 0.0
            return 0.0
        self._filt += (self.gain_h_radpm * eps - self._filt) * self._a  # 1/(1 + tau1 s), eq. 47
        if self._n_delay > 0:  # exp(-tau2 s)
            self._fifo.append(self._filt)
            out = self._fifo.popleft()
        else:
            out = self._filt
        lim = self.max_correction_rad
        out = lim if out > lim else (-lim if out < -lim else out)
        self.last_output_rad = out
        return out
