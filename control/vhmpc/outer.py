"""Outer problem of VH-MPC (thesis 5.4, Fig 5.4): minimize J_N + c N over the
horizon N subject to feasibility, by a local integer search warm-started
from the previous optimum minus one, within a time budget t_max.

Prop. 1 (QN the infinite-horizon cost-to-go) makes J_N non-increasing in N,
so J_N + c N is convex in N and a local search suffices. Each candidate
horizon is solved by StageOSQP, whose factorization follows the horizon at
O(|dN|) cost.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from control.inputs import check_finite
from control.vhmpc.admm import PRIMAL_INFEASIBLE, SOLVED, ADMMSettings, StageOSQP
from control.vhmpc.mpc import MPCStages

INVALID_INPUT = "invalid input"  # VHResult.status of a refused x0 (the search state is untouched)
SOLVER_ERROR = "solver error"    # VHResult.status of a "solved" plan with a non-finite entry


@dataclass
class Trial:
    N: int
    status: str
    value: float  # J_N + c N (inf if not solved)
    iterations: int
    seconds: float


@dataclass
class VHResult:
    """status 'solved' when a feasible horizon was found; X (N+1, nx), U (N, nu) its plan;
    message: why an input was refused (status INVALID_INPUT)."""

    status: str
    N: int
    u0: np.ndarray | None
    X: np.ndarray | None
    U: np.ndarray | None
    value: float
    trials: list[Trial] = field(default_factory=list)
    seconds: float = 0.0
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status == SOLVED


def initial_horizon(dist: float, closing_speed: float, a_max: float, v_max: float, dt: float, margin: float = 1.3,
                    N_min: int = 2, N_max: int = 200) -> int:
    """Time-to-rendezvous estimate (samples): rest-to-rest bang-bang with a speed cap
    over the distance ``dist`` (m) left after the current closing speed (m/s) is used."""
    if not (a_max > 0 and v_max > 0 and dt > 0):
        raise ValueError("initial_horizon: a_max, v_max and dt must be positive")
    d = max(float(dist), 0.0)
    t_acc = v_max / a_max
    t = 2 * np.sqrt(d / a_max) if d < v_max * t_acc else d / v_max + t_acc
    t = max(t - 0.5 * max(closing_speed, 0.0) / a_max, 0.0)
    return int(np.clip(np.ceil(margin * t / dt), N_min, N_max))


@dataclass
class VHConfig:
    """c: horizon weight of (5.3) (cost units per sample); t_max: time budget of one
    search (s; thesis 0.05 horizontal, 0.02 vertical); t_first: budget of a search
    without a previous optimum (the cold start before the manoeuvre is engaged)."""

    N_max: int = 200
    N_min: int = 2
    c: float = 5.0
    t_max: float = 0.05
    t_first: float = 2.0
    max_trials: int = 50
    # Near the feasibility boundary ADMM converges slowly; an unconverged trial
    # counts as infeasible, so a trial is capped well below OSQP's 4000. Checks are
    # cheap in the compiled loop (~20 us at N = 100, under one iteration: every 5
    # iterations instead of OSQP's 25) and a refactor costs ~0.1 ms, so rho adapts at
    # a tighter tolerance than OSQP's 5 (benchmarks/vhmpc.py, 3-horizon steps:
    # 62 / 67 iterations at N ~ 100 / 200, at most 75, instead of 150 / 75).
    settings: ADMMSettings = field(default_factory=lambda: ADMMSettings(
        eps_abs=1e-4, eps_rel=1e-4, max_iter=500, check_termination=5, adaptive_rho_tolerance=2.0))


class VHMPC:
    """Variable-horizon linear MPC with a hard terminal set (the rendezvous set).

    Model x+ = A x + B u + c (LTI: (nx, nx)/(nx, nu); LTV: per stage through
    ``set_model``). K: LQR gain for the warm-start tail (u = u_ref - K (x - x_ref)).
    G/soft/g_lb/g_ub: state rows; T/t_lb/t_ub: terminal set rows (hard).
    """

    def __init__(self, A, B, Q, R, QN, K, cfg: VHConfig, G=None, soft=None, g_lb=None, g_ub=None, u_lb=None,
                 u_ub=None, T=None, t_lb=None, t_ub=None, slack_l1=1e3, slack_l2=1.0, x_ref=None, u_ref=None):
        self.cfg = cfg
        A, B = np.asarray(A, float), np.asarray(B, float)
        nx, nu = A.shape[-1], B.shape[-1]
        self.stages = MPCStages(cfg.N_max, nx, nu, G, soft, T, slack_l1, slack_l2)
        self.K = np.asarray(K, float)
        self.Q, self.R, self.QN = Q, R, QN
        self._A = np.broadcast_to(A, (cfg.N_max, nx, nx)).copy() if A.ndim == 2 else A.copy()
        self._B = np.broadcast_to(B, (cfg.N_max, nx, nu)).copy() if B.ndim == 2 else B.copy()
        self._c = np.zeros((cfg.N_max, nx))
        self.x_ref = np.zeros(nx) if x_ref is None else np.asarray(x_ref, float)
        self.u_ref = np.zeros(nu) if u_ref is None else np.asarray(u_ref, float)
        data = self.stages.build(self._A, self._B, Q, R, QN, np.zeros(nx), self.x_ref, self.u_ref, None, u_lb, u_ub,
                                 g_lb, g_ub, t_lb, t_ub)
        inf = np.full(nu, np.inf)
        self._bounds = (-inf if u_lb is None else u_lb, inf if u_ub is None else u_ub, t_lb, t_ub)
        self.solver = StageOSQP(data, cfg.settings, N=min(cfg.N_max, 10))
        self.N_prev: int | None = None
        self._prev = None  # (X, U, yl, yc) of the last accepted plan
        self._resume: int | None = None  # where an unfinished feasibility search continues

    @property
    def nx(self) -> int:
        return self.stages.lay.nx

    def set_model(self, A_seq, B_seq, from_stage: int = 0, c_seq=None):
        """Per-stage model of stages j = from_stage..N_max-1: A_seq (N_max - j, nx, nx),
        B_seq (N_max - j, nx, nu), optional affine c_seq (N_max - j, nx). Only the
        factors from stage j on are recomputed (thesis 5.6: a re-linearized tail)."""
        j = int(from_stage)
        A_seq, B_seq = np.asarray(A_seq, float), np.asarray(B_seq, float)
        self._A[j:], self._B[j:] = A_seq, B_seq
        F = self.stages.coupling_F(A_seq, B_seq)
        self.solver.update_model(j + 1, F=F)
        if c_seq is not None:
            self._c[j:] = c_seq

    def set_reference(self, x_ref, u_ref):
        self.x_ref, self.u_ref = np.asarray(x_ref, float), np.asarray(u_ref, float)
        P, q, Pt, qt, const, const_t = self.stages.cost(self.Q, self.R, self.QN, self.x_ref, self.u_ref)
        self.solver.update_vectors(q=q, qt=qt, const=const, const_t=const_t)

    def set_state_bounds(self, g_lb=None, g_ub=None):
        """Bounds of the state rows G for stages 1..N_max ((ng,) or (N_max, ng); None = unbounded),
        e.g. an altitude floor that follows another controller's plan. Refactors only if a
        row changes between equality/inequality/free (its rho changes, as in OSQP)."""
        u_lb, u_ub, t_lb, t_ub = self._bounds
        l, u, lt, ut = self.stages.local_bounds(u_lb, u_ub, g_lb, g_ub, t_lb, t_ub)
        self.solver.update_vectors(l=l, u=u, lt=lt, ut=ut)

    def reset(self):
        self.N_prev, self._prev, self._resume = None, None, None

    # -------------------------------------------------------------- warm start
    def _rollout(self, x, k0, n):
        """LQR tail of n steps from state x at stage k0."""
        X, U = [x], []
        xr = self.x_ref if self.x_ref.ndim == 1 else None
        ur = self.u_ref if self.u_ref.ndim == 1 else None
        for i in range(n):
            k = min(k0 + i, self.cfg.N_max - 1)
            xrk = xr if xr is not None else self.x_ref[min(k, len(self.x_ref) - 1)]
            urk = ur if ur is not None else self.u_ref[min(k, len(self.u_ref) - 1)]
            u = urk - self.K @ (X[-1] - xrk)
            U.append(u)
            X.append(self._A[k] @ X[-1] + self._B[k] @ u + self._c[k])
        return np.array(X[1:]).reshape(n, -1), np.array(U).reshape(n, -1)

    def _warm(self, x0, N):
        L = self.stages.lay
        if self._prev is None:
            Xt, Ut = self._rollout(x0, 0, N)
            X = np.vstack([x0, Xt])
            w = self.stages.join(X, Ut)
            # zero duals: those left by an infeasible trial diverge (they are its certificate)
            self.solver.warm_start(x=w, y=(np.zeros((N + 1, L.m)), np.zeros((N + 1, L.nx))))
            return
        X, U, yl, yc = self._prev
        n = min(N, U.shape[0])
        Xw, Uw = X[: n + 1].copy(), U[:n].copy()
        Xw[0] = x0
        if N > n:
            Xt, Ut = self._rollout(Xw[-1], n, N - n)
            Xw, Uw = np.vstack([Xw, Xt]), np.vstack([Uw, Ut])
        ylw = np.zeros((N + 1, L.m))
        ycw = np.zeros((N + 1, L.nx))
        k = min(N, yl.shape[0] - 1)
        ylw[:k], ycw[: k + 1] = yl[:k], yc[: k + 1]
        ylw[N] = yl[-1]  # the terminal rows' multipliers go to the new terminal stage
        self.solver.warm_start(x=self.stages.join(Xw, Uw), y=(ylw, ycw))

    # -------------------------------------------------------------- search
    def _warm_stretch(self, x0, N, ref):
        """Warm start for horizon N from this sample's solution at another horizon:
        the same manoeuvre stretched in time (samples k N_ref / N), multipliers alike."""
        N_ref, sol = ref
        L = self.stages.lay
        t_new = np.arange(N + 1) * (N_ref / N)
        t_ref = np.arange(N_ref + 1)
        interp = lambda a, tn, tr: np.stack([np.interp(tn, tr, a[:, i]) for i in range(a.shape[1])], axis=1)
        w = interp(sol.x[:N_ref], t_new[:N], t_ref[:N_ref])
        w = np.vstack([w, sol.x[N_ref:N_ref + 1]])
        w[0, L.xs()] = x0
        yl = np.vstack([interp(sol.yl[:N_ref], t_new[:N], t_ref[:N_ref]), sol.yl[N_ref:N_ref + 1]])
        yc = interp(sol.yc, t_new, t_ref)
        self.solver.warm_start(x=w, y=(yl, yc))

    def _evaluate(self, N, x0, trials, ref=None, time_left=0.0):
        t0 = time.perf_counter()
        self.solver.set_horizon(N)
        if ref is None:
            self._warm(x0, N)
        else:
            self._warm_stretch(x0, N, ref)
        sol = self.solver.solve(time_limit=max(time_left, 1e-6))
        v = sol.obj + self.solver.data.constant(N) + self.cfg.c * N if sol.ok else np.inf
        trials.append(Trial(N, sol.status, v, sol.iterations, time.perf_counter() - t0))
        return v, sol

    def step(self, x0, N_guess: int | None = None) -> VHResult:
        """One VH-MPC sample from the measured state x0 (N_guess: initial horizon when
        there is no previous optimum). A non-finite x0 is refused (status INVALID_INPUT)
        before the solver or the warm start is touched."""
        cfg = self.cfg
        t0 = time.perf_counter()
        why = check_finite("x0", x0, (self.nx,))
        if why:
            return VHResult(INVALID_INPUT, -1, None, None, None, np.inf, [], time.perf_counter() - t0,
                            "input refused: " + why)
        x0 = np.asarray(x0, float)
        lc, uc = self.stages.coupling_bounds(x0, self._c)
        self.solver.update_vectors(lc=lc, uc=uc)
        if self.N_prev is None:
            if N_guess is None and self._resume is None:
                raise ValueError("VHMPC.step: first call needs N_guess (e.g. from initial_horizon)")
            N_hat = int(N_guess) if self._resume is None else self._resume
        else:
            N_hat = self.N_prev - 1
        N_hat = int(np.clip(N_hat, cfg.N_min, cfg.N_max))
        trials: list = []
        best = (np.inf, None, None)
        t_max = cfg.t_first if self._prev is None else cfg.t_max
        budget = lambda: time.perf_counter() - t0 < t_max and len(trials) < cfg.max_trials

        def consider(N):
            nonlocal best
            # neighbours start from the best plan of this sample, stretched to N
            # a trial may use what is left of the budget, but the first one always runs
            left = t_max - (time.perf_counter() - t0) if trials else t_max
            v, sol = self._evaluate(N, x0, trials, None if best[2] is None else (best[1], best[2]), left)
            if v < best[0]:
                best = (v, N, sol)
            return v

        v_hat = consider(N_hat)
        # Feasibility first: grow the horizon until the terminal set is reachable.
        N = N_hat
        while not np.isfinite(v_hat) and N < cfg.N_max and budget():
            N = min(cfg.N_max, N + max(2, N // 4))
            v_hat = consider(N)
        if np.isfinite(v_hat):
            N_hat = N
            # Fig 5.4: try one neighbour, walk while improving; else try the other side.
            for direction in (-1, +1):
                N = N_hat + direction
                improved = False
                while cfg.N_min <= N <= cfg.N_max and budget():
                    v = consider(N)
                    if best[1] == N:  # consider() kept it: it improved
                        improved = True
                        N += direction
                    else:
                        break
                if improved:
                    break
        last_tried = trials[-1].N
        v, N, sol = best
        secs = time.perf_counter() - t0
        if sol is None:
            status = PRIMAL_INFEASIBLE if all(t.status == PRIMAL_INFEASIBLE for t in trials) else trials[-1].status
            if status != PRIMAL_INFEASIBLE and self._prev is not None and self._prev[1].shape[0] > 1:
                # out of budget, not infeasible: keep the old plan, one more sample on, for the next warm start
                X, U, yl, yc = self._prev
                self._prev = (X[1:], U[1:], yl[1:], yc[1:])
                self.N_prev -= 1
            else:
                # no feasible horizon: the next sample resumes the growth of the horizon
                self.N_prev, self._prev = None, None
                self._resume = int(min(cfg.N_max, last_tried + max(2, last_tried // 4)))
            return VHResult(status, -1, None, None, None, np.inf, trials, secs)
        X, U, S = self.stages.split(sol.x, N)
        bad = check_finite("plan", X) or check_finite("u", U)
        if bad:  # never a command (a diverged iterate the termination test let through)
            self.reset()
            return VHResult(SOLVER_ERROR, -1, None, None, None, np.inf, trials, secs, bad)
        self.N_prev, self._resume = N, None
        # keep the plan shifted by one sample for the next warm start
        self._prev = (X[1:], U[1:], sol.yl[1:], sol.yc[1:])
        return VHResult(SOLVED, N, U[0].copy(), X, U, v, trials, secs)
