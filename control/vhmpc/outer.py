"""Outer problem of VH-MPC (thesis 5.4, Fig 5.4): minimize J_N + c N over the
horizon N subject to feasibility, by a local integer search warm-started
from the previous optimum minus one, within a time budget t_max.

Prop. 1 (QN the infinite-horizon cost-to-go) makes J_N non-increasing in N,
so J_N + c N is convex in N and a local search suffices. Each candidate
horizon is solved either by StageOSQP (``VHConfig.inner = "admm"``), whose
factorization follows the horizon at O(|dN|) cost, or by the interior-point
solver of ``ipm_inner`` ("ipm", the default: 6-12 Newton steps whatever the
active set, where ADMM needed 150-500 iterations on the candidates next to a
near time-optimal horizon), on which a horizon change is a slice of its stage arrays.

Fewer candidates (Fig 5.4's heuristic on the expected value): after a sample with the
optimal horizon N*, the plan's tail is the optimum at the next sample over all
horizons if the system follows the plan (principle of optimality), with value
V_hat = V* - l(x_0, u_0) - c. A sample whose first candidate N* - 1 comes within
``on_plan_tol`` c of V_hat is accepted without neighbours; otherwise the search walks
to the side the heuristic names (shorter if the value came out lower than expected,
longer if higher), strides doubling while the value improves, and stops there if the
first step does not improve (both sides only without an expected value).
"""
from __future__ import annotations

import time

import numpy as np

from control.inputs import check_finite
from control.mpc.linear_mpc import _recursion
from control.vhmpc.admm import PRIMAL_INFEASIBLE, SOLVED, StageOSQP  # noqa: F401 (PRIMAL_INFEASIBLE: re-exported)
from control.vhmpc.ipm_inner import HorizonIPM
from control.vhmpc.config import (INNER, INVALID_INPUT, ON_PLAN_TOL, REALTIME_TRIALS,  # noqa: F401
                                   SEARCH_UNFINISHED, SOLVER_ERROR, Trial, VHConfig, VHResult)
from control.vhmpc.mpc import MPCStages
from control.vhmpc.plans import initial_horizon, interp_columns, lqr_extend, rendezvous_time, stretch  # noqa: F401


class VHMPC:
    """Variable-horizon linear MPC with a hard terminal set (the rendezvous set).

    Model x+ = A x + B u + c (LTI: (nx, nx)/(nx, nu); LTV: per stage through
    ``set_model``). K: LQR gain for the warm-start tail (u = u_ref - K (x - x_ref)).
    G/soft/g_lb/g_ub: state rows; T/t_lb/t_ub: terminal set rows (hard).
    x_scale (nx,), u_scale (nu,): typical magnitudes for the interior-point solver's scaling.
    """

    def __init__(self, A, B, Q, R, QN, K, cfg: VHConfig, G=None, soft=None, g_lb=None, g_ub=None, u_lb=None,
                 u_ub=None, T=None, t_lb=None, t_ub=None, slack_l1=1e3, slack_l2=1.0, x_ref=None, u_ref=None,
                 x_scale=None, u_scale=None):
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
        inf = np.full(nu, np.inf)
        self._bounds = (-inf if u_lb is None else u_lb, inf if u_ub is None else u_ub, t_lb, t_ub)
        self._g = (g_lb, g_ub)
        self._admm: StageOSQP | None = None
        self.ipm: HorizonIPM | None = None
        if cfg.inner == "ipm":
            self.ipm = HorizonIPM(self._A, self._B, Q, R, QN, self.stages.G, self.stages.soft, self.stages.T,
                                  slack_l1, slack_l2, x_scale, u_scale, eps=cfg.ipm_eps, max_iter=cfg.ipm_max_iter,
                                  hard_l1=cfg.hard_l1)
            self.ipm.set_bounds(self._bounds[0], self._bounds[1], g_lb, g_ub, t_lb, t_ub)
            self.ipm.set_reference(self.x_ref, self.u_ref)
        else:
            self._admm = self._build_admm()
        self.N_prev: int | None = None
        self._prev = None  # (X, U, yl, yc) of the last accepted plan (yl, yc None on the IPM)
        self._prev_cand = None  # that plan's IPM candidate (its multipliers: the next warm start)
        self._expected = None  # its value one sample on, if followed (V_hat of Fig 5.4)
        self._open: int | None = None  # direction in which a search cut short by its budget was improving
        self._complete = False  # the last search ended on a horizon whose neighbours are not better
        self._resume: int | None = None  # where an unfinished feasibility search continues
        self._grown = 0  # candidates of the current growth towards feasibility (VHConfig.grow_step)

    def _build_admm(self) -> StageOSQP:
        u_lb, u_ub, t_lb, t_ub = self._bounds
        data = self.stages.build(self._A, self._B, self.Q, self.R, self.QN, np.zeros(self.nx), self.x_ref,
                                 self.u_ref, self._c, u_lb, u_ub, self._g[0], self._g[1], t_lb, t_ub)
        return StageOSQP(data, self.cfg.settings, N=min(self.cfg.N_max, 10))

    @property
    def solver(self) -> StageOSQP:
        """The ADMM solver on the stage-wise factorization (built on first use when the
        candidates run on the interior-point solver)."""
        if self._admm is None:
            self._admm = self._build_admm()
        return self._admm

    @property
    def terminal_bounds(self) -> tuple:
        """(t_lb, t_ub) of the terminal set rows now."""
        return self._bounds[2], self._bounds[3]

    @property
    def admm(self) -> StageOSQP | None:
        """The ADMM solver if it exists (inner "admm", or built by a use of ``solver``)."""
        return self._admm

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
        if c_seq is not None:
            self._c[j:] = c_seq
        if self._admm is not None:
            self._admm.update_model(j + 1, F=self.stages.coupling_F(A_seq, B_seq))
        if self.ipm is not None:
            self.ipm.set_model(j, A_seq, B_seq, c_seq)

    def set_reference(self, x_ref, u_ref):
        self.x_ref, self.u_ref = np.asarray(x_ref, float), np.asarray(u_ref, float)
        if self._admm is not None:
            P, q, Pt, qt, const, const_t = self.stages.cost(self.Q, self.R, self.QN, self.x_ref, self.u_ref)
            self._admm.update_vectors(q=q, qt=qt, const=const, const_t=const_t)
        if self.ipm is not None:
            self.ipm.set_reference(self.x_ref, self.u_ref)

    def set_state_weights(self, Q):
        """Stage weights of the states, Q (nx, nx) or (N_max+1, nx, nx) for stages 0..N_max (a
        candidate N uses stages 0..N-1 and QN at N). On the interior-point path new cost vectors
        only; the ADMM factorization depends on them and is built anew on its next use."""
        self.Q = np.asarray(Q, float)
        if self.ipm is not None:
            self.ipm.set_state_weights(self.Q)
        if self._admm is not None:
            self._admm = self._build_admm() if self.cfg.inner == "admm" else None

    def set_state_bounds(self, g_lb=None, g_ub=None):
        """Bounds of the state rows G for stages 1..N_max ((ng,) or (N_max, ng); None = unbounded),
        e.g. an altitude floor that follows another controller's plan. Refactors only if a
        row changes between equality/inequality/free (its rho changes, as in OSQP)."""
        u_lb, u_ub, t_lb, t_ub = self._bounds
        self._g = (g_lb, g_ub)
        if self._admm is not None:
            l, u, lt, ut = self.stages.local_bounds(u_lb, u_ub, g_lb, g_ub, t_lb, t_ub)
            self._admm.update_vectors(l=l, u=u, lt=lt, ut=ut)
        if self.ipm is not None:
            self.ipm.set_bounds(u_lb, u_ub, g_lb, g_ub, t_lb, t_ub)

    def set_terminal_bounds(self, t_lb, t_ub):
        """New bounds (nT,) of the terminal set rows T, e.g. a rendezvous box kept on the near
        side of the target."""
        u_lb, u_ub, _, _ = self._bounds
        self._bounds = (u_lb, u_ub, np.asarray(t_lb, float), np.asarray(t_ub, float))
        if self._admm is not None:
            l, u, lt, ut = self.stages.local_bounds(u_lb, u_ub, self._g[0], self._g[1], t_lb, t_ub)
            self._admm.update_vectors(l=l, u=u, lt=lt, ut=ut)
        if self.ipm is not None:
            self.ipm.set_terminal_bounds(t_lb, t_ub)

    def reset(self):
        self.N_prev, self._prev, self._resume, self._grown = None, None, None, 0
        self._prev_cand, self._expected, self._open, self._complete = None, None, None, False

    # -------------------------------------------------------------- warm start
    def _rollout(self, x, k0, n):
        """LQR tail of n steps from state x at stage k0: (states 1..n, inputs 0..n-1)."""
        ks = np.minimum(np.arange(k0, k0 + n), self.cfg.N_max - 1)
        A, B, K = self._A[ks], self._B[ks], self.K
        xr = np.broadcast_to(self.x_ref, (n, self.nx)) if self.x_ref.ndim == 1 else \
            self.x_ref[np.minimum(ks, len(self.x_ref) - 1)]
        ur = np.broadcast_to(self.u_ref, (n, K.shape[0])) if self.u_ref.ndim == 1 else \
            self.u_ref[np.minimum(ks, len(self.u_ref) - 1)]
        # u = u_r - K (x - x_r): x+ = (A - B K) x + B (u_r + K x_r) + c, in the compiled recursion
        Acl = A - np.einsum("kij,jl->kil", B, K)
        w = np.einsum("kij,kj->ki", B, ur + xr @ K.T) + self._c[ks]
        X = _recursion(np.ascontiguousarray(Acl), np.ascontiguousarray(w), np.asarray(x, float))
        return X[1:], ur - (X[:-1] - xr) @ K.T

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

    def _warm_stretch(self, x0, N, ref):
        """Warm start for horizon N from this sample's solution at another horizon:
        the same manoeuvre stretched in time (samples k N_ref / N), multipliers alike."""
        N_ref, sol = ref
        L = self.stages.lay
        t_new = np.arange(N + 1) * (N_ref / N)
        t_ref = np.arange(N_ref + 1)
        w = interp_columns(sol.x[:N_ref], t_new[:N], t_ref[:N_ref])
        w = np.vstack([w, sol.x[N_ref:N_ref + 1]])
        w[0, L.xs()] = x0
        yl = np.vstack([interp_columns(sol.yl[:N_ref], t_new[:N], t_ref[:N_ref]), sol.yl[N_ref:N_ref + 1]])
        yc = interp_columns(sol.yc, t_new, t_ref)
        self.solver.warm_start(x=w, y=(yl, yc))

    # -------------------------------------------------------------- candidates
    def _evaluate(self, N, x0, trials, ref=None, time_left=0.0):
        """Value J_N + c N of horizon N (inf if infeasible or unsolved) and its candidate
        (with .X, .U); ref = (N_ref, candidate) of this sample to warm-start from."""
        t0 = time.perf_counter()
        if self.ipm is not None:
            if ref is not None:
                cand = self.ipm.solve(N, x0, stretch(ref[1].U, N), warm=(ref[1], 0))
            elif self._prev_cand is not None:
                cand = self.ipm.solve(N, x0, stretch(self._prev[1], N), warm=(self._prev_cand, 1))
            else:
                cand = self.ipm.solve(N, x0, self._rollout(x0, 0, N)[1])
            ok, obj, status, iters = cand.ok, cand.obj, cand.status, cand.iterations
        else:
            self.solver.set_horizon(N)
            if ref is None:
                self._warm(x0, N)
            else:
                self._warm_stretch(x0, N, ref)
            cand = self.solver.solve(time_limit=max(time_left, 1e-6))
            ok, status, iters = cand.ok, cand.status, cand.iterations
            obj = cand.obj + self.solver.data.constant(N) if ok else np.inf
            if ok:
                cand.X, cand.U, _ = self.stages.split(cand.x, N)
        v = obj + self.cfg.c * N if ok else np.inf
        trials.append(Trial(N, status, v, iters, time.perf_counter() - t0))
        return v, cand

    def _stage_cost(self, x0, u0) -> float:
        """l(x_0, u_0) of the tracking cost (the stage the next sample no longer pays)."""
        xr = self.x_ref if self.x_ref.ndim == 1 else self.x_ref[0]
        ur = self.u_ref if self.u_ref.ndim == 1 else self.u_ref[0]
        dx, du = x0 - xr, u0 - ur
        Q0 = self.Q if np.ndim(self.Q) == 2 else self.Q[0]
        return float(dx @ Q0 @ dx + du @ self.R @ du)

    # -------------------------------------------------------------- search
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
        if self._admm is not None:
            lc, uc = self.stages.coupling_bounds(x0, self._c)
            self._admm.update_vectors(lc=lc, uc=uc)
        if self.N_prev is None:
            if N_guess is None and self._resume is None:
                raise ValueError("VHMPC.step: first call needs N_guess (e.g. from initial_horizon)")
            N_hat = int(N_guess) if self._resume is None else self._resume
        else:
            N_hat = self.N_prev - 1
        N_hat = int(np.clip(N_hat, cfg.N_min, cfg.N_max))
        trials: list = []
        values: dict = {}
        best = (np.inf, None, None)
        short = [None, None]  # the longest horizon tried that falls short of the set with a flyable plan
        t_max = cfg.t_first if self._prev is None else cfg.t_max
        n_max = cfg.max_trials if self._prev is None and cfg.max_trials_first is None else (
            cfg.max_trials_first if self._prev is None else cfg.max_trials)
        budget = lambda: time.perf_counter() - t0 < t_max and len(trials) < n_max

        def consider(N):
            nonlocal best
            if N in values:
                return values[N]
            # neighbours start from the best plan of this sample, stretched to N
            # a trial may use what is left of the budget, but the first one always runs
            left = t_max - (time.perf_counter() - t0) if trials else t_max
            v, sol = self._evaluate(N, x0, trials, None if best[2] is None else (best[1], best[2]), left)
            values[N] = v
            if not np.isfinite(v) and getattr(sol, "flyable", False) and (short[0] is None or N > short[0]):
                short[:] = [N, sol]
            if v < best[0]:
                best = (v, N, sol)
            return v

        v_hat = consider(N_hat)
        # Feasibility first: grow the horizon until the terminal set is reachable.
        N = N_hat
        # without a previous plan there is nothing to fly meanwhile: the growth is bounded by the
        # time budget only, not by the trial count
        grow = budget if self._prev is not None else (lambda: time.perf_counter() - t0 < t_max)
        while not np.isfinite(v_hat) and N < cfg.N_max and grow():
            N = self._grow(N)
            v_hat = consider(N)
        complete = False
        if np.isfinite(v_hat):
            on_plan = (self._complete and len(trials) == 1 and self._expected is not None
                       and abs(v_hat - self._expected) <= cfg.on_plan_tol * cfg.c)
            if on_plan:
                complete = True
            else:
                # Fig 5.4: first towards shorter horizons if the value came out below the one expected
                # from the last plan (or there is none), else towards longer ones; a search that the
                # budget cut short goes on where it was improving
                first = self._open or (-1 if self._expected is None or v_hat <= self._expected else 1)
                # with an expected value the side it names is the only one tried, as in Fig 5.4 (a
                # shorter horizon that is worse although the value came out lower than expected
                # leaves N_hat the optimum); without one (a cold start) both sides are
                jumped, finished = False, True
                for d in (first,) if self._expected is not None and self._open is None else (first, -first):
                    improved, j, finished = self._walk(best[1], d, consider, budget)
                    jumped |= j
                    if improved or not finished:
                        break
                # a stride > 1 can step over the minimum: then end on a horizon whose neighbours are not better
                complete = finished and (not jumped or self._polish(consider, budget, lambda: best[1], values))
        self._complete = complete
        self._open = None if complete or best[1] is None else (int(np.sign(best[1] - N_hat)) or None)
        last_tried = trials[-1].N
        v, N, sol = best
        secs = time.perf_counter() - t0
        if sol is None:
            infeasible = all(t.status == PRIMAL_INFEASIBLE for t in trials)
            # infeasible only once N_max is: a budget spent growing the horizon proves nothing yet
            status = (PRIMAL_INFEASIBLE if last_tried >= cfg.N_max else SEARCH_UNFINISHED) if infeasible \
                else trials[-1].status
            self._prev_cand, self._expected, self._open, self._complete = None, None, None, False
            if infeasible:
                # the next sample resumes the growth of the horizon (from the old plan, if any)
                self.N_prev = None
                self._resume = self._grow(last_tried)
                if status == SEARCH_UNFINISHED and short[1] is not None:
                    # the longest horizon's plan gets as close to the set as it can: better flown (and
                    # the next warm start) than a plan made before the disturbance that moved the set
                    Ns, cand = short
                    bad = check_finite("plan", cand.X) or check_finite("u", cand.U)
                    if bad:  # never a command from a non-finite plan
                        self.reset()
                        return VHResult(SOLVER_ERROR, -1, None, None, None, np.inf, trials, secs, bad)
                    self._prev, self._prev_cand = (cand.X[1:], cand.U[1:], None, None), cand
                    return VHResult(status, Ns, cand.U[0].copy(), cand.X, cand.U, np.inf, trials, secs)
                if self._prev is not None and self._prev[1].shape[0] > 1 and status == SEARCH_UNFINISHED:
                    X, U, yl, yc = self._prev
                    self._prev = (X[1:], U[1:], None if yl is None else yl[1:], None if yc is None else yc[1:])
                else:
                    self._prev = None
            elif self._prev is not None and self._prev[1].shape[0] > 1:
                # out of budget, not infeasible: keep the old plan, one more sample on, for the next warm start
                X, U, yl, yc = self._prev
                self._prev = (X[1:], U[1:], None if yl is None else yl[1:], None if yc is None else yc[1:])
                # after an unfinished growth to feasibility there is no N_prev: the growth resumes
                # from self._resume (quad-boat-waves-gust, seed 1: a trial that did not converge there)
                if self.N_prev is not None:
                    self.N_prev -= 1
            else:
                self.N_prev, self._prev = None, None
                self._resume = self._grow(last_tried)
            return VHResult(status, -1, None, None, None, np.inf, trials, secs)
        X, U = sol.X, sol.U
        bad = check_finite("plan", X) or check_finite("u", U)
        if bad:  # never a command (a diverged iterate the termination test let through)
            self.reset()
            return VHResult(SOLVER_ERROR, -1, None, None, None, np.inf, trials, secs, bad)
        self.N_prev, self._resume, self._grown = N, None, 0
        # keep the plan shifted by one sample for the next warm start
        if self.ipm is not None:
            self._prev, self._prev_cand = (X[1:], U[1:], None, None), sol
        else:
            self._prev = (X[1:], U[1:], sol.yl[1:], sol.yc[1:])
        self._expected = v - self._stage_cost(x0, U[0]) - cfg.c
        return VHResult(SOLVED, N, U[0].copy(), X, U, v, trials, secs)

    def _grow(self, N: int) -> int:
        """The next horizon of a growth towards feasibility from N: N + max(2, N // 4), or with
        VHConfig.grow_step > 0 strides grow_step, 2 grow_step, 4 grow_step ... over the growth's
        candidates (of this sample and of the samples it resumes in)."""
        cfg = self.cfg
        if cfg.grow_step > 0:
            step = cfg.grow_step * 2 ** self._grown
            self._grown += 1
        else:
            step = max(2, N // 4)
        return int(min(cfg.N_max, N + step))

    def _polish(self, consider, budget, best_N, values) -> bool:
        """Unit steps to a horizon whose neighbours are not better (a stride > 1 can step over
        the minimum). False if the budget ran out first (the search is then unfinished)."""
        cfg = self.cfg
        while True:
            N0 = best_N()
            for n in (N0 - 1, N0 + 1):
                if cfg.N_min <= n <= cfg.N_max and n not in values:
                    if not budget():
                        return False
                    consider(n)
            if best_N() == N0:
                return True

    def _walk(self, N0, d, consider, budget):
        """From the best horizon N0 towards d (+1 longer, -1 shorter) while the value improves,
        the stride doubling after each improvement and halving after a miss (J_N + c N is convex
        in N, Prop. 1), down to unit steps. Returns (a horizon on that side was better, an
        improvement came from a stride > 1, the walk ended by itself rather than the budget)."""
        cfg = self.cfg
        best_N, best_v = N0, consider(N0)
        stride, growing, improved, jumped = 1, True, False, False
        while True:
            N = int(np.clip(best_N + d * stride, cfg.N_min, cfg.N_max))
            if N == best_N:
                v = np.inf
            elif not budget():
                return improved, jumped, False
            else:
                v = consider(N)
            if v < best_v:
                best_N, best_v, improved = N, v, True
                jumped |= stride > 1
                if growing:
                    stride *= 2
            elif stride == 1:
                return improved, jumped, True
            else:
                stride, growing = stride // 2, False
