"""Control allocation of paper eq. 46, solved by OSQP.

    min_U (v - B U)' Q (v - B U) + b |U|^2    s.t.  u_lo <= U <= u_hi

B (eq. 6) maps the four control signals to the generalised acceleration [ax, ay, yaw accel]
they produce: B = diag(1/M, 1/M, 1/Iz) * Bx * diag(k) / R_eff with Bx the longitudinal-force
geometry of eq. 3 (fourwia_model.kinematics.effectiveness_rows).

The QP is solved in normalised units: every axis is expressed as a wheel-force equivalent
(ax*M, ay*M, yaw_acc*Iz/l_s) divided by k0/R_eff, so B's entries are O(1) and the weights q and
b are dimensionless.

Solver: OSQP (ADMM), set up once (dense upper-triangular 4x4 pattern for P, identity A); each
cycle only P's values, q and the bounds are updated and the solver is warm started. Its
tolerances (config alloc.osqp.*) put u within 1e-4 of the exact optimum; the exact active-set
solver fourwia_eval.active_set is the test oracle that checks it (src/fourwia_eval/test).
Polish stays off: it prints to stdout on every solve.

Beyond the paper:
  * attainable-set check (as PX4's control allocator does): per axis, the range B U can reach
    inside the box; the demand is clipped to it before solving.
  * priority: yaw > longitudinal > lateral. An axis whose effectiveness row fell below reach_tol of
    its fault-free value is given up (weight 0). In priority order, a row with less than
    coupling_tol of its norm left after projection on the higher-priority rows (e.g. ax and yaw
    when both wheels of one side are lost) is down-weighted by priority_downweight, so the
    higher-priority axis is served first. b > 0 keeps P positive definite whatever B is.
  * fallback: any OSQP status other than solved / solved-inaccurate, an OSQP error, or a
    non-finite solution, gives the previous valid command clipped to the current bounds (or,
    before any valid command, the longitudinal demand split equally over the wheels and
    clipped), reported in AllocationResult.fallback.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import time

import numpy as np
import osqp
from scipy import sparse

from fourwia_model.kinematics import effectiveness_rows

from .config import ControllerConfig

# dense upper triangle of a 4x4 matrix in CSC order (column by column)
_TRIU_ROWS = np.array([0, 0, 1, 0, 1, 2, 0, 1, 2, 3])
_TRIU_COLS = np.array([0, 1, 1, 2, 2, 2, 3, 3, 3, 3])
_TRIU_INDPTR = np.array([0, 1, 3, 6, 10])
_TRIU_PAIRS = tuple(zip(_TRIU_ROWS.tolist(), _TRIU_COLS.tolist()))

AXES = ('longitudinal', 'lateral', 'yaw')
PRIORITY = (2, 0, 1)  # yaw first, then longitudinal, lateral given up first

# OSQP status values (osqp.constant): 1 solved, 2 solved inaccurate; the rest are failures
_OSQP_OK = (1, 2)
_STATUS_NAMES = {1: 'solved', 2: 'solved inaccurate', -2: 'maximum iterations reached',
                 -3: 'primal infeasible', 3: 'primal infeasible inaccurate',
                 -4: 'dual infeasible', 4: 'dual infeasible inaccurate', -6: 'time limit reached',
                 -7: 'problem non convex', -10: 'unsolved', -5: 'interrupted'}


def _ext_solver(solver):
    """The OSQP extension object behind the Python wrapper, or None (then the wrapper is used)."""
    core = getattr(solver, '_solver', None)
    needed = ('update_data_vec', 'update_data_mat', 'solve', 'info', 'solution')
    return core if core is not None and all(hasattr(core, n) for n in needed) else None


def upper_triangle(h: np.ndarray) -> np.ndarray:
    """The 10 upper-triangle values of a 4x4 matrix in BoxQPSolver's (CSC, column) order."""
    return np.asarray(h, dtype=float)[_TRIU_ROWS, _TRIU_COLS]


class BoxQPSolver:
    """OSQP for the 4-variable box QP  min 0.5 x'Px + q'x  s.t.  lo <= x <= hi.

    Set up once (dense upper-triangular pattern of P, A = identity) and updated each call: only
    P's values, q and the bounds change, and OSQP warm-starts from the previous solution.

    :param config: ControllerConfig (alloc_osqp_eps_abs, _eps_rel, _max_iter, _rho,
        _adaptive_rho_interval, _check_termination)
    :param setup_once: False sets up a new solver on every call, cold (benchmark only)
    """

    def __init__(self, config: ControllerConfig, setup_once: bool = True) -> None:
        self.setup_once = bool(setup_once)
        self.settings = dict(
            verbose=False, polishing=False, warm_starting=True,
            eps_abs=config.alloc_osqp_eps_abs, eps_rel=config.alloc_osqp_eps_rel,
            max_iter=int(config.alloc_osqp_max_iter), rho=config.alloc_osqp_rho,
            adaptive_rho=True, adaptive_rho_interval=int(config.alloc_osqp_adaptive_rho_interval),
            check_termination=int(config.alloc_osqp_check_termination),
        )
        self._a_mat = sparse.identity(4, format='csc')
        self._solver = None
        self._core = None
        if self.setup_once:
            # positive definite, every upper-triangle entry non-zero so the pattern is kept
            dense = np.eye(4) + 0.1 * np.ones((4, 4))
            p_init = sparse.csc_matrix((dense[_TRIU_ROWS, _TRIU_COLS], _TRIU_ROWS.copy(),
                                        _TRIU_INDPTR.copy()), shape=(4, 4))
            self._solver = self._new_solver(p_init, np.zeros(4), np.zeros(4), np.ones(4))
            self._core = _ext_solver(self._solver)

    def _new_solver(self, p_mat, q_vec, lo, hi):
        solver = osqp.OSQP()
        solver.setup(p_mat, q_vec, self._a_mat, lo, hi, **self.settings)
        return solver

    def solve(self, px: np.ndarray, lin: np.ndarray, lo: np.ndarray, hi: np.ndarray):
        """(status value, iterations, x), or the reason string if OSQP raised.

        :param px: P's upper triangle (upper_triangle order), 10 values
        :param lin: q, 4 values
        :param lo: lower bounds, 4 values
        :param hi: upper bounds, 4 values (>= lo)
        """
        if self.setup_once:
            solver = self._solver
            core = self._core
        else:
            p_mat = sparse.csc_matrix((px, _TRIU_ROWS, _TRIU_INDPTR), shape=(4, 4))
            solver = self._new_solver(p_mat, lin, lo, hi)
            core = _ext_solver(solver)
        try:
            if core is not None:
                # direct calls into the OSQP extension: the Python wrapper's update()/solve()
                # bookkeeping costs ~50 us per cycle, the C solve itself a few us
                if self.setup_once:
                    core.update_data_mat(P_x=px, P_i=None, A_x=None, A_i=None)
                    core.update_data_vec(q=lin, l=lo, u=hi)
                core.solve()
                info = core.info
                return info.status_val, int(info.iter), np.array(core.solution.x)
            if self.setup_once:
                solver.update(Px=px, q=lin, l=lo, u=hi)
            res = solver.solve(raise_error=False)
            return res.info.status_val, int(res.info.iter), res.x
        except Exception as exc:  # noqa: BLE001  (any solver error -> defined fallback)
            return f'osqp raised {exc!r}'


@dataclass
class AllocationResult:
    """Outcome of one allocation.

    :ivar u: control signals fl, fr, rl, rr (within the bounds)
    :ivar achieved: B u, [m/s^2, m/s^2, rad/s^2]
    :ivar v_used: demand after the attainable-set clip, same units
    :ivar residual: |v - B u| (plain 2-norm of the physical units)
    :ivar residual_weighted: |Q^(1/2) (v - B u)| in the normalised units
    :ivar weights: axis weights actually used [ax, ay, yaw]
    :ivar iterations: OSQP iterations (0 if no solve)
    :ivar solve_time_s: wall time of the whole allocation, s
    :ivar status: 'solved', OSQP's 'solved inaccurate', or 'fallback'
    :ivar fallback: None, or the reason the fallback command was used
    """

    u: np.ndarray
    achieved: np.ndarray
    v_used: np.ndarray
    residual: float
    residual_weighted: float
    weights: np.ndarray
    iterations: int
    solve_time_s: float
    status: str
    fallback: str | None


class ControlAllocator:
    """Weighted least-squares allocation (eq. 46) with box bounds (see the module doc).

    :param params: nominal VehicleParams (mass_kg, i_z_kgm2, r_eff_m, l_s_m, l_f_m, k0)
    :param config: ControllerConfig (alloc_q, alloc_b, alloc_osqp_*, priority settings)
    :param setup_once: True (default) sets OSQP up once, then updates and warm-starts it; False
        sets up a new OSQP solver on every call (for the benchmark only)
    :ivar qp: the BoxQPSolver (OSQP) that solves each cycle's QP
    """

    def __init__(self, params, config: ControllerConfig, setup_once: bool = True) -> None:
        self.cfg = config
        self.params = params
        self.mass_kg = float(params.mass_kg)
        self.i_z_kgm2 = float(params.i_z_kgm2)
        self.r_eff_m = float(params.r_eff_m)
        self.l_s_m = float(params.l_s_m)
        self.k0 = float(params.k0)
        for name, val in (('mass_kg', self.mass_kg), ('i_z_kgm2', self.i_z_kgm2),
                          ('r_eff_m', self.r_eff_m), ('l_s_m', self.l_s_m), ('k0', self.k0)):
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(f'params.{name} must be > 0, got {val!r}')
        # physical axis -> normalised axis: multiply by s / g0
        self.g0 = self.k0 / self.r_eff_m
        self.axis_scale = np.array([self.mass_kg, self.mass_kg, self.i_z_kgm2 / self.l_s_m])
        self._to_norm = self.axis_scale / self.g0
        self._tn_col = self._to_norm[:, None].copy()
        self._tn_list = tuple(float(x) for x in self._to_norm)
        self._eff_scale = (np.array([1.0 / self.mass_kg, 1.0 / self.mass_kg, 1.0 / self.i_z_kgm2])
                           / self.r_eff_m)[:, None]
        self.q = np.asarray(config.alloc_q, dtype=float)
        self.b = float(config.alloc_b)
        self.qp = BoxQPSolver(config, setup_once)
        self._u_prev: np.ndarray | None = None

    # ------------------------------------------------------------------ matrices
    def effectiveness_matrix(self, delta_rad: float, gains: np.ndarray) -> np.ndarray:
        """B of eq. 6 (3x4): [ax, ay, yaw accel] per unit control signal of each wheel.

        :param delta_rad: front road-wheel angle, rad (+ left)
        :param gains: control gains k_i used (N m per unit), fl, fr, rl, rr
        """
        geom = np.array(effectiveness_rows(self.params, math.cos(delta_rad),
                                           math.sin(delta_rad)))   # eq. 3, B_x
        return geom * self._eff_scale * np.asarray(gains, dtype=float)  # eq. 6

    # ------------------------------------------------------------------ weights
    def priority_weights(self, b_mat: np.ndarray, b_nominal: np.ndarray) -> np.ndarray:
        """axis_weights of the physical-unit effectiveness matrices (with gains in use, nominal).

        :param b_mat: effectiveness (3x4) with the gains in use, as effectiveness_matrix gives
        :param b_nominal: effectiveness with nominal gains, same steering
        """
        return self.axis_weights(self._tn_col * b_mat, self._tn_col * b_nominal)

    def axis_weights(self, bn: np.ndarray, bn_nominal: np.ndarray) -> np.ndarray:
        """Axis weights after the reachability and priority checks (normalised B rows).

        :param bn: normalised effectiveness (3x4) with the gains in use
        :param bn_nominal: normalised effectiveness with nominal gains, same steering
        """
        w = self.q.copy()
        tol_reach = self.cfg.alloc_reach_tol
        tol_coup = self.cfg.alloc_coupling_tol
        basis: list[np.ndarray] = []
        for j in PRIORITY:
            row = bn[j]
            n_row = math.sqrt(float(row @ row))
            n_nom = math.sqrt(float(bn_nominal[j] @ bn_nominal[j]))
            if n_nom < 1e-9:
                continue  # the axis has no authority even when healthy (e.g. ay at zero steer)
            if n_row < tol_reach * n_nom:
                w[j] = 0.0  # given up: the faults took this axis away
                continue
            rest = row.copy()
            for e in basis:
                rest -= (rest @ e) * e
            n_rest = math.sqrt(float(rest @ rest))
            if n_rest < tol_coup * n_row:
                w[j] *= self.cfg.alloc_priority_downweight
            else:
                basis.append(rest / n_rest)
        return w

    # ------------------------------------------------------------------ solve
    def allocate(self, v: np.ndarray, b_mat: np.ndarray, u_lo: np.ndarray, u_hi: np.ndarray,
                 b_nominal: np.ndarray | None = None,
                 weights: np.ndarray | None = None) -> AllocationResult:
        """Solve eq. 46 for the control signals.

        :param v: virtual control [ax (m/s^2), ay (m/s^2), yaw accel (rad/s^2)]
        :param b_mat: effectiveness matrix (3x4) with the gains in use
        :param u_lo: lower bounds (4), control-signal units
        :param u_hi: upper bounds (4); raised to u_lo where below it
        :param b_nominal: effectiveness with nominal gains, same steering, for the reachability
            and priority checks; None means b_mat is nominal (checks skipped: nothing degraded)
        :param weights: axis weights to use instead of computing them (a caller's cache of
            axis_weights); overrides b_nominal
        """
        t0 = time.perf_counter()
        u_lo = np.asarray(u_lo, dtype=float)
        u_hi = np.maximum(np.asarray(u_hi, dtype=float), u_lo)
        v = np.asarray(v, dtype=float)
        # one dot product propagates any NaN/inf of the inputs
        chk = np.concatenate((v, b_mat.ravel(), u_lo, u_hi))
        if not math.isfinite(float(chk @ chk)):
            return self._fallback(v, b_mat, u_lo, u_hi, 'non-finite allocation input', t0)
        tn = self._to_norm
        if weights is not None:
            w = weights
        elif b_nominal is None:
            w = self.q
        else:
            w = self.priority_weights(b_mat, b_nominal)
        # 3x4 and 4x4 algebra in plain floats: a numpy call costs ~1 us, these are ~100 flops
        t0n, t1n, t2n = self._tn_list
        r0, r1, r2 = b_mat.tolist()
        r0 = [t0n * x for x in r0]
        r1 = [t1n * x for x in r1]
        r2 = [t2n * x for x in r2]
        vl = v.tolist()
        vn = [t0n * vl[0], t1n * vl[1], t2n * vl[2]]
        if self.cfg.alloc_clip_to_attainable:
            lo_l = u_lo.tolist()
            hi_l = u_hi.tolist()
            for j, row in enumerate((r0, r1, r2)):
                a_min = a_max = 0.0
                for i in range(4):
                    p_lo = row[i] * lo_l[i]
                    p_hi = row[i] * hi_l[i]
                    if p_lo < p_hi:
                        a_min += p_lo
                        a_max += p_hi
                    else:
                        a_min += p_hi
                        a_max += p_lo
                vj = vn[j]
                vn[j] = a_min if vj < a_min else (a_max if vj > a_max else vj)
        w0, w1, w2 = float(w[0]), float(w[1]), float(w[2])
        g0 = [w0 * x for x in r0]
        g1 = [w1 * x for x in r1]
        g2 = [w2 * x for x in r2]
        bb = self.b
        lin_l = [-(g0[i] * vn[0] + g1[i] * vn[1] + g2[i] * vn[2]) for i in range(4)]
        px = np.array([g0[i] * r0[k] + g1[i] * r1[k] + g2[i] * r2[k]
                       + (bb if i == k else 0.0) for i, k in _TRIU_PAIRS])
        got = self.qp.solve(px, np.array(lin_l), u_lo, u_hi)
        if isinstance(got, str):
            return self._fallback(v, b_mat, u_lo, u_hi, got, t0)
        status, iters, x = got
        if status not in _OSQP_OK or x is None or not math.isfinite(float(x @ x)):
            name = _STATUS_NAMES.get(int(status), f'status {status}')
            return self._fallback(v, b_mat, u_lo, u_hi, f'osqp status {name!r}', t0,
                                  iterations=iters)
        u = np.minimum(np.maximum(x, u_lo), u_hi)
        self._u_prev = u
        vn = np.array(vn)
        achieved = b_mat @ u
        err_n = vn - tn * achieved
        dv = v - achieved
        return AllocationResult(
            u=u, achieved=achieved, v_used=vn / tn, residual=math.sqrt(float(dv @ dv)),
            residual_weighted=math.sqrt(float(err_n @ (w * err_n))), weights=w,
            iterations=iters, solve_time_s=time.perf_counter() - t0,
            status='solved' if status == 1 else 'solved inaccurate', fallback=None)

    def _fallback(self, v, b_mat, u_lo, u_hi, reason: str, t0: float,
                  iterations: int = 0) -> AllocationResult:
        """Defined command when the solver cannot be trusted (see module docstring)."""
        lo = np.where(np.isfinite(u_lo), u_lo, 0.0)
        hi = np.maximum(np.where(np.isfinite(u_hi), u_hi, lo), lo)
        if self._u_prev is not None:
            u = np.minimum(np.maximum(self._u_prev, lo), hi)
            how = 'previous command clipped'
        else:
            ax = float(v[0]) if np.isfinite(v[0]) else 0.0
            # equal split of the longitudinal demand with nominal gains
            u_each = ax * self.mass_kg * self.r_eff_m / (4.0 * self.k0)
            u = np.minimum(np.maximum(np.full(4, u_each), lo), hi)
            how = 'equal split of longitudinal demand'
        if not np.all(np.isfinite(u)):
            u = np.zeros(4)
            how = 'zero command'
        b_ok = np.where(np.isfinite(b_mat), b_mat, 0.0)
        achieved = b_ok @ u
        v_ok = np.where(np.isfinite(v), v, 0.0)
        err_n = self._to_norm * (v_ok - achieved)
        return AllocationResult(
            u=u, achieved=achieved, v_used=v_ok, residual=float(np.linalg.norm(v_ok - achieved)),
            residual_weighted=float(math.sqrt(float(err_n @ (self.q * err_n)))),
            weights=self.q.copy(), iterations=iterations,
            solve_time_s=time.perf_counter() - t0, status='fallback',
            fallback=f'{reason}: {how}')
