"""Thin OSQP wrapper: setup once, data-only updates, warm start, time limit and
a strict reading of the solver status."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from control.qp.problem import QPData
from control.results import Status

_STATUS = {
    osqp.SolverStatus.OSQP_SOLVED: Status.SOLVED,
    osqp.SolverStatus.OSQP_SOLVED_INACCURATE: Status.INACCURATE,
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE: Status.INFEASIBLE,
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE: Status.INFEASIBLE,
    osqp.SolverStatus.OSQP_DUAL_INFEASIBLE: Status.INFEASIBLE,
    osqp.SolverStatus.OSQP_DUAL_INFEASIBLE_INACCURATE: Status.INFEASIBLE,
    osqp.SolverStatus.OSQP_MAX_ITER_REACHED: Status.MAX_ITER,
    osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED: Status.TIME_LIMIT,
}


def _limit(t: float) -> float:
    # OSQP 1.x rejects 0; a huge limit is "no limit".
    return t if t > 0 else 1e10


@dataclass(frozen=True)
class SolverSettings:
    """OSQP settings. ``time_limit`` in seconds per solve (0 disables);
    ``first_time_limit`` applies to the first, cold solve of a new problem.
    ``iter_budget``: iteration cap of every solve after the first (0: only
    ``max_iter``); a solve that runs out returns MAX_ITER with its iterate kept
    for the next warm start, so the caller can replay its last plan in time.
    ``check_dualgap``: OSQP 1.x's extra duality-gap stopping test. Off: on the
    slow transient steps it alone kept OSQP iterating (800-1900 iterations at
    N=100) although the primal/dual residual tests had passed, without making
    the first input any closer to the exact solution (benchmarks/mpc.py notes).
    Tolerances: with the horizontal MPC in scaled units (O(1) per physical
    unit), eps_abs = 1e-3 is 2.5e-4 rad on an attitude row and 1 cm on a
    position row; eps_rel = 1e-4 bounds the stationarity error relative to the
    largest cost gradient; polishing then returns the exact active-set solution
    on most steps. Measured first-input error against clarabel on the benchmark
    run (N = 100): <= 1e-3 rad on all but a few transient steps.
    """

    eps_abs: float = 1e-3
    eps_rel: float = 1e-4
    max_iter: int = 4000
    time_limit: float = 0.1
    first_time_limit: float = 2.0
    polishing: bool = True
    warm_starting: bool = True
    rho: float = 0.1
    adaptive_rho: bool = True
    # 0: OSQP 1.x's default for iteration-based adaptation, 4 x check_termination
    # iterations (its verbose header prints the value in use)
    adaptive_rho_interval: int = 0
    # Residual check (and possible exit) every check_termination iterations.
    # OSQP's default 25 makes even an unchanged warm-started problem cost 25
    # iterations; with 10 the median horizontal solve at N = 100 takes 20 and the
    # first-input error against clarabel stays as before (benchmarks/mpc.py).
    check_termination: int = 10
    verbose: bool = False
    iter_budget: int = 0
    check_dualgap: bool = False
    extra: tuple = ()  # further OSQP settings as (name, value) pairs, e.g. (("alpha", 1.6),)
    # "osqp", or "ipm": the stage-structured interior-point solver of control/qp/ipm.py
    # (bounded iteration count whatever the active set; OSQP gives the verdict
    # whenever it does not converge). ipm_eps: its tolerance in scaled units.
    backend: str = "ipm"
    ipm_eps: float = 1e-6
    ipm_max_iter: int = 40

    def __post_init__(self):
        if self.backend not in ("osqp", "ipm"):
            raise ValueError(f"SolverSettings.backend must be 'osqp' or 'ipm', got {self.backend!r}")


@dataclass
class QPSolution:
    """x, y (user units) only when solved; x_iter, y_iter: the last iterate of an
    unfinished solve (MAX_ITER / TIME_LIMIT), for warm starts only, never a command."""

    status: Status
    solver_status: str
    x: np.ndarray | None
    y: np.ndarray | None
    iterations: int
    solve_time: float
    x_iter: np.ndarray | None = None
    y_iter: np.ndarray | None = None
    polished: bool = False  # OSQP's active-set polish succeeded (x, y then exact up to round-off)


class OSQPSolver:
    """OSQP on a QP given in user units, optionally in diagonally scaled variables.

    ``var_scale`` D (n_var,) and ``con_scale`` E (n_con,) are typical magnitudes
    of each variable and constraint row (user units). OSQP then sees
    z = D z~ and rows E^-1 A D z~ in [E^-1 l, E^-1 u], i.e. every variable and row
    is O(1) in its own physical unit. Its termination tests (absolute and
    relative to the largest component) are then made per unit of each
    quantity instead of being set by the largest raw number in the problem.
    All inputs and outputs (update, warm_start, QPSolution.x/y) stay in user units.
    """

    def __init__(self, qp: QPData, settings: SolverSettings = SolverSettings(), var_scale=None, con_scale=None):
        self.settings = settings
        n, m = qp.A.shape[1], qp.A.shape[0]
        D = np.ones(n) if var_scale is None else np.asarray(var_scale, float)
        E = np.ones(m) if con_scale is None else np.asarray(con_scale, float)
        if D.shape != (n,) or E.shape != (m,):
            raise ValueError(f"OSQPSolver: scale vectors must have {n} (variables) and {m} (rows) entries")
        if not (np.all(np.isfinite(D)) and np.all(D > 0) and np.all(np.isfinite(E)) and np.all(E > 0)):
            raise ValueError("OSQPSolver: scale factors must be finite and positive")
        self._D, self._Einv = D.copy(), 1.0 / E
        self._setup(qp)

    def _scaled_P(self, Pt: sp.csc_matrix) -> np.ndarray:
        cols = np.repeat(np.arange(Pt.shape[1]), np.diff(Pt.indptr))
        return Pt.data * self._D[Pt.indices] * self._D[cols]

    def _scaled_A(self, A: sp.csc_matrix) -> np.ndarray:
        cols = np.repeat(np.arange(A.shape[1]), np.diff(A.indptr))
        return A.data * self._Einv[A.indices] * self._D[cols]

    def _setup(self, qp: QPData):
        s = self.settings
        self._solver = osqp.OSQP()
        Pt = qp.P_triu()
        A = qp.A.tocsc()
        A.sort_indices()
        Pt.sort_indices()
        self._P_nnz = Pt.nnz
        self._A_nnz = A.nnz
        Ps = sp.csc_matrix((self._scaled_P(Pt), Pt.indices, Pt.indptr), shape=Pt.shape)
        As = sp.csc_matrix((self._scaled_A(A), A.indices, A.indptr), shape=A.shape)
        # The first (cold) solve happens before the manoeuvre is engaged and may
        # take longer; every later solve gets the per-sample limit.
        kw = dict(verbose=s.verbose, eps_abs=s.eps_abs, eps_rel=s.eps_rel, max_iter=s.max_iter,
                  time_limit=_limit(s.first_time_limit), polishing=s.polishing, warm_starting=s.warm_starting,
                  rho=s.rho, adaptive_rho=s.adaptive_rho, adaptive_rho_interval=s.adaptive_rho_interval,
                  check_dualgap=s.check_dualgap, check_termination=s.check_termination)
        kw.update(dict(s.extra))  # explicit extra settings win
        self._solver.setup(Ps, self._D * qp.q, As, self._Einv * qp.l, self._Einv * qp.u, **kw)
        self.qp = qp
        self._first_done = False

    def update(self, q=None, l=None, u=None, P: sp.csc_matrix | None = None, A: sp.csc_matrix | None = None):
        """Data-only update; a changed sparsity pattern triggers a fresh setup."""
        kw = {}
        if P is not None:
            Pt = sp.triu(P, format="csc")
            if Pt.nnz != self._P_nnz:
                raise ValueError("OSQPSolver.update: P sparsity pattern changed")
            Pt.sort_indices()
            kw["Px"] = self._scaled_P(Pt)
            self.qp.P = P
        if A is not None:
            if A.nnz != self._A_nnz:
                raise ValueError("OSQPSolver.update: A sparsity pattern changed")
            A = A.tocsc()
            A.sort_indices()
            kw["Ax"] = self._scaled_A(A)
            self.qp.A = A
        if q is not None:
            kw["q"] = self._D * q
            self.qp.q = q
        if l is not None:
            kw["l"] = self._Einv * l
            self.qp.l = l
        if u is not None:
            kw["u"] = self._Einv * u
            self.qp.u = u
        if kw:
            self._solver.update(**kw)

    def warm_start(self, x=None, y=None):
        """Primal x and dual y in user units (either may be None)."""
        if x is not None or y is not None:
            self._solver.warm_start(x=None if x is None else np.asarray(x, float) / self._D,
                                    y=None if y is None else np.asarray(y, float) / self._Einv)

    def refine(self, sol: QPSolution, factor: float = 0.1) -> QPSolution:
        """Continue from a returned iterate with tolerances scaled by ``factor``."""
        st = self.settings
        self._solver.update_settings(eps_abs=st.eps_abs * factor, eps_rel=st.eps_rel * factor)
        try:
            self.warm_start(x=sol.x, y=sol.y)
            return self.solve()
        finally:
            self._solver.update_settings(eps_abs=st.eps_abs, eps_rel=st.eps_rel)

    def solve(self) -> QPSolution:
        t0 = time.perf_counter()
        try:
            res = self._solver.solve(raise_error=False)
        except Exception as e:  # the C extension can raise on non-finite data
            return QPSolution(Status.SOLVER_ERROR, f"exception: {e}", None, None, 0, time.perf_counter() - t0)
        dt = time.perf_counter() - t0
        if not self._first_done:
            self._first_done = True
            kw = dict(time_limit=_limit(self.settings.time_limit))
            if self.settings.iter_budget > 0:
                kw["max_iter"] = int(self.settings.iter_budget)
            self._solver.update_settings(**kw)
        status = _STATUS.get(res.info.status_val, Status.SOLVER_ERROR)
        finite = res.x is not None and res.y is not None and np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.y))
        ok = status is Status.SOLVED and finite
        x = self._D * res.x if ok else None
        y = self._Einv * res.y if ok else None
        sol = QPSolution(status if ok or status is not Status.SOLVED else Status.SOLVER_ERROR,
                         str(res.info.status), x, y, int(res.info.iter), dt,
                         polished=bool(ok and res.info.status_polish == 1))
        if status in (Status.MAX_ITER, Status.TIME_LIMIT, Status.INACCURATE) and finite:
            sol.x_iter, sol.y_iter = self._D * res.x, self._Einv * res.y
        return sol
