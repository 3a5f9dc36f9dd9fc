"""Common machinery of the horizontal and vertical MPC: keeps one OSQP instance
per horizon, pushes data-only updates, warm-starts from the shifted previous
plan, and verifies every result before it may become a command."""
from __future__ import annotations

import time

import numpy as np
from numba import njit

from control.qp.ipm import StageIPM
from control.qp.ipm_riccati import assign
from control.qp.osqp_solver import OSQPSolver, QPSolution, SolverSettings
from control.qp.problem import QPData, StageQP, _stage_view, _stagewise, stage_scales
from control.results import MPCResult, Status


@njit(cache=True)
def _recursion(As, W, x0):  # pragma: no cover - compiled
    N, nx = W.shape
    X = np.empty((N + 1, nx))
    assign(X[0], x0)
    for k in range(N):
        for i in range(nx):
            acc = W[k, i]
            for j in range(nx):
                acc += As[k, i, j] * X[k, j]
            X[k + 1, i] = acc
    return X


def rollout(As: np.ndarray, Bs: np.ndarray, c, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
    """States (N+1, nx) of x_{k+1} = A_k x_k + B_k u_k + c_k from x0 (As (N, nx, nx), Bs (N, nx, nu)).

    The recursion is compiled (numba): as N small numpy matvecs it was the
    largest Python cost of a controller sample (two rollouts per QP, 0.15 ms
    each at N = 100, benchmarks/mpc.py profile)."""
    N, nx = U.shape[0], As.shape[-1]
    w = np.einsum("kij,kj->ki", Bs, U)
    if c is not None:
        w += _stage_view(c, N, (nx,), "c")
    return _recursion(np.ascontiguousarray(As, dtype=float), np.ascontiguousarray(w), np.asarray(x0, float))


SLACK_COST_UNIT = 100.0
SLACK_MIN_FRACTION = 1e-2


class LinearMPC:
    """Stage-wise linear MPC on OSQP with verified outputs.

    u_tol: largest input-bound violation (absolute, input units) that is
    treated as solver round-off and clipped (OSQP's relative tolerance times
    the problem scale reaches a few 1e-3); anything larger is reported as
    BOUND_VIOLATION. x_tol: same for the hard state rows of the rolled-out plan.
    refine: on a violation, continue once from the iterate with tighter tolerances.
    x_scale (nx,), u_scale (nu,): typical magnitudes of states and inputs in their
    own units; when given, OSQP works on variables and rows scaled to O(1)
    (see OSQPSolver). Results are always in user units. Slacks are then counted
    in units whose l1 cost is SLACK_COST_UNIT: with the raw exact-penalty weight
    (1e4) as a cost coefficient, OSQP's relative dual tolerance (relative to
    max|q|) was 1e4 x eps, i.e. first inputs off by up to 1e-2 rad.
    """

    def __init__(self, N: int, nx: int, nu: int, G=None, soft=None, A_pattern=None, B_pattern=None,
                 settings: SolverSettings = SolverSettings(), slack_l1=1e3, slack_l2=1.0,
                 u_tol: float = 5e-3, x_tol: float = 1e-2, refine: bool = True, x_scale=None, u_scale=None):
        self.sq = StageQP(N, nx, nu, G, soft, A_pattern, B_pattern)
        self.lay = self.sq.lay
        self._scales = (None, None)
        if x_scale is not None or u_scale is not None:
            xs = np.ones(nx) if x_scale is None else np.asarray(x_scale, float)
            us = np.ones(nu) if u_scale is None else np.asarray(u_scale, float)
            row = np.max(np.abs(self.sq.Gs) * xs, axis=1, initial=0.0)
            # slack unit: l1 cost SLACK_COST_UNIT, but not below 1e-2 of its row's
            # scale (a vanishing slack column makes OSQP report false infeasibility)
            ss = np.clip(SLACK_COST_UNIT / np.maximum(np.asarray(slack_l1, float), 1e-300),
                         SLACK_MIN_FRACTION * row, row)
            self._scales = stage_scales(self.sq, xs, us, ss if ss.size else None)
        self.settings = settings
        self.slack_l1, self.slack_l2 = slack_l1, slack_l2
        self.u_tol, self.x_tol = u_tol, x_tol
        self.refine = refine
        self._solver: OSQPSolver | None = None
        self._ipm: StageIPM | None = None
        self._ipm_done = False
        if settings.backend == "ipm":
            # built (and its kernel compiled or loaded from numba's cache) here, not in the
            # first timed solve
            var = self._scales[0]
            L = self.lay
            self._ipm = StageIPM(self.sq, None if var is None else var[: L.nx],
                                 None if var is None else var[L.nx + L.ns: L.nx + L.ns + L.nu],
                                 eps=settings.ipm_eps, max_iter=settings.ipm_max_iter)
        # load the compiled rollout now, not inside the first timed solve (measured 16 ms of the
        # first vertical QP of a process: numba's cache load), for the writable and the read-only
        # models (_stage_model) it is called with
        frozen = np.zeros((1, 1, 1))
        frozen.flags.writeable = False
        for a in (np.zeros((1, 1, 1)), frozen):
            _recursion(a, np.zeros((1, 1)), np.zeros(1))
        self._last = {}
        self._stage_cache = {}
        self._z_prev: np.ndarray | None = None
        self._y_prev: np.ndarray | None = None

    @property
    def N(self) -> int:
        return self.lay.N

    def reset_warm_start(self):
        self._z_prev = None
        if self._ipm is not None:
            self._ipm.reset_warm_start()

    def seed_warm_start(self, X: np.ndarray, U: np.ndarray):
        """Use an externally computed plan (e.g. the LQR rollout) as the next warm start.

        Its constraints are inactive (terminal set), so zero multipliers are consistent.
        """
        self._z_prev = self.lay.join(X, U)
        self._y_prev = np.zeros(self.lay.n_con)
        if self._ipm is not None:  # its multipliers would be those of a plan samples old
            self._ipm.reset_warm_start()

    def _stage_model(self, name: str, a, shape: tuple) -> np.ndarray:
        """(N, *shape) per-stage copy of a constant or per-stage model matrix, read-only and the
        same object while the input is unchanged: the solvers then see an unchanged model in
        O(1) instead of comparing N stage matrices every sample."""
        a = np.asarray(a, dtype=float)
        hit = self._stage_cache.get(name)
        if hit is not None and hit[0].shape == a.shape and np.array_equal(hit[0], a):
            return hit[1]
        out = _stagewise(a, self.lay.N, shape, name)
        out.flags.writeable = False
        self._stage_cache[name] = (a.copy(), out)
        return out

    def _changed(self, key, value) -> bool:
        old = self._last.get(key)
        if old is not None and old.shape == value.shape and np.array_equal(old, value):
            return False
        self._last[key] = value.copy()
        return True

    def build(self, x0, A, B, Q, R, QN, x_ref, u_ref, c, u_lb, u_ub, g_lb, g_ub) -> QPData:
        sq = self.sq
        P = sq.cost_matrix(Q, R, QN, self.slack_l2)
        q = sq.cost_vector(Q, R, QN, x_ref, u_ref, self.slack_l1)
        Acon = sq.constraint_matrix(A, B)
        l, u = sq.bounds(x0, u_lb, u_ub, g_lb, g_ub, c)
        return QPData(P, q, Acon, l, u, self.lay)

    def solve(self, x0, A, B, Q, R, QN, x_ref, u_ref, c=None, u_lb=None, u_ub=None, g_lb=None, g_ub=None,
              warm: bool = True) -> MPCResult:
        L, sq = self.lay, self.sq
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (L.nx,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"MPC initial state must be a finite ({L.nx},) vector, got {x0}")
        inf = np.full(L.nu, np.inf)
        u_lb = -inf if u_lb is None else u_lb
        u_ub = inf if u_ub is None else u_ub
        As = self._stage_model("A", A, (L.nx, L.nx))
        Bs = self._stage_model("B", B, (L.nx, L.nu))
        Qs = self._stage_model("Q", Q, (L.nx, L.nx))
        R, QN = np.asarray(R, float), np.asarray(QN, float)
        if self.settings.backend == "ipm":
            res = self._solve_ipm(x0, As, Bs, Qs, R, QN, x_ref, u_ref, c, u_lb, u_ub, g_lb, g_ub, warm)
            if res is not None:
                return res
        q = sq.cost_vector(Qs, R, QN, x_ref, u_ref, self.slack_l1)
        l, u = sq.bounds(x0, u_lb, u_ub, g_lb, g_ub, c)
        if self._solver is None:
            qp = QPData(sq.cost_matrix(Qs, R, QN, self.slack_l2), q, sq.constraint_matrix(As, Bs), l, u, L)
            self._changed("AB", np.concatenate([As.ravel(), Bs.ravel()]))
            self._changed("P", np.concatenate([Qs.ravel(), R.ravel(), QN.ravel()]))
            self._solver = OSQPSolver(qp, self.settings, *self._scales)
        else:
            upd = dict(q=q, l=l, u=u)
            if self._changed("AB", np.concatenate([As.ravel(), Bs.ravel()])):
                upd["A"] = sq.constraint_matrix(As, Bs)
            if self._changed("P", np.concatenate([Qs.ravel(), R.ravel(), QN.ravel()])):
                upd["P"] = sq.cost_matrix(Qs, R, QN, self.slack_l2)
            self._solver.update(**upd)
        if warm and self._z_prev is not None:
            self._solver.warm_start(x=self._shifted_primal(x0, As, Bs, c, g_lb, g_ub),
                                    y=None if self._y_prev is None else self._shift_duals(self._y_prev))
        elif not warm:
            self._solver.warm_start(x=np.zeros(L.n_var), y=np.zeros(L.n_con))
        sol = self._solver.solve()
        if sol.x is None:
            # An unfinished iterate is never a command, but it is where the next
            # sample's solve should continue from (shifted like a solution).
            self._z_prev, self._y_prev = sol.x_iter, sol.y_iter
            return MPCResult(sol.status, None, None, None, sol.solve_time, sol.iterations, sol.solver_status,
                             message=f"QP not solved: {sol.solver_status}")
        self._z_prev, self._y_prev = sol.x, sol.y
        res = self._verify(sol, x0, As, Bs, c, u_lb, u_ub, g_lb, g_ub)
        if res.status is Status.BOUND_VIOLATION and self.refine:
            # OSQP's termination test is relative to the problem scale, so a
            # "solved" iterate can still exceed its own limits: continue once from
            # it with 10x tighter tolerances before giving up.
            first = sol
            sol = self._solver.refine(sol, factor=0.1)
            sol.solve_time += first.solve_time
            sol.iterations += first.iterations
            if sol.x is None:
                self._z_prev = None
                return MPCResult(sol.status, None, None, None, sol.solve_time, sol.iterations, sol.solver_status,
                                 message=f"refinement after a bound violation failed: {sol.solver_status}")
            self._z_prev, self._y_prev = sol.x, sol.y
            res = self._verify(sol, x0, As, Bs, c, u_lb, u_ub, g_lb, g_ub)
            res.extra["refined"] = True
        return res

    def _solve_ipm(self, x0, As, Bs, Qs, R, QN, x_ref, u_ref, c, u_lb, u_ub, g_lb, g_ub,
                   warm: bool = True) -> MPCResult | None:
        """The interior-point solve (warm: from the previous solution shifted one stage); None
        when it did not converge (the caller then runs OSQP, whose infeasibility certificate or
        solution decides)."""
        L = self.lay
        t0 = time.perf_counter()
        r = self._ipm.solve(x0, As, Bs, c, Qs, R, QN, x_ref, u_ref, u_lb, u_ub, g_lb, g_ub,
                            self.slack_l1, self.slack_l2, warm=warm)
        dt = time.perf_counter() - t0
        if not r.converged:
            return None
        z = L.join(r.X, r.U, r.S)
        limit = self.settings.time_limit if self._ipm_done else self.settings.first_time_limit
        self._ipm_done = True
        if limit > 0 and dt > limit:
            # a plan that arrives after its sample is not a command (the supervisor replays)
            self._z_prev, self._y_prev = z, None
            return MPCResult(Status.TIME_LIMIT, None, None, None, dt, r.iterations, "time limit (ipm)",
                             message=f"QP solved in {dt * 1e3:.1f} ms, over the {limit * 1e3:.0f} ms limit")
        self._z_prev, self._y_prev = z, None
        sol = QPSolution(Status.SOLVED, "solved (ipm)", z, None, r.iterations, dt)
        return self._verify(sol, x0, As, Bs, c, u_lb, u_ub, g_lb, g_ub, US=(r.U, r.S))

    def _shifted_primal(self, x0, As, Bs, c, g_lb, g_ub) -> np.ndarray:
        """Warm start: the previous input plan shifted one stage, rolled out from
        the new x0 through the current model (so the new measurement and
        disturbance estimate already enter the states), slacks from the rollout."""
        L, sq = self.lay, self.sq
        _, U, _ = L.split(self._z_prev)
        U = np.vstack([U[1:], U[-1:]])
        X = rollout(As, Bs, c, x0, U)
        S = np.zeros((L.N + 1, L.ns))
        if L.ns:
            ng = sq.G.shape[0]
            glb = _stage_view(np.full(ng, -np.inf) if g_lb is None else g_lb, L.N, (ng,), "g_lb")[:, sq.soft_idx]
            gub = _stage_view(np.full(ng, np.inf) if g_ub is None else g_ub, L.N, (ng,), "g_ub")[:, sq.soft_idx]
            GX = X[1:] @ sq.Gs.T
            S[1:] = np.maximum(0.0, np.maximum(glb - GX, GX - gub))
        return L.join(X, U, S)

    def _shift_duals(self, y):
        """Shift the stage-ordered multipliers one stage, like the primal warm start."""
        L = self.lay
        head, body, tail = y[: L.nx], y[L.nx: L.nx + L.N * L.row_block], y[L.nx + L.N * L.row_block:]
        body = body.reshape(L.N, L.row_block)
        body = np.vstack([body[1:], body[-1:]])
        return np.concatenate([head, body.ravel(), tail])

    def _verify(self, sol, x0, As, Bs, c, u_lb, u_ub, g_lb, g_ub, US=None) -> MPCResult:
        """Clip round-off, reject real violations, roll the plan out through the model.
        US: the solution's (U, S) when the solver gave them apart (else split from sol.x)."""
        L, sq = self.lay, self.sq
        U, S = L.split(sol.x)[1:] if US is None else US
        ulb = _stage_view(u_lb, L.N, (L.nu,), "u_lb")
        uub = _stage_view(u_ub, L.N, (L.nu,), "u_ub")
        u_viol = float(np.max(np.maximum(ulb - U, U - uub), initial=0.0))
        base = dict(solve_time=sol.solve_time, iterations=sol.iterations, solver_status=sol.solver_status,
                    max_slack=float(np.max(S, initial=0.0)))
        if not np.isfinite(u_viol) or u_viol > self.u_tol:
            return MPCResult(Status.BOUND_VIOLATION, None, None, None, bound_violation=u_viol,
                             message=f"input plan exceeds its limits by {u_viol:.3g}", **base)
        U = np.clip(U, ulb, uub)
        X = rollout(As, Bs, c, x0, U)
        x_viol = 0.0
        if sq.lay.nh:
            ng = sq.G.shape[0]
            glb = _stage_view(np.full(ng, -np.inf) if g_lb is None else g_lb, L.N, (ng,), "g_lb")[:, sq.hard_idx]
            gub = _stage_view(np.full(ng, np.inf) if g_ub is None else g_ub, L.N, (ng,), "g_ub")[:, sq.hard_idx]
            GX = X[1:] @ sq.Gh.T
            x_viol = float(np.max(np.maximum(glb - GX, GX - gub), initial=0.0))
            if x_viol > self.x_tol:
                return MPCResult(Status.BOUND_VIOLATION, None, X, U, bound_violation=x_viol,
                                 message=f"planned trajectory violates a hard state constraint by {x_viol:.3g}",
                                 **base)
        return MPCResult(Status.SOLVED, U[0].copy(), X, U, bound_violation=max(u_viol, x_viol), **base)
