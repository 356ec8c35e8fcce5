"""Intervals and the tail fit used by the report and the threshold fit.

* Detection probability: k of n runs, the exact Clopper-Pearson interval (beta quantiles).
* False alarms per hour: k alarms in T hours, the exact Poisson interval (chi-square
  quantiles); with k = 0 the upper bound is -ln(alpha) / T (3.0 / T at 95 %).
* Tail of the healthy block maxima: the excesses over a high threshold u (peaks over
  threshold) fitted by maximum likelihood with the generalised Pareto law,
  P(X > x | X > u) = (1 + xi (x - u) / sigma)^(-1/xi). A fitted shape xi > 0 (a heavy tail:
  the campaigns here give 0.1-0.25) is used as it is; a fitted xi <= 0 (a bounded or light
  tail, whose extrapolation would end at a finite upper point) is replaced by xi = 0, the
  exponential tail with sigma = the mean excess, which lies above it: the prediction errs
  towards more false alarms, never fewer.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from scipy import stats as sps

CONFIDENCE = 0.95


def clopper_pearson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Exact two-sided binomial interval for k successes in n trials (nan, nan if n = 0)."""
    if n <= 0:
        return math.nan, math.nan
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(sps.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(sps.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def poisson_rate(k: int, hours: float, confidence: float = CONFIDENCE
                 ) -> tuple[float, float, float]:
    """(rate, lower, upper) per hour for k events in ``hours``: exact two-sided interval,
    and for k = 0 the one-sided upper bound -ln(1 - confidence) / hours."""
    if hours <= 0:
        return math.nan, math.nan, math.nan
    a = 1.0 - confidence
    if k == 0:
        return 0.0, 0.0, -math.log(a) / hours
    lo = float(sps.chi2.ppf(a / 2, 2 * k)) / 2 / hours
    hi = float(sps.chi2.ppf(1 - a / 2, 2 * k + 2)) / 2 / hours
    return k / hours, lo, hi


@dataclass
class TailFit:
    """Peaks-over-threshold fit of block maxima: for x >= u,
    P(M > x) = p_u (1 + shape (x - u) / scale)^(-1 / shape) (shape 0: p_u exp(-(x - u) / scale)).
    """

    u: float              # threshold (N)
    scale: float          # generalised Pareto scale sigma (N)
    p_u: float            # fraction of blocks above u
    n_blocks: int
    n_excess: int
    gpd_shape: float      # the fitted generalised Pareto shape xi (reported)
    blocks_per_hour: float
    shape: float = 0.0    # the shape used: max(gpd_shape, 0)

    def _tail(self, x: np.ndarray) -> np.ndarray:
        z = np.maximum(x - self.u, 0.0) / self.scale
        if self.shape > 0:
            return self.p_u * (1.0 + self.shape * z) ** (-1.0 / self.shape)
        return self.p_u * np.exp(-z)

    def exceed_prob(self, x: np.ndarray | float, empirical: np.ndarray) -> np.ndarray:
        """P(block max > x): empirical below u, the fitted tail above."""
        x = np.asarray(x, dtype=float)
        emp = np.array([np.mean(empirical > xi) for xi in np.atleast_1d(x)]).reshape(x.shape)
        tail = self._tail(x) if self.scale > 0 else 0.0 * x
        return np.where(x >= self.u, tail, emp)

    def rate_per_hour(self, x, empirical: np.ndarray) -> np.ndarray:
        return self.blocks_per_hour * self.exceed_prob(x, empirical)

    def threshold_for_rate(self, rate_per_hour: float) -> float:
        """The x whose predicted rate is rate_per_hour (on the fitted tail: x >= u)."""
        p = rate_per_hour / self.blocks_per_hour
        if p >= self.p_u or self.scale <= 0:
            return self.u
        if self.shape > 0:
            return self.u + self.scale / self.shape * ((self.p_u / p) ** self.shape - 1.0)
        return self.u + self.scale * math.log(self.p_u / p)


def fit_tail(maxima: np.ndarray, hours: float, quantile: float = 0.9,
             min_excess: int = 10) -> TailFit:
    """Fit the upper tail of block maxima (see the module docstring).

    :param maxima: block maxima (N), one per block of healthy driving
    :param hours: the driving time of all the blocks together (h)
    :param quantile: the threshold u is this quantile of the maxima, lowered if needed so
        that at least min_excess blocks exceed it
    :raises ValueError: fewer than min_excess + 1 blocks
    """
    x = np.sort(np.asarray(maxima, dtype=float))
    n = len(x)
    if n < min_excess + 1:
        raise ValueError(f'need at least {min_excess + 1} healthy blocks to fit a tail, got {n}')
    u = float(np.quantile(x, quantile))
    if np.sum(x > u) < min_excess:
        u = float(x[n - min_excess - 1])
    exc = x[x > u] - u
    if len(exc) == 0:       # all maxima equal (e.g. never excited): a degenerate tail
        return TailFit(u, 0.0, 0.0, n, 0, math.nan, n / hours)
    shape, gpd_scale = math.nan, math.nan
    if len(exc) >= 5 and np.ptp(exc) > 0:
        try:
            shape, _, gpd_scale = (float(v) for v in sps.genpareto.fit(exc, floc=0.0))
        except Exception:  # noqa: BLE001 - no shape: the exponential tail below
            shape = math.nan
    if math.isfinite(shape) and shape > 0 and gpd_scale > 0:
        return TailFit(u, gpd_scale, len(exc) / n, n, len(exc), shape, n / hours, shape)
    return TailFit(u, float(np.mean(exc)), len(exc) / n, n, len(exc), shape, n / hours, 0.0)
