"""Thin OSQP wrapper: setup once, data-only updates, warm start, time limit and
a strict reading of the solver status."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from .qp import QPData
from .results import Status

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
    ``first_time_limit`` applies to the first, cold solve of a new problem."""

    eps_abs: float = 1e-4
    eps_rel: float = 1e-4
    max_iter: int = 4000
    time_limit: float = 0.1
    first_time_limit: float = 2.0
    polishing: bool = False
    warm_starting: bool = True
    rho: float = 0.1
    adaptive_rho: bool = True
    adaptive_rho_interval: int = 0  # 0: OSQP chooses from the setup time
    verbose: bool = False
    extra: tuple = ()  # further OSQP settings as (name, value) pairs, e.g. (("alpha", 1.6),)


@dataclass
class QPSolution:
    status: Status
    solver_status: str
    x: np.ndarray | None
    y: np.ndarray | None
    iterations: int
    solve_time: float


class OSQPSolver:
    def __init__(self, qp: QPData, settings: SolverSettings = SolverSettings()):
        self.settings = settings
        self._setup(qp)

    def _setup(self, qp: QPData):
        s = self.settings
        self._solver = osqp.OSQP()
        self._P_nnz = qp.P_triu().nnz
        self._A_nnz = qp.A.nnz
        # The first (cold) solve happens before the manoeuvre is engaged and may
        # take longer; every later solve gets the per-sample limit.
        self._solver.setup(qp.P_triu(), qp.q, qp.A, qp.l, qp.u, verbose=s.verbose, eps_abs=s.eps_abs,
                           eps_rel=s.eps_rel, max_iter=s.max_iter, time_limit=_limit(s.first_time_limit),
                           polishing=s.polishing, warm_starting=s.warm_starting, rho=s.rho,
                           adaptive_rho=s.adaptive_rho, adaptive_rho_interval=s.adaptive_rho_interval,
                           **dict(s.extra))
        self.qp = qp
        self._first_done = False

    def update(self, q=None, l=None, u=None, P: sp.csc_matrix | None = None, A: sp.csc_matrix | None = None):
        """Data-only update; a changed sparsity pattern triggers a fresh setup."""
        kw = {}
        if P is not None:
            Pt = sp.triu(P, format="csc")
            if Pt.nnz != self._P_nnz:
                raise ValueError("OSQPSolver.update: P sparsity pattern changed")
            kw["Px"] = Pt.data
            self.qp.P = P
        if A is not None:
            if A.nnz != self._A_nnz:
                raise ValueError("OSQPSolver.update: A sparsity pattern changed")
            kw["Ax"] = A.data
            self.qp.A = A
        if q is not None:
            kw["q"] = q
            self.qp.q = q
        if l is not None:
            kw["l"] = l
            self.qp.l = l
        if u is not None:
            kw["u"] = u
            self.qp.u = u
        if kw:
            self._solver.update(**kw)

    def warm_start(self, x=None, y=None):
        if x is not None or y is not None:
            self._solver.warm_start(x=x, y=y)

    def refine(self, sol: QPSolution, factor: float = 0.1) -> QPSolution:
        """Continue from a returned iterate with tolerances scaled by ``factor``."""
        st = self.settings
        self._solver.update_settings(eps_abs=st.eps_abs * factor, eps_rel=st.eps_rel * factor)
        try:
            self._solver.warm_start(x=sol.x, y=sol.y)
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
            self._solver.update_settings(time_limit=_limit(self.settings.time_limit))
        status = _STATUS.get(res.info.status_val, Status.SOLVER_ERROR)
        ok = status is Status.SOLVED and res.x is not None and np.all(np.isfinite(res.x))
        return QPSolution(status if ok or status is not Status.SOLVED else Status.SOLVER_ERROR,
                          str(res.info.status), res.x if ok else None, res.y if ok else None,
                          int(res.info.iter), dt)
