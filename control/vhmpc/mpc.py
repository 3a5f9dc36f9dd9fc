"""The landing-MPC QP of ``control.qp`` (thesis 4.7/4.9/4.12) in stage form,
for every horizon up to N_max at once, plus an optional hard terminal set
T x_N in [t_lb, t_ub] (the VH-MPC rendezvous set, 5.3).

Stage k: w_k = [x_k, s_k, u_k] (states, slacks of the soft state rows, inputs);
local rows [u box | hard rows | soft lower | soft upper | s >= 0 | terminal set];
coupling block 0: x_0 = x(0); block j >= 1: x_j - A_{j-1} x_{j-1} - B_{j-1} u_{j-1} = c_{j-1}.
The terminal version of a stage has no inputs (padding) and the terminal rows.
Costs exactly as control.qp (P = 2Q, slack penalty rho1' s + rho2 |s|^2).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from control.qp.problem import _stagewise
from control.vhmpc.stage import StageData


# One broadcast rule for stage data in both QP builders.
_per_stage = _stagewise


@dataclass(frozen=True)
class MPCLayout:
    nx: int
    nu: int
    nh: int
    ns: int
    nT: int

    @property
    def nv(self) -> int:
        return self.nx + self.ns + self.nu

    @property
    def m(self) -> int:
        return self.nu + self.nh + 3 * self.ns + self.nT

    def xs(self) -> slice:
        return slice(0, self.nx)

    def ss(self) -> slice:
        return slice(self.nx, self.nx + self.ns)

    def us(self) -> slice:
        return slice(self.nx + self.ns, self.nv)


class MPCStages:
    """Builds and updates the StageData of a linear MPC for horizons 1..N_max.

    G (ng, nx) state rows with ``soft`` mask, bounds g_lb/g_ub for stages 1..N_max
    ((ng,) or (N_max, ng)); T (nT, nx) hard terminal rows with t_lb/t_ub.
    """

    def __init__(self, N_max: int, nx: int, nu: int, G=None, soft=None, T=None, slack_l1=1e3, slack_l2=1.0):
        if N_max < 1:
            raise ValueError(f"N_max must be >= 1, got {N_max}")
        G = np.zeros((0, nx)) if G is None else np.atleast_2d(np.asarray(G, float))
        soft = np.zeros(G.shape[0], bool) if soft is None else np.asarray(soft, bool)
        T = np.zeros((0, nx)) if T is None else np.atleast_2d(np.asarray(T, float))
        if G.shape[1] != nx or T.shape[1] != nx or soft.shape != (G.shape[0],):
            raise ValueError("MPCStages: G and T need nx columns and soft one entry per G row")
        self.N_max, self.G, self.soft, self.T = N_max, G, soft, T
        self.Gh, self.Gs = G[~soft], G[soft]
        self.lay = MPCLayout(nx, nu, self.Gh.shape[0], self.Gs.shape[0], T.shape[0])
        self.rho1 = np.broadcast_to(np.asarray(slack_l1, float), (self.lay.ns,)).copy()
        self.rho2 = np.broadcast_to(np.asarray(slack_l2, float), (self.lay.ns,)).copy()

    # -------------------------------------------------------------- pieces
    def coupling_F(self, A, B, n=None) -> np.ndarray:
        """F blocks (n, nx, nv) of the dynamics rows for stages given by A, B ((n, nx, nx), (n, nx, nu))."""
        L = self.lay
        A = np.asarray(A, float)
        B = np.asarray(B, float)
        n = A.shape[0] if n is None else n
        As = _per_stage(A, n, (L.nx, L.nx), "A")
        Bs = _per_stage(B, n, (L.nx, L.nu), "B")
        F = np.zeros((n, L.nx, L.nv))
        F[:, :, L.xs()] = -As
        F[:, :, L.us()] = -Bs
        return F

    def cost(self, Q, R, QN, x_ref=None, u_ref=None):
        """(P, q, Pt, qt, const, const_t) for all K = N_max + 1 stages."""
        L, K, Nm = self.lay, self.N_max + 1, self.N_max
        Qs = _per_stage(Q, K, (L.nx, L.nx), "Q")
        R = np.asarray(R, float)
        QN = np.asarray(QN, float)
        xr = _per_stage(np.zeros(L.nx) if x_ref is None else x_ref, K, (L.nx,), "x_ref")
        ur = _per_stage(np.zeros(L.nu) if u_ref is None else u_ref, K, (L.nu,), "u_ref") if (
            u_ref is None or np.ndim(u_ref) == 1) else np.vstack([_per_stage(u_ref, Nm, (L.nu,), "u_ref"),
                                                                  np.zeros((1, L.nu))])
        P = np.zeros((K, L.nv, L.nv))
        P[:, L.xs(), L.xs()] = 2 * Qs
        P[:, L.ss(), L.ss()] = np.diag(2 * self.rho2)
        P[:, L.us(), L.us()] = 2 * R
        Pt = np.zeros_like(P)
        Pt[:, L.xs(), L.xs()] = 2 * QN
        Pt[:, L.ss(), L.ss()] = np.diag(2 * self.rho2)
        q = np.zeros((K, L.nv))
        q[:, L.xs()] = -2 * np.einsum("kij,kj->ki", Qs, xr)
        q[:, L.ss()] = self.rho1
        q[:, L.us()] = -2 * ur @ R.T
        qt = np.zeros_like(q)
        qt[:, L.xs()] = -2 * xr @ QN.T
        qt[:, L.ss()] = self.rho1
        const = np.einsum("ki,kij,kj->k", xr, Qs, xr) + np.einsum("ki,ij,kj->k", ur, R, ur)
        const_t = np.einsum("ki,ij,kj->k", xr, QN, xr)
        return P, q, Pt, qt, const, const_t

    def local_matrices(self):
        L, K = self.lay, self.N_max + 1
        C = np.zeros((L.m, L.nv))
        o = 0
        C[o:o + L.nu, L.us()] = np.eye(L.nu)
        o += L.nu
        C[o:o + L.nh, L.xs()] = self.Gh
        o += L.nh
        for sign in (1.0, -1.0):
            C[o:o + L.ns, L.xs()] = self.Gs
            C[o:o + L.ns, L.ss()] = sign * np.eye(L.ns)
            o += L.ns
        C[o:o + L.ns, L.ss()] = np.eye(L.ns)
        o += L.ns
        Ct = C.copy()
        Ct[: L.nu] = 0.0
        Ct[o:o + L.nT, L.xs()] = self.T
        return np.broadcast_to(C, (K,) + C.shape).copy(), np.broadcast_to(Ct, (K,) + Ct.shape).copy()

    def local_bounds(self, u_lb, u_ub, g_lb=None, g_ub=None, t_lb=None, t_ub=None):
        """(l, u, lt, ut) (K, m). g bounds for stages 1..N_max; stage 0's state rows are free, s_0 = 0."""
        L, K, Nm = self.lay, self.N_max + 1, self.N_max
        ng = self.G.shape[0]
        ulb = _per_stage(u_lb, Nm, (L.nu,), "u_lb")
        uub = _per_stage(u_ub, Nm, (L.nu,), "u_ub")
        glb = _per_stage(np.full(ng, -np.inf) if g_lb is None else g_lb, Nm, (ng,), "g_lb")
        gub = _per_stage(np.full(ng, np.inf) if g_ub is None else g_ub, Nm, (ng,), "g_ub")
        glb = np.vstack([np.full((1, ng), -np.inf), glb])
        gub = np.vstack([np.full((1, ng), np.inf), gub])
        tlb = np.broadcast_to(np.full(L.nT, -np.inf) if t_lb is None else np.asarray(t_lb, float), (K, L.nT))
        tub = np.broadcast_to(np.full(L.nT, np.inf) if t_ub is None else np.asarray(t_ub, float), (K, L.nT))
        hi, si = np.flatnonzero(~self.soft), np.flatnonzero(self.soft)
        inf = np.full((K, L.ns), np.inf)
        s_hi = inf.copy()
        s_hi[0] = 0.0
        st_l = np.hstack([glb[:, hi], glb[:, si], -inf, np.zeros((K, L.ns))])
        st_u = np.hstack([gub[:, hi], inf, gub[:, si], s_hi])
        pad_u = np.full((K, L.nu), np.inf)
        pad_T = np.full((K, L.nT), np.inf)
        l = np.hstack([np.vstack([ulb, -np.ones((1, L.nu)) * np.inf]), st_l, -pad_T])
        u = np.hstack([np.vstack([uub, np.ones((1, L.nu)) * np.inf]), st_u, pad_T])
        lt = np.hstack([-pad_u, st_l, tlb])
        ut = np.hstack([pad_u, st_u, tub])
        return l, u, lt, ut

    def coupling_bounds(self, x0, c=None):
        L = self.lay
        x0 = np.asarray(x0, float)
        if x0.shape != (L.nx,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be a finite ({L.nx},) vector, got {x0}")
        cs = _per_stage(np.zeros(L.nx) if c is None else c, self.N_max, (L.nx,), "c")
        lc = np.vstack([x0, cs])
        return lc, lc.copy()

    def build(self, A, B, Q, R, QN, x0, x_ref=None, u_ref=None, c=None, u_lb=None, u_ub=None, g_lb=None, g_ub=None,
              t_lb=None, t_ub=None) -> StageData:
        L, K = self.lay, self.N_max + 1
        inf = np.full(L.nu, np.inf)
        P, q, Pt, qt, const, const_t = self.cost(Q, R, QN, x_ref, u_ref)
        C, Ct = self.local_matrices()
        l, u, lt, ut = self.local_bounds(-inf if u_lb is None else u_lb, inf if u_ub is None else u_ub, g_lb, g_ub,
                                         t_lb, t_ub)
        E = np.zeros((K, L.nx, L.nv))
        E[:, :, L.xs()] = np.eye(L.nx)
        F = np.zeros_like(E)
        F[1:] = self.coupling_F(_per_stage(A, self.N_max, (L.nx, L.nx), "A"),
                                _per_stage(B, self.N_max, (L.nx, L.nu), "B"))
        lc, uc = self.coupling_bounds(x0, c)
        tmask = np.zeros(L.nv, bool)
        tmask[: L.nx + L.ns] = True
        tmask_rows = np.ones(L.m, bool)
        tmask_rows[: L.nu] = False
        return StageData(P, q, C, l, u, Pt, qt, Ct, lt, ut, E, F, lc, uc, tmask, tmask_rows, const, const_t)

    def split(self, w: np.ndarray, N: int):
        """(X (N+1, nx), U (N, nu), S (N+1, ns)) from stage variables."""
        L = self.lay
        return w[: N + 1, L.xs()].copy(), w[:N, L.us()].copy(), w[: N + 1, L.ss()].copy()

    def join(self, X, U, S=None) -> np.ndarray:
        L = self.lay
        N = U.shape[0]
        w = np.zeros((N + 1, L.nv))
        w[:, L.xs()] = X
        w[:N, L.us()] = U
        if S is not None:
            w[:, L.ss()] = S
        return w
