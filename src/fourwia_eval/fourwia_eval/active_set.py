"""Exact solver for the small box-constrained allocation QP (paper eq. 46), in plain Python floats.

The allocation of eq. 46,

    J(U) = (v - B U)' Q (v - B U) + b |U|^2,    u_lo <= U <= u_hi,

expands to J = 0.5 U' H U + f' U + v' Q v with

    H = 2 (B' Q B + b I),    f = -2 B' Q v                                   (eq. 46 expanded)

so it is the box-constrained QP  min 0.5 u' H u + f' u  s.t.  lo <= u <= hi. With b > 0, H is
positive definite whatever B is (a dead wheel's zero column included), so the minimiser is
unique. ``wls_problem`` builds H and f from B, the diagonal of Q, b and v; any positive multiple
of (H, f) has the same minimiser (fourwia_ftc.allocation hands OSQP the halves, in normalised
units).

Method: primal active-set, as QCAT's ``wls_alloc`` (Harkegard) and Paparazzi's ``wls`` do it,
specialised to simple bounds. A working set W fixes some variables at a bound; each iteration
solves the equality-constrained problem on the free variables (Cholesky of H_FF, at most 4x4) and

* if the free solution leaves the box: step to the first bound it crosses and add that bound to W;
* else: the multiplier of each fixed variable is its gradient component (+ at a lower bound,
  - at an upper bound); if all are >= 0 the point satisfies the KKT conditions and is the
  optimum, otherwise the bound with the most negative multiplier leaves W.

Each step lowers J (H positive definite), so no working set repeats and the method ends in
finitely many iterations; warm-started from the previous cycle's working set (``ActiveSetSolver``),
a control cycle typically needs one solve and one multiplier check. A variable whose bounds are
equal (zero-width box) is fixed and never freed. If the iteration limit were ever reached (only
possible through rounding in degenerate cases) the answer comes from ``solve_box_qp_enumerate``,
which tries all 3^n patterns (free, at lower, at upper) and returns the one meeting the KKT
conditions: exact too, but up to 81 solves for n = 4.

Why plain floats: for n = 4 a numpy call costs ~1 us of overhead each; the whole solve here
needs a few dozen float operations (scripts/bench.py measures both).
"""

from __future__ import annotations

from dataclasses import dataclass
import itertools
import math
from operator import mul
from typing import Sequence

import numpy as np

FREE = 0
AT_LOWER = -1
AT_UPPER = 1

_FEAS_TOL = 1e-12    # relative: a free solution this close to a bound counts as inside
_DUAL_TOL = 1e-12    # relative: a multiplier above -tol * scale counts as >= 0
_INF = math.inf


@dataclass
class BoxQPResult:
    """Solution of min 0.5 u'Hu + f'u, lo <= u <= hi.

    :ivar u: minimiser (within the bounds exactly)
    :ivar active: per variable -1 at its lower bound, +1 at its upper, 0 free (warm start)
    :ivar iterations: linear solves used
    :ivar method: 'active-set' or 'enumeration'
    """

    u: np.ndarray
    active: tuple
    iterations: int
    method: str


def _inputs(h, f, lo, hi) -> tuple[list, list, list, list]:
    """Plain-float copies of the inputs, validated."""
    f = f.tolist() if isinstance(f, np.ndarray) else [float(x) for x in f]
    n = len(f)
    if isinstance(h, np.ndarray) and h.shape == (n, n):
        h = h.tolist()
    else:
        h = [[float(x) for x in r] for r in h]
        if len(h) != n or any(len(r) != n for r in h):
            raise ValueError(f'H must be {n} x {n}, got {np.shape(h)}')
    lo = lo.tolist() if isinstance(lo, np.ndarray) else [float(x) for x in lo]
    hi = hi.tolist() if isinstance(hi, np.ndarray) else [float(x) for x in hi]
    if len(lo) != n or len(hi) != n:
        raise ValueError(f'lo and hi must have {n} entries, got {len(lo)} and {len(hi)}')
    if not math.isfinite(sum(f) + sum(map(sum, h))):
        raise ValueError('H and f must be finite')
    for a, b in zip(lo, hi):
        if not a <= b or a == _INF or b == -_INF:
            raise ValueError(f'invalid bounds: lo {lo}, hi {hi}')
    return h, f, lo, hi


def _chol_solve(a: list, idx: list, r: list) -> list:
    """Solve A[idx, idx] x = r for symmetric positive definite A (plain floats).

    LDL' factorisation, written out for 1 to 4 unknowns (the allocation's sizes), a loop
    Cholesky beyond.

    :raises ValueError: if the sub-matrix is not positive definite
    """
    k = len(idx)
    if k == 4:
        i0, i1, i2, i3 = idx
        a0, a1, a2, a3 = a[i0], a[i1], a[i2], a[i3]
        d0 = a0[i0]
        if not d0 > 0.0:
            raise ValueError('H is not positive definite')
        e10, e20, e30 = a1[i0], a2[i0], a3[i0]
        l10, l20, l30 = e10 / d0, e20 / d0, e30 / d0
        d1 = a1[i1] - l10 * e10
        if not d1 > 0.0:
            raise ValueError('H is not positive definite')
        e21 = a2[i1] - l20 * e10
        e31 = a3[i1] - l30 * e10
        l21, l31 = e21 / d1, e31 / d1
        d2 = a2[i2] - l20 * e20 - l21 * e21
        if not d2 > 0.0:
            raise ValueError('H is not positive definite')
        e32 = a3[i2] - l30 * e20 - l31 * e21
        l32 = e32 / d2
        d3 = a3[i3] - l30 * e30 - l31 * e31 - l32 * e32
        if not d3 > 0.0:
            raise ValueError('H is not positive definite')
        y0 = r[0]
        y1 = r[1] - l10 * y0
        y2 = r[2] - l20 * y0 - l21 * y1
        x3 = (r[3] - l30 * y0 - l31 * y1 - l32 * y2) / d3
        x2 = y2 / d2 - l32 * x3
        x1 = y1 / d1 - l21 * x2 - l31 * x3
        return [y0 / d0 - l10 * x1 - l20 * x2 - l30 * x3, x1, x2, x3]
    if k == 3:
        i0, i1, i2 = idx
        a0, a1, a2 = a[i0], a[i1], a[i2]
        d0 = a0[i0]
        if not d0 > 0.0:
            raise ValueError('H is not positive definite')
        e10, e20 = a1[i0], a2[i0]
        l10, l20 = e10 / d0, e20 / d0
        d1 = a1[i1] - l10 * e10
        if not d1 > 0.0:
            raise ValueError('H is not positive definite')
        e21 = a2[i1] - l20 * e10
        l21 = e21 / d1
        d2 = a2[i2] - l20 * e20 - l21 * e21
        if not d2 > 0.0:
            raise ValueError('H is not positive definite')
        y0 = r[0]
        y1 = r[1] - l10 * y0
        x2 = (r[2] - l20 * y0 - l21 * y1) / d2
        x1 = y1 / d1 - l21 * x2
        return [y0 / d0 - l10 * x1 - l20 * x2, x1, x2]
    if k == 2:
        i0, i1 = idx
        d0 = a[i0][i0]
        if not d0 > 0.0:
            raise ValueError('H is not positive definite')
        e10 = a[i1][i0]
        l10 = e10 / d0
        d1 = a[i1][i1] - l10 * e10
        if not d1 > 0.0:
            raise ValueError('H is not positive definite')
        x1 = (r[1] - l10 * r[0]) / d1
        return [r[0] / d0 - l10 * x1, x1]
    if k == 1:
        d0 = a[idx[0]][idx[0]]
        if not d0 > 0.0:
            raise ValueError('H is not positive definite')
        return [r[0] / d0]
    lower: list[list[float]] = []
    for i in range(k):
        ai = a[idx[i]]
        li: list[float] = []
        for j in range(i):
            lj = lower[j]
            s = ai[idx[j]]
            for m in range(j):
                s -= li[m] * lj[m]
            li.append(s / lj[j])
        s = ai[idx[i]]
        for m in range(i):
            s -= li[m] * li[m]
        if not s > 0.0:
            raise ValueError('H is not positive definite')
        li.append(math.sqrt(s))
        lower.append(li)
    y = [0.0] * k
    for i in range(k):
        li = lower[i]
        s = r[i]
        for m in range(i):
            s -= li[m] * y[m]
        y[i] = s / li[i]
    x = [0.0] * k
    for i in range(k - 1, -1, -1):
        s = y[i]
        for m in range(i + 1, k):
            s -= lower[m][i] * x[m]
        x[i] = s / lower[i][i]
    return x


def _free_solution(h: list, f: list, u: list, free: list, fixed: list) -> list:
    """Minimiser over the free variables with the others held at u (the EQP of the working set)."""
    rhs = []
    for i in free:
        row = h[i]
        s = -f[i]
        for j in fixed:
            s -= row[j] * u[j]
        rhs.append(s)
    return _chol_solve(h, free, rhs)


def solve_box_qp(h, f, lo, hi, active: Sequence[int] | None = None,
                 max_iter: int = 50) -> BoxQPResult:
    """Exact minimiser of 0.5 u'Hu + f'u subject to lo <= u <= hi (primal active-set).

    :param h: symmetric positive definite n x n matrix (e.g. ``wls_problem``'s H)
    :param f: linear term, n entries
    :param lo: lower bounds, n entries (-inf allowed)
    :param hi: upper bounds, n entries (+inf allowed), hi >= lo; hi == lo fixes the variable
    :param active: working set to start from (-1 lower, +1 upper, 0 free), e.g. the previous
        result's ``active``; None starts from the unconstrained minimiser projected on the box
    :param max_iter: linear solves before falling back to ``solve_box_qp_enumerate``
    :return: BoxQPResult
    :raises ValueError: on non-finite H or f, NaN or crossed bounds, wrong sizes, H not
        positive definite
    """
    h, f, lo, hi = _inputs(h, f, lo, hi)
    return _solve(h, f, lo, hi, active, max_iter)


def solve_box_qp_floats(h: list, f: list, lo: list, hi: list,
                        active: Sequence[int] | None = None, max_iter: int = 50) -> BoxQPResult:
    """solve_box_qp for callers that already hold checked plain floats (the controller's cycle).

    No copies and no checks beyond solve_box_qp's rounding guards: H must be a symmetric
    positive definite list of lists, f, lo and hi lists of floats with lo <= hi, all finite
    (fourwia_ftc.allocation checks its inputs once per cycle before building them).

    :raises ValueError: H not positive definite (seen in the factorisation)
    """
    return _solve(h, f, lo, hi, active, max_iter)


def solve_wls(b_mat, w, b_reg: float, v, lo, hi, active: Sequence[int] | None = None,
              max_iter: int = 50) -> BoxQPResult:
    """Eq. 46 directly: min (v - B u)' W (v - B u) + b |u|^2, lo <= u <= hi.

    Builds the halves of ``wls_problem``'s H and f in plain floats (B' W B + b I and -B' W v,
    same minimiser) and solves them with ``solve_box_qp``'s method. A convenience: building H
    and f with numpy and calling solve_box_qp measured slightly faster (scripts/bench.py).

    :param b_mat: effectiveness matrix B, m x n (rows = axes)
    :param w: axis weights, diagonal of W (m entries, >= 0)
    :param b_reg: the positive constant b of eq. 46
    :param v: virtual control (m entries)
    :param lo: lower bounds (n)
    :param hi: upper bounds (n)
    :param active: warm start, as solve_box_qp
    :param max_iter: as solve_box_qp
    :raises ValueError: on non-finite or mis-sized input, b <= 0, a negative weight, bad bounds
    """
    rows = b_mat.tolist() if isinstance(b_mat, np.ndarray) else [[float(x) for x in r]
                                                                  for r in b_mat]
    w = w.tolist() if isinstance(w, np.ndarray) else [float(x) for x in w]
    v = v.tolist() if isinstance(v, np.ndarray) else [float(x) for x in v]
    m = len(rows)
    n = len(rows[0]) if m else 0
    if m == 0 or any(len(r) != n for r in rows) or len(w) != m or len(v) != m:
        raise ValueError(f'B must be m x n with w and v m long; got B {np.shape(b_mat)}, '
                         f'w {len(w)}, v {len(v)}')
    if not (math.isfinite(sum(map(sum, rows)) + sum(w) + sum(v) + b_reg) and b_reg > 0.0
            and min(w) >= 0.0):
        raise ValueError('B, w, v must be finite, w >= 0 and b > 0')
    cols = list(zip(*rows))                                       # columns of B
    wcols = list(zip(*[[wk * x for x in r] for wk, r in zip(w, rows)]))  # columns of W B
    h = [[0.0] * n for _ in range(n)]
    for i in range(n):
        ci = cols[i]
        hi_row = h[i]
        for j in range(i):
            hi_row[j] = h[j][i] = sum(map(mul, ci, wcols[j]))     # eq. 46: B' W B
        hi_row[i] = sum(map(mul, ci, wcols[i])) + b_reg           # eq. 46: + b I
    f = [-sum(map(mul, v, wc)) for wc in wcols]                   # eq. 46: -B' W v
    lo = lo.tolist() if isinstance(lo, np.ndarray) else [float(x) for x in lo]
    hi = hi.tolist() if isinstance(hi, np.ndarray) else [float(x) for x in hi]
    if len(lo) != n or len(hi) != n:
        raise ValueError(f'lo and hi must have {n} entries, got {len(lo)} and {len(hi)}')
    for a, b in zip(lo, hi):
        if not a <= b or a == _INF or b == -_INF:
            raise ValueError(f'invalid bounds: lo {lo}, hi {hi}')
    return _solve(h, f, lo, hi, active, max_iter)


def _solve(h: list, f: list, lo: list, hi: list, active: Sequence[int] | None,
           max_iter: int) -> BoxQPResult:
    """solve_box_qp on validated plain-float input."""
    n = len(f)
    rng = range(n)
    pinned = [lo[i] == hi[i] for i in rng]
    state = [FREE] * n
    u = [0.0] * n
    iters = 0
    started = True      # the free variables of u hold a feasible point
    if active is None:
        # cold start: unconstrained minimiser, projected on the box; clipped variables start fixed
        free = []
        for i in rng:
            if pinned[i]:
                state[i], u[i] = AT_LOWER, lo[i]
            else:
                free.append(i)
        if free:
            x = _free_solution(h, f, u, free, [i for i in rng if pinned[i]])
            iters += 1
            for i, xi in zip(free, x):
                if xi <= lo[i]:
                    state[i], u[i] = AT_LOWER, lo[i]
                elif xi >= hi[i]:
                    state[i], u[i] = AT_UPPER, hi[i]
                else:
                    u[i] = xi
    else:
        if len(active) != n:
            raise ValueError(f'active must have {n} entries, got {len(active)}')
        for i in rng:
            a = active[i]
            if pinned[i] or a == AT_LOWER and lo[i] > -_INF:
                state[i], u[i] = AT_LOWER, lo[i]
            elif a == AT_UPPER and hi[i] < _INF:
                state[i], u[i] = AT_UPPER, hi[i]
            else:
                started = False  # a feasible start is only needed if the first step is blocked
    while iters < max_iter:
        free = [i for i in rng if state[i] == FREE]
        if free:
            x = _free_solution(h, f, u, free, [i for i in rng if state[i] != FREE])
            iters += 1
            # largest step along x - u that stays in the box
            alpha, block, side = 1.0, -1, FREE
            for i, xi in zip(free, x):
                if xi < lo[i]:
                    lo_i = lo[i]
                    if xi < lo_i - _FEAS_TOL * (1.0 + abs(lo_i)):
                        if not started:
                            _start(u, free, lo, hi)
                            started = True
                        a = (lo_i - u[i]) / (xi - u[i])
                        if a < alpha:
                            alpha, block, side = a, i, AT_LOWER
                elif xi > hi[i]:
                    hi_i = hi[i]
                    if xi > hi_i + _FEAS_TOL * (1.0 + abs(hi_i)):
                        if not started:
                            _start(u, free, lo, hi)
                            started = True
                        a = (hi_i - u[i]) / (xi - u[i])
                        if a < alpha:
                            alpha, block, side = a, i, AT_UPPER
            if block >= 0:
                alpha = max(alpha, 0.0)
                for i, xi in zip(free, x):
                    ui = u[i] + alpha * (xi - u[i])
                    u[i] = min(max(ui, lo[i]), hi[i])
                state[block] = side
                u[block] = lo[block] if side == AT_LOWER else hi[block]
                continue
            for i, xi in zip(free, x):
                u[i] = lo[i] if xi < lo[i] else (hi[i] if xi > hi[i] else xi)
            started = True
        # KKT: multiplier of a fixed variable = its gradient component, signed by the bound
        worst, worst_i = 0.0, -1
        for i in rng:
            si = state[i]
            if si == FREE or pinned[i]:
                continue
            g = f[i] + sum(map(mul, h[i], u))
            lam = g if si == AT_LOWER else -g
            if lam < worst:
                worst, worst_i = lam, i
        if worst_i >= 0:
            # rounding: a multiplier within tol * (|f| + |H| |u|) of 0 counts as 0 (|H_ij| is at
            # most the largest diagonal entry for H > 0)
            scale = 1.0 + max(map(abs, f)) + max([h[i][i] for i in rng]) * max(map(abs, u))
            if worst >= -_DUAL_TOL * scale:
                worst_i = -1
        if worst_i < 0:
            return BoxQPResult(np.array(u), tuple(state), iters, 'active-set')
        state[worst_i] = FREE
    res = solve_box_qp_enumerate(h, f, lo, hi, first=state)
    res.iterations += iters
    return res


def _start(u: list, free: list, lo: list, hi: list) -> None:
    """A feasible value for each free variable: its box's middle, or the point nearest 0."""
    for i in free:
        mid = 0.5 * (lo[i] + hi[i]) if math.isfinite(lo[i] + hi[i]) else 0.0
        u[i] = min(max(mid, lo[i]), hi[i])


def kkt_violation(h, f, lo, hi, u) -> float:
    """Largest KKT residual of the box QP at u: 0 exactly at the minimiser.

    The natural residual max_i |u_i - clip(u_i - g_i, lo_i, hi_i)| with g = Hu + f (it is zero
    iff u is in the box and each g_i is explained by a bound: g_i = 0 strictly inside,
    g_i >= 0 at the lower bound, g_i <= 0 at the upper), plus the distance outside the box.
    The distance of u from the minimiser is at most (1 + lambda_max) / lambda_min times it.

    :param h: n x n matrix
    :param f: n entries
    :param lo: lower bounds
    :param hi: upper bounds
    :param u: candidate point
    """
    h = np.asarray(h, dtype=float)
    u = np.asarray(u, dtype=float)
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    g = h @ u + np.asarray(f, dtype=float)
    outside = np.maximum(lo - u, 0.0) + np.maximum(u - hi, 0.0)
    return float(np.max(np.abs(u - np.clip(u - g, lo, hi)) + outside))


def solve_box_qp_enumerate(h, f, lo, hi, first: Sequence[int] | None = None) -> BoxQPResult:
    """Exact minimiser by trying every pattern (free / at lower / at upper) of the variables.

    The unique pattern whose equality-constrained solution is inside the box with
    non-negative bound multipliers is the KKT point; if rounding makes every pattern miss by
    a hair, the least-violating one is returned. For cross-checks and the rare fallback.

    :param h: symmetric positive definite n x n matrix
    :param f: linear term
    :param lo: lower bounds
    :param hi: upper bounds
    :param first: pattern to try first (e.g. a warm start)
    """
    h, f, lo, hi = _inputs(h, f, lo, hi)
    n = len(f)
    patterns = itertools.product((FREE, AT_LOWER, AT_UPPER), repeat=n)
    if first is not None:
        patterns = itertools.chain([tuple(int(a) for a in first)], patterns)
    best, best_viol, tried = None, math.inf, 0
    for pat in patterns:
        state = list(pat)
        u = [0.0] * n
        ok = True
        for i in range(n):
            if lo[i] == hi[i]:
                state[i], u[i] = AT_LOWER, lo[i]
            elif state[i] == AT_LOWER:
                u[i] = lo[i]
            elif state[i] == AT_UPPER:
                u[i] = hi[i]
            if not math.isfinite(u[i]):
                ok = False
        if not ok:
            continue
        free = [i for i in range(n) if state[i] == FREE]
        if free:
            x = _free_solution(h, f, u, free, [i for i in range(n) if state[i] != FREE])
            tried += 1
            for i, xi in zip(free, x):
                u[i] = xi
        viol = 0.0
        for i in range(n):
            if lo[i] == hi[i]:
                continue
            if state[i] == FREE:
                viol = max(viol, lo[i] - u[i], u[i] - hi[i])
            else:
                g = f[i] + sum(h[i][j] * u[j] for j in range(n))
                viol = max(viol, -g if state[i] == AT_LOWER else g)
        if viol < best_viol:
            best, best_viol = (u, state), viol
        scale = 1.0 + max(map(abs, f)) + max(map(abs, u)) * max(h[i][i] for i in range(n))
        if viol <= _DUAL_TOL * scale:
            break
    u, state = best
    u = [min(max(u[i], lo[i]), hi[i]) for i in range(n)]
    return BoxQPResult(np.array(u), tuple(state), tried, 'enumeration')


def wls_problem(b_mat, q_diag, b_reg: float, v) -> tuple[np.ndarray, np.ndarray]:
    """H and f of eq. 46 written as 0.5 u'Hu + f'u: H = 2 (B'QB + b I), f = -2 B'Q v.

    :param b_mat: effectiveness matrix B (m x n)
    :param q_diag: diagonal of Q (m entries, >= 0)
    :param b_reg: the small positive constant b of eq. 46
    :param v: virtual control (m entries)
    :raises ValueError: if b_reg is not a positive finite number
    """
    if not (math.isfinite(b_reg) and b_reg > 0.0):
        raise ValueError(f'b must be > 0, got {b_reg!r}')
    b_mat = np.asarray(b_mat, dtype=float)
    qb = np.asarray(q_diag, dtype=float)[:, None] * b_mat
    h = 2.0 * (b_mat.T @ qb)                        # eq. 46: 2 B'QB
    h[np.diag_indices_from(h)] += 2.0 * b_reg       # eq. 46: + 2 b I
    f = -2.0 * (np.asarray(v, dtype=float) @ qb)    # eq. 46: -2 B'Q v
    return h, f


class ActiveSetSolver:
    """``solve_box_qp`` that warm-starts each call from the previous call's working set.

    :param max_iter: see solve_box_qp
    """

    def __init__(self, max_iter: int = 50) -> None:
        self.max_iter = max_iter
        self.active: tuple | None = None

    def reset(self) -> None:
        """Forget the warm start."""
        self.active = None

    def solve(self, h, f, lo, hi) -> BoxQPResult:
        """Solve min 0.5 u'Hu + f'u, lo <= u <= hi (see solve_box_qp).

        :param h: symmetric positive definite matrix
        :param f: linear term
        :param lo: lower bounds
        :param hi: upper bounds
        """
        active = self.active if self.active is not None and len(self.active) == len(f) else None
        res = solve_box_qp(h, f, lo, hi, active=active, max_iter=self.max_iter)
        self.active = res.active
        return res

    def solve_wls(self, b_mat, w, b_reg: float, v, lo, hi) -> BoxQPResult:
        """Solve eq. 46 directly (see solve_wls), warm-started.

        :param b_mat: effectiveness matrix B (m x n)
        :param w: axis weights (m)
        :param b_reg: b of eq. 46
        :param v: virtual control (m)
        :param lo: lower bounds
        :param hi: upper bounds
        """
        active = self.active if self.active is not None and len(self.active) == len(lo) \
            else None
        res = solve_wls(b_mat, w, b_reg, v, lo, hi, active=active, max_iter=self.max_iter)
        self.active = res.active
        return res


def random_case(rng: np.random.Generator) -> tuple:
    """One random feasible allocation QP (eq. 46) of the shape the controller builds, as
    (h, f, lo, hi) of wls_problem: the test and benchmark set of the solver cross-check.

    B: half the cases the effectiveness geometry of eq. 3/6 in the allocator's normalised units
    (steering up to 0.5 rad, per-wheel gain factor 0..1.5, one wheel dead in 1 case of 5), half
    a dense Gaussian 3x4; Q diagonal with zero weights sometimes (an axis given up); b from 1e-4
    to 1; boxes with random position and width, zero-width in 1 of 8 bounds.
    """
    if rng.random() < 0.5:
        d = rng.uniform(-0.5, 0.5)
        c, s = math.cos(d), math.sin(d)
        geom = np.array([[c, c, 1.0, 1.0], [s, s, 0.0, 0.0],
                         [0.8 * s - 0.7 * c, 0.8 * s + 0.7 * c, -0.7, 0.7]])
        b_mat = geom * rng.uniform(0.0, 1.5, 4)
    else:
        b_mat = rng.normal(size=(3, 4))
    if rng.random() < 0.2:
        b_mat[:, rng.integers(4)] = 0.0          # dead wheel
    q = rng.uniform(0.0, 5.0, 3) * (rng.random(3) > 0.15)
    if not q.any():
        q[0] = 1.0
    b_reg = 10.0 ** rng.uniform(-4.0, 0.0)
    v = rng.normal(size=3) * rng.choice([0.3, 1.0, 5.0])
    lo = rng.choice([0.0, -1.0, 0.3]) + rng.uniform(-0.5, 0.5, 4) * (rng.random(4) < 0.6)
    hi = lo + rng.uniform(0.0, 2.0, 4) * (rng.random(4) > 0.125)
    h, f = wls_problem(b_mat, q, b_reg, v)
    return h, f, lo, hi
