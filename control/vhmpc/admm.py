"""OSQP's ADMM on the stage-wise KKT factorization (thesis 5.5-5.7).

Why not osqp itself: its Python API has no hook for the linear system, and
its AMD-ordered LDL' must be redone from scratch for every horizon. This
implements the same iteration (Ruiz scaling, rho/sigma/alpha, over-relaxation,
the unscaled primal/dual residual and duality-gap termination test with
eps_abs/eps_rel, primal/dual infeasibility certificates, adaptive rho) on the
forward-recursive factorization of ``kernels``, whose per-stage Schur
complements are kept so that a horizon change refactors only the stages past
min(N, N') and a model change from stage j only the stages from j. This file
holds the problem data, scaling and iterates; the factors and their packing are
in ``packing``; the whole solve loop (iterations in the stage-vectorized form of
``sweeps``, checks, infeasibility tests, adaptive-rho decision) runs compiled in
``loop``; ``kernels.admm_iterate`` is the iteration's reference form; optional
OSQP polishing in ``polish``.

Units are those of the QP; times in seconds.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from control.vhmpc import sweeps as sw
from control.vhmpc import kernels as kn
from control.vhmpc import loop as lp
from control.vhmpc.packing import FactorPacking
from control.vhmpc.scaling import RHO_MAX, RHO_MIN, _permute, rho_vector, ruiz, stage_ordering
from control.vhmpc.stage import StageData


SOLVED = "solved"
SOLVED_INACCURATE = "solved inaccurate"
PRIMAL_INFEASIBLE = "primal infeasible"
DUAL_INFEASIBLE = "dual infeasible"
MAX_ITER = "maximum iterations reached"
TIME_LIMIT = "time limit reached"
NON_CONVEX = "non convex"
_STATUS = {0: SOLVED, 1: PRIMAL_INFEASIBLE, 2: DUAL_INFEASIBLE, 3: TIME_LIMIT, 4: MAX_ITER}


@dataclass(frozen=True)
class ADMMSettings:
    """Defaults are osqp 1.1.3's. time_limit 0 = none (checked every check_termination iterations);
    polish: OSQP's solution polishing (control.vhmpc.polish) after a solved run."""

    rho: float = 0.1
    sigma: float = 1e-6
    alpha: float = 1.6
    eps_abs: float = 1e-3
    eps_rel: float = 1e-3
    eps_prim_inf: float = 1e-4
    eps_dual_inf: float = 1e-4
    max_iter: int = 4000
    check_termination: int = 25
    check_dualgap: bool = True
    scaling: int = 10
    adaptive_rho: bool = True
    adaptive_rho_interval: int = 50
    adaptive_rho_tolerance: float = 5.0
    time_limit: float = 0.0
    polish: bool = False
    delta: float = 1e-6  # polishing: regularization of the reduced KKT system
    polish_refine_iter: int = 3

    def __post_init__(self):
        if self.check_termination < 1:
            raise ValueError("check_termination must be >= 1")
        if not (self.rho > 0 and self.sigma > 0 and 0 < self.alpha < 2):
            raise ValueError(f"need rho > 0, sigma > 0, 0 < alpha < 2; got {self.rho}, {self.sigma}, {self.alpha}")


@dataclass
class StageSolution:
    """x: (N+1, nv) stage variables; yl (N+1, m), yc (N+1, nc) multipliers (OSQP sign
    convention); obj = 1/2 x'Px + q'x (without StageData constants)."""

    status: str
    N: int
    x: np.ndarray | None
    yl: np.ndarray | None
    yc: np.ndarray | None
    obj: float
    iterations: int
    solve_time: float
    prim_res: float
    dual_res: float
    rho: float
    polish_status: str = ""  # polish.POLISH_* when ADMMSettings.polish is set

    @property
    def ok(self) -> bool:
        return self.status == SOLVED


def _pattern(*arrays):
    mask = np.zeros(arrays[0].shape[1:], bool)
    for a in arrays:
        mask |= np.any(a != 0, axis=0)
    i, j = np.nonzero(mask)
    return mask, np.ascontiguousarray(i, np.int64), np.ascontiguousarray(j, np.int64)


class StageOSQP(FactorPacking):
    """OSQP on a StageData, for any horizon N <= N_max, with a horizon-extendable KKT factorization."""

    def __init__(self, data: StageData, settings: ADMMSettings = ADMMSettings(), N: int | None = None):
        self.data = data.copy()  # as given (user variable order)
        self.settings = settings
        self.rho = settings.rho
        self.perm = stage_ordering(data)
        self.iperm = np.argsort(self.perm)
        self._pd = d = _permute(self.data, self.perm)  # internal variable order
        K, nv, m, nc = d.K, d.nv, d.m, d.nc
        self.D, self.Dt, self.El, self.Elt, self.Ec, self.c = ruiz(d, settings.scaling) if settings.scaling else (
            np.ones((K, nv)), np.ones((K, nv)), np.ones((K, m)), np.ones((K, m)), np.ones((K, nc)), 1.0)
        self._masks = None
        self._scale_matrices(0)
        self._scale_vectors()
        z = lambda *s: np.zeros(s)
        self.Lint, self.WT, self.WTt = z(K, nv, nv), z(K, self.ecols.size, nv), z(self.ecols.size, nv)
        self.Lterm, self._H = z(nv, nv), z(nv, nv)
        self.Li, self.LiN, self.LiNT = z(K, nv, nv), z(nv, nv), z(nv, nv)
        self.x, self.xt, self.xp, self.b = z(K, nv), z(K, nv), z(K, nv), z(K, nv)
        self.zl, self.yl, self.ylp, self.ztl, self.tl = z(K, m), z(K, m), z(K, m), z(K, m), z(K, m)
        self.zc, self.yc, self.ycp, self.ztc, self.tc = z(K, nc), z(K, nc), z(K, nc), z(K, nc), z(K, nc)
        self._w = [z(K, nv), z(K, nv), z(K, m), z(K, nc), z(K, nv)]
        self._info = np.zeros(13)  # residuals (kernels.residuals) + proposed rho
        self._Lmask = None  # union nonzero patterns of the factors (grown as stages are factored)
        self._valid = 0  # interior stages with valid factors
        self._term = -1  # horizon of the valid terminal factor
        self.stages_factored = 0  # counter, for tests and measurements
        self._N = -1
        self.set_horizon(d.N_max if N is None else N)

    # ------------------------------------------------------------ data
    def _scale_matrices(self, k0: int, j: int = 0, fields=("P", "Pt", "C", "Ct", "E", "F")):
        """Scaled matrices of stages (coupling blocks) j.. and invalidate the factors from k0."""
        d, D, Dt, c = self._pd, self.D, self.Dt, self.c
        sl = slice(j, d.K)
        if j == 0 or not hasattr(self, "Ps"):
            j, sl = 0, slice(0, d.K)
            fields = ("P", "Pt", "C", "Ct", "E", "F")
            z = np.zeros_like
            self.Ps, self.Pts, self.Cs, self.Cts = z(d.P), z(d.P), z(d.C), z(d.C)
            self.Es, self.Ets, self.F = z(d.E), z(d.E), z(d.F)
        Ds, Dts = D[sl], Dt[sl]
        if "P" in fields:
            self.Ps[sl] = c * d.P[sl] * Ds[:, :, None] * Ds[:, None, :]
        if "Pt" in fields:
            self.Pts[sl] = c * d.Pt[sl] * Dts[:, :, None] * Dts[:, None, :]
        if "C" in fields:
            self.Cs[sl] = d.C[sl] * self.El[sl, :, None] * Ds[:, None, :]
        if "Ct" in fields:
            self.Cts[sl] = d.Ct[sl] * self.Elt[sl, :, None] * Dts[:, None, :]
        if "E" in fields:
            self.Es[sl] = d.E[sl] * self.Ec[sl, :, None] * Ds[:, None, :]
            self.Ets[sl] = d.E[sl] * self.Ec[sl, :, None] * Dts[:, None, :]
        f0 = max(j, 1)
        if "F" in fields:
            self.F[f0:] = d.F[f0:] * self.Ec[f0:, :, None] * D[f0 - 1:-1, None, :]
        groups = [(("P", "Pt"), (self.Ps, self.Pts)), (("C", "Ct"), (self.Cs, self.Cts)), (("E",), (self.Es, self.Ets)),
                  (("F",), (self.F,))]
        grown = j == 0 or any(np.any(_pattern(*(m[sl] for m in arrs))[0] & ~old)
                              for (names, arrs), old in zip(groups, self._masks) if set(names) & set(fields))
        if grown:
            # (re)build the union patterns and the value arrays of all stages
            full = ((self.Ps, self.Pts), (self.Cs, self.Cts), (self.Es, self.Ets), (self.F,))
            pats = [_pattern(*m) for m in full]
            self._masks = [p[0] for p in pats]
            (_, self.Ppi, self.Ppj), (_, self.Cpi, self.Cpj), (emask, self.Epi, self.Epj), (_, self.Fpi, self.Fpj) = pats
            ecols = np.flatnonzero(emask.any(axis=0))
            if hasattr(self, "ecols") and not np.array_equal(ecols, self.ecols):
                self.WT = np.zeros((d.K, ecols.size, d.nv))
                self.WTt = np.zeros((ecols.size, d.nv))
                k0 = 0
            self.ecols = np.ascontiguousarray(ecols, np.int64)
            j, sl = 0, slice(0, d.K)
            self.Pvi, self.Pvt = self.Ps[:, self.Ppi, self.Ppj], self.Pts[:, self.Ppi, self.Ppj]
            self.Cvi, self.Cvt = self.Cs[:, self.Cpi, self.Cpj], self.Cts[:, self.Cpi, self.Cpj]
            self.Evi, self.Evt = self.Es[:, self.Epi, self.Epj], self.Ets[:, self.Epi, self.Epj]
            self.Fv = np.ascontiguousarray(self.F[:, self.Fpi, self.Fpj])
            self.Pc, self.Cc, self.E = self.Ps.copy(), self.Cs.copy(), self.Es.copy()
            self.Pv, self.Cv, self.Ev = self.Pvi.copy(), self.Cvi.copy(), self.Evi.copy()
            self.Dc = D.copy()  # variable scaling of the current roles
        else:
            # values on the union patterns, for the per-iteration products
            if "P" in fields or "Pt" in fields:
                self.Pvi[sl], self.Pvt[sl] = self.Ps[sl][:, self.Ppi, self.Ppj], self.Pts[sl][:, self.Ppi, self.Ppj]
                self.Pc[sl], self.Pv[sl] = self.Ps[sl], self.Pvi[sl]
            if "C" in fields or "Ct" in fields:
                self.Cvi[sl], self.Cvt[sl] = self.Cs[sl][:, self.Cpi, self.Cpj], self.Cts[sl][:, self.Cpi, self.Cpj]
                self.Cc[sl], self.Cv[sl] = self.Cs[sl], self.Cvi[sl]
            if "E" in fields:
                self.Evi[sl], self.Evt[sl] = self.Es[sl][:, self.Epi, self.Epj], self.Ets[sl][:, self.Epi, self.Epj]
                self.E[sl], self.Ev[sl] = self.Es[sl], self.Evi[sl]
            if "F" in fields:
                self.Fv[f0:] = self.F[f0:][:, self.Fpi, self.Fpj]
            self.Dc[sl] = D[sl]
        N = getattr(self, "_N", -1)
        if N >= j:
            self.Pc[N], self.Cc[N], self.Pv[N], self.Cv[N] = self.Pts[N], self.Cts[N], self.Pvt[N], self.Cvt[N]
            self.E[N], self.Ev[N], self.Dc[N] = self.Ets[N], self.Evt[N], self.Dt[N]
        self._invalidate(k0)

    def _scale_vectors(self):
        d, c = self._pd, self.c
        self.qs, self.qts = c * d.q * self.D, c * d.qt * self.Dt
        self.ls, self.us = d.l * self.El, d.u * self.El
        self.lts, self.uts = d.lt * self.Elt, d.ut * self.Elt
        self.lcs, self.ucs = d.lc * self.Ec, d.uc * self.Ec
        self._set_rho_vectors(self.rho)
        self.qc, self.lo, self.up = self.qs.copy(), self.ls.copy(), self.us.copy()
        if getattr(self, "_N", -1) >= 0:
            N = self._N
            self.qc[N], self.lo[N], self.up[N], self.rl[N] = self.qts[N], self.lts[N], self.uts[N], self.rlt[N]

    def _set_rho_vectors(self, rho):
        rli, rlt = rho_vector(self.ls, self.us, rho), rho_vector(self.lts, self.uts, rho)
        rc = rho_vector(self.lcs, self.ucs, rho)
        old = getattr(self, "rli", None)
        if old is not None:
            changed = np.flatnonzero(np.any(old != rli, axis=1) | np.any(self.rlt != rlt, axis=1)
                                     | np.any(self.rc != rc, axis=1))
            if changed.size:
                # coupling block j enters the pivot of stage j - 1
                self._invalidate(max(int(changed[0]) - 1, 0))
        self.rli, self.rlt, self.rc = rli, rlt, np.ascontiguousarray(rc)
        self.rl = rli.copy()
        if getattr(self, "_N", -1) >= 0:
            self.rl[self._N] = rlt[self._N]

    def _invalidate(self, k: int):
        self._valid = min(getattr(self, "_valid", 0), max(k, 0))
        self._term = -1

    def update_vectors(self, q=None, qt=None, l=None, u=None, lt=None, ut=None, lc=None, uc=None, const=None,
                       const_t=None):
        """Replace (K, ...) vectors of the raw data; refactors only if a row changes between
        equality/inequality/free (which changes its rho, as in OSQP)."""
        d = self.data
        for name, v in dict(q=q, qt=qt, l=l, u=u, lt=lt, ut=ut, lc=lc, uc=uc, const=const, const_t=const_t).items():
            if v is not None:
                v = np.asarray(v, float)
                if v.shape != getattr(d, name).shape:
                    raise ValueError(f"update_vectors: {name} must have shape {getattr(d, name).shape}, got {v.shape}")
                setattr(d, name, v.copy())
        if np.any(d.l > d.u) or np.any(d.lt > d.ut) or np.any(d.lc > d.uc):
            raise ValueError("update_vectors: a lower bound exceeds its upper bound")
        pd = self._pd
        pd.q, pd.qt = d.q[:, self.perm], d.qt[:, self.perm]
        pd.l, pd.u, pd.lt, pd.ut, pd.lc, pd.uc = d.l, d.u, d.lt, d.ut, d.lc, d.uc
        pd.const, pd.const_t = d.const, d.const_t
        if q is None and qt is None and l is None and u is None and lt is None and ut is None:
            # the MPC's per-sample update (x0 and affine terms in the coupling rows): rescale only those
            self.lcs, self.ucs = d.lc * self.Ec, d.uc * self.Ec
            rc = rho_vector(self.lcs, self.ucs, self.rho)
            changed = np.flatnonzero(np.any(rc != self.rc, axis=1))
            if changed.size:
                self._invalidate(max(int(changed[0]) - 1, 0))  # coupling block j enters the pivot of j - 1
                self.rc = np.ascontiguousarray(rc)
            return
        self._scale_vectors()

    def update_model(self, from_stage: int, P=None, Pt=None, C=None, Ct=None, E=None, F=None):
        """Replace matrices of stages from_stage..N_max (arrays of shape (K - from_stage, ...)).

        F[j] couples w_{j-1} into the rows of block j, so F from block j changes
        the pivot of stage j - 1. Only the factors from the first affected stage on are redone.
        """
        d = self.data
        j = int(from_stage)
        if not 0 <= j < d.K:
            raise ValueError(f"update_model: from_stage {j} outside 0..{d.K - 1}")
        first = j
        for name, v in dict(P=P, Pt=Pt, C=C, Ct=Ct, E=E, F=F).items():
            if v is None:
                continue
            v = np.asarray(v, float)
            want = getattr(d, name)[j:].shape
            if v.shape != want:
                raise ValueError(f"update_model: {name} must have shape {want}, got {v.shape}")
            getattr(d, name)[j:] = v
            if name in ("E", "F"):
                first = min(first, max(j - 1, 0))
        p, pd, s = self.perm, self._pd, slice(j, d.K)
        given = [n for n, v in dict(P=P, Pt=Pt, C=C, Ct=Ct, E=E, F=F).items() if v is not None]
        for name in given:
            src = getattr(d, name)[s]
            getattr(pd, name)[s] = src[:, p][:, :, p] if name in ("P", "Pt") else src[:, :, p]
        if given:
            self._scale_matrices(first, j, tuple(given))

    # ------------------------------------------------------------ horizon
    @property
    def N(self) -> int:
        return self._N

    def set_horizon(self, N: int):
        """Make stage N the terminal one (O(1) data moves; the factor is updated lazily)."""
        d = self.data
        if not 1 <= N <= d.N_max:
            raise ValueError(f"horizon N={N} outside 1..{d.N_max}")
        old = self._N
        if old == N:
            return
        if old >= 0:
            self.Pc[old], self.Cc[old], self.qc[old] = self.Ps[old], self.Cs[old], self.qs[old]
            self.Pv[old], self.Cv[old] = self.Pvi[old], self.Cvi[old]
            self.E[old], self.Ev[old], self.Dc[old] = self.Es[old], self.Evi[old], self.D[old]
            self.lo[old], self.up[old], self.rl[old] = self.ls[old], self.us[old], self.rli[old]
        self.Pc[N], self.Cc[N], self.qc[N] = self.Pts[N], self.Cts[N], self.qts[N]
        self.Pv[N], self.Cv[N] = self.Pvt[N], self.Cvt[N]
        self.E[N], self.Ev[N], self.Dc[N] = self.Ets[N], self.Evt[N], self.Dt[N]
        self.lo[N], self.up[N], self.rl[N] = self.lts[N], self.uts[N], self.rlt[N]
        self._N = N

    # ------------------------------------------------------------ iterates
    def warm_start(self, x=None, y=None):
        """x: (>= N+1, nv) unscaled stage variables (z is set to A x as OSQP does);
        y: (yl, yc) unscaled multipliers, each (>= N+1, ...)."""
        N1 = self._N + 1
        if x is not None:
            x = np.asarray(x, float)
            if x.ndim != 2 or x.shape[0] < N1 or x.shape[1] != self.data.nv:
                raise ValueError(f"warm_start: x must be ({N1}, {self.data.nv}), got {x.shape}")
            self.x[:N1] = x[:N1][:, self.perm] / self.Dc[:N1]
            self.x[N1 - 1, ~self._pd.tmask] = 0.0
            kn.a_mul(self._N, self.Cv, self.Cpi, self.Cpj, self.Ev, self.Epi, self.Epj, self.Fv, self.Fpi,
                     self.Fpj, self.x, self.zl, self.zc)
        if y is not None:
            yl, yc = (np.asarray(a, float) for a in y)
            self.yl[:N1] = self.c * yl[:N1] / self._elc()[:N1]
            self.yc[:N1] = self.c * yc[:N1] / self.Ec[:N1]

    def _elc(self):
        el = self.El.copy()
        el[self._N] = self.Elt[self._N]
        return el

    def cold_start(self):
        for a in (self.x, self.zl, self.zc, self.yl, self.yc):
            a[:] = 0.0

    def _set_rho(self, rho):
        self.rho = float(np.clip(rho, RHO_MIN, RHO_MAX))
        self._set_rho_vectors(self.rho)
        self._invalidate(0)

    def _args(self):
        return (self.Pv, self.qc, self.Cv, self.Cpi, self.Cpj, self.Ev, self.Epi, self.Epj, self.Fv, self.Fpi, self.Fpj)

    def solve(self, time_limit: float | None = None) -> StageSolution:
        """Run OSQP's ADMM from the current iterate (the whole loop in ``loop.run``).
        time_limit (s) overrides the setting for this call (checked every
        check_termination iterations)."""
        st = self.settings
        t0 = time.perf_counter()
        limit = st.time_limit if time_limit is None else time_limit
        N = self._N
        self.factorize()
        el = self._elc()
        info = self._info
        it = 0
        while True:
            code, it = lp.run(N, it, st.max_iter, st.check_termination, st.sigma, st.alpha, self.c, st.eps_abs,
                              st.eps_rel, st.eps_prim_inf, st.eps_dual_inf, st.check_dualgap, st.adaptive_rho,
                              st.adaptive_rho_interval, st.adaptive_rho_tolerance, self.rho, t0, float(limit),
                              self.Pv, self.Ppi, self.Ppj, *self._args()[1:], self.lo, self.up, self.rl, self.lcs,
                              self.ucs, self.rc, self.Dc, el, self.Ec, *self._fargs, self.x, self.zl, self.zc,
                              self.yl, self.yc, info)
            if code != lp.NEW_RHO:
                break
            self._set_rho(info[12])
            self.factorize()
        status = _STATUS[code]
        if status in (MAX_ITER, TIME_LIMIT) and self._converged(info, 10.0):
            status = SOLVED_INACCURATE
        ok = status in (SOLVED, SOLVED_INACCURATE)
        N1 = N + 1
        x = (self.x[:N1] * self.Dc[:N1])[:, self.iperm] if ok else None
        yl = self.yl[:N1] * el[:N1] / self.c if ok else None
        yc = self.yc[:N1] * self.Ec[:N1] / self.c if ok else None
        obj = float(info[11]) if ok else (np.inf if status == PRIMAL_INFEASIBLE else np.nan)
        sol = StageSolution(status, N, x, yl, yc, obj, it, 0.0, float(info[0]), float(info[3]), self.rho)
        if ok and st.polish:
            from control.vhmpc.polish import polish  # polish builds on StageOSQP: imported late
            sol = polish(self, sol, st.delta, st.polish_refine_iter)
        sol.solve_time = time.perf_counter() - t0
        return sol

    def _problem_t(self):
        """Transposed problem data of ``sweeps.admm_iterate`` (constant until rho or the horizon changes)."""
        _, qc, Cc, Cpi, Cpj, E, Epi, Epj, F, Fpi, Fpj = self._args()
        q, C, Et, Ft, lo, up, rl, rli, lc, uc, rc, rci = sw.problem_t(
            self._N, qc, Cc, E, F, self.lo, self.up, self.rl, 1.0 / self.rl, self.lcs, self.ucs, self.rc, 1.0 / self.rc)
        return q, C, Cpi, Cpj, Et, Epi, Epj, Ft, Fpi, Fpj, lo, up, rl, rli, lc, uc, rc, rci

    def _converged(self, info, f):
        st = self.settings
        ea, er = st.eps_abs * f, st.eps_rel * f
        ok = info[0] <= ea + er * max(info[1], info[2]) and info[3] <= ea + er * max(info[4], info[5], info[6])
        if ok and st.check_dualgap:
            ok = abs(info[7]) <= ea + er * info[8]
        return bool(ok)
