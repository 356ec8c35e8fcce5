"""What threshold fitting needs from a run's decision trace, in a few numbers per run.

The fault decision (fourwia_diagnosis.decision) raises a wheel's flag when its residual
``|r| = |(k_hat - k0) u|`` (after the common-slip rejection) exceeds ``2 R d0`` on ``n``
consecutive *excited* samples (non-excited samples hold the count), ``n = debounce_s / dt``.
Writing the residual as a force, ``d = |r| / (2 R) = decision_ratio * d0`` (N), the flag rises at
the first sample where the smallest ``d`` of the last ``n`` excited samples exceeds d0. So with
``m_n(t)`` = that running minimum (per wheel), a window of samples raises an alarm for every
``d0 < max m_n`` over it, whatever d0 the run itself used: one pass gives the answer for all d0.

Per run and debounce value this module gives

* *healthy blocks*: the healthy part of the run (all of it, or up to the fault onset) cut into
  blocks of :data:`BLOCK_S` of driving; per block the largest ``m_n`` of any wheel (0 if the
  diagnosis could not tell in it). The block maxima are what the false-alarm fit works on.
* *crossings* (fault runs): for each d0 of :data:`D0_GRID_N` the delay after onset at which the
  faulty wheel's ``m_n`` first exceeds d0, and when any other wheel's first does.

Approximations (said in the README): excitation is taken as the run had it at its own d0 (in
unknown friction the 'mu_bar converged' gate scales with d0); after the run's own first flag the
controller reconfigured, so later samples are those of the reconfigured run.
"""

from __future__ import annotations

import math

import numpy as np

BLOCK_S = 1.0
"""Healthy driving per block (s)."""
DEBOUNCE_GRID_S = (0.05, 0.1, 0.2, 0.4)
"""Debounce times the fit considers (s); 0.1 s is today's."""
D0_GRID_N = tuple(float(x) for x in [*range(2, 101), *range(105, 305, 5)])
"""d0 values (N) at which fault-run crossings are stored: 1 N steps to 100 N, then 5 N to
300 N (a total loss of 300 N m on a wheel is d = 300 / 2R = 455 N)."""


def running_min(t_s: np.ndarray, d_n: np.ndarray, excited: np.ndarray, n: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """Smallest d over each n consecutive excited samples of one wheel.

    :return: (times of the window ends, minima); empty when fewer than n excited samples
    """
    idx = np.flatnonzero(excited & np.isfinite(d_n))
    if len(idx) < n:
        return np.empty(0), np.empty(0)
    x = d_n[idx]
    mins = np.lib.stride_tricks.sliding_window_view(x, n).min(axis=1)
    return t_s[idx[n - 1:]], mins


def fit_statistics(t_s: np.ndarray, ratio: np.ndarray, excited: np.ndarray, d0_n: float,
                   dt_s: float, fault_wheel: int | None = None, onset_s: float | None = None,
                   debounces_s=DEBOUNCE_GRID_S) -> tuple[list[tuple], list[tuple]]:
    """Healthy block maxima and fault crossings of one run (see the module docstring).

    :param t_s: sample times (s), (N,)
    :param ratio: decision ratio |r| / (2 R d0) per wheel, (N, 4)
    :param excited: excited flags, (N, 4)
    :param d0_n: the d0 the ratio was computed with (N)
    :param dt_s: sample period (s)
    :param fault_wheel: index of the faulty wheel (None: healthy run)
    :param onset_s: fault onset (s)
    :return: (blocks [(debounce_s, block_start_s, block_len_s, peak_n)],
        crossings [(debounce_s, d0_n, delay_s or None, other_s or None)])
    """
    t_s = np.asarray(t_s, dtype=float)
    d = np.asarray(ratio, dtype=float) * float(d0_n)
    exc = np.asarray(excited, dtype=bool)
    t_end = float(t_s[-1]) + dt_s if len(t_s) else 0.0
    healthy_end = t_end if fault_wheel is None else min(float(onset_s), t_end)
    starts = np.arange(0.0, healthy_end - 1e-9, BLOCK_S) if healthy_end > 0 else np.empty(0)
    grid = np.asarray(D0_GRID_N)
    blocks: list[tuple] = []
    crossings: list[tuple] = []
    for deb in debounces_s:
        n = max(1, int(round(deb / dt_s)))
        per_wheel = [running_min(t_s, d[:, i], exc[:, i], n) for i in range(d.shape[1])]
        for b0 in starts:
            b1 = min(b0 + BLOCK_S, healthy_end)
            peak = 0.0
            for tw, mw in per_wheel:
                sel = (tw >= b0) & (tw < b1)
                if sel.any():
                    peak = max(peak, float(mw[sel].max()))
            blocks.append((deb, float(b0), float(b1 - b0), peak))
        if fault_wheel is None:
            continue
        first = _first_crossing(*per_wheel[fault_wheel], onset_s, grid)
        others = np.full(len(grid), math.inf)
        for i, (tw, mw) in enumerate(per_wheel):
            if i != fault_wheel:
                others = np.minimum(others, _first_crossing(tw, mw, onset_s, grid))
        for j, d0 in enumerate(grid):
            if math.isfinite(first[j]) or math.isfinite(others[j]):
                crossings.append((deb, float(d0),
                                  float(first[j] - onset_s) if math.isfinite(first[j]) else None,
                                  float(others[j] - onset_s) if math.isfinite(others[j])
                                  else None))
    return blocks, crossings


def _first_crossing(tw: np.ndarray, mw: np.ndarray, onset_s: float, grid: np.ndarray
                    ) -> np.ndarray:
    """Per d0 of grid: the first window end at or after onset whose minimum exceeds d0
    (inf if none)."""
    sel = tw >= onset_s
    if not sel.any():
        return np.full(len(grid), math.inf)
    t, m = tw[sel], np.maximum.accumulate(mw[sel])
    # first index with running max > d0: searchsorted on the non-decreasing running max
    j = np.searchsorted(m, grid, side='right')
    out = np.full(len(grid), math.inf)
    ok = j < len(m)
    out[ok] = t[j[ok]]
    return out
