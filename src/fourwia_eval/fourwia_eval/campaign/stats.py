"""Intervals and the tail fit used by the report and the threshold fit.

* Detection probability: k of n runs, the exact Clopper-Pearson interval (beta quantiles).
* False alarms per hour: k alarms in T hours, the exact Poisson interval (chi-square
  quantiles); with k = 0 the upper bound is -ln(alpha) / T (3.0 / T at 95 %).
* Tail of the healthy block maxima: peaks over a high threshold u fitted with an exponential
  excess (the generalised Pareto law with shape 0, maximum likelihood: scale = mean excess).
  The block maxima of a filtered, Gaussian-like residual lie in the Gumbel domain, whose
  excesses are exponential; the generalised Pareto shape is estimated too and reported, and a
  negative shape (a bounded tail) means the exponential extrapolation is on the safe side.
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
    """Exponential-excess fit of block maxima: P(M > x) = p_u exp(-(x - u) / scale), x >= u."""

    u: float              # threshold (N)
    scale: float          # exponential scale (N)
    p_u: float            # fraction of blocks above u
    n_blocks: int
    n_excess: int
    gpd_shape: float      # generalised Pareto shape of the same excesses (0 = exponential)
    blocks_per_hour: float

    def exceed_prob(self, x: np.ndarray | float, empirical: np.ndarray) -> np.ndarray:
        """P(block max > x): empirical below u, the fitted tail above."""
        x = np.asarray(x, dtype=float)
        emp = np.array([np.mean(empirical > xi) for xi in np.atleast_1d(x)]).reshape(x.shape)
        tail = self.p_u * np.exp(-(x - self.u) / self.scale) if self.scale > 0 else 0.0 * x
        return np.where(x >= self.u, tail, emp)

    def rate_per_hour(self, x, empirical: np.ndarray) -> np.ndarray:
        return self.blocks_per_hour * self.exceed_prob(x, empirical)

    def threshold_for_rate(self, rate_per_hour: float) -> float:
        """The x whose predicted rate is rate_per_hour (on the fitted tail: x >= u)."""
        p = rate_per_hour / self.blocks_per_hour
        if p >= self.p_u or self.scale <= 0:
            return self.u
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
    scale = float(np.mean(exc))
    try:
        shape = float(sps.genpareto.fit(exc, floc=0.0)[0]) if len(exc) >= 5 else math.nan
    except Exception:  # noqa: BLE001 - the shape is informative only
        shape = math.nan
    return TailFit(u, scale, len(exc) / n, n, len(exc), shape, n / hours)
