"""Sparse, stage-ordered QP of a linear MPC (thesis 4.7/4.9/4.12), in OSQP form

    minimize 1/2 z' P z + q' z   subject to   l <= A z <= u.

Variables (stage-ordered, each stage block the same size so the layout can be
reused by a stage-wise KKT factorization):

    z = [x_0, s_0, u_0 | x_1, s_1, u_1 | ... | x_{N-1}, s_{N-1}, u_{N-1} | x_N, s_N]

x_k states, u_k inputs, s_k >= 0 slacks of the soft state rows at stage k
(s_0 is fixed to 0: constraints are not imposed on the measured x_0).

Constraint rows: first x_0 = x0, then per stage k = 0..N-1

    x_{k+1} - A_k x_k - B_k u_k = c_k          (nx, dynamics; c_k an affine term, e.g. B_d d)
    u_lb_k <= u_k <= u_ub_k                     (nu, hard input box)
    g_lb_k <= G_h x_k <= g_ub_k                 (hard state rows)
    G_s x_k + s_k >= g_lb_k ; G_s x_k - s_k <= g_ub_k ; s_k >= 0   (soft rows)

and the state rows of x_N. The cost is the thesis cost exactly (P = 2Q etc.):

    sum_k |x_k - xr_k|^2_{Q_k} + |u_k - ur_k|^2_R + |x_N - xr_N|^2_{QN}
      + sum_k rho1' s_k + rho2 |s_k|^2

With rho1 larger than the constraint multipliers, the l1 term makes the soft
constraints exact: the slacks are zero whenever the hard problem is feasible.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


def _stagewise(a, n_stages: int, shape: tuple[int, ...], name: str) -> np.ndarray:
    """Broadcast a constant or per-stage array to (n_stages, *shape)."""
    a = np.asarray(a, dtype=float)
    if a.shape == shape:
        return np.broadcast_to(a, (n_stages,) + shape).copy()
    if a.shape == (n_stages,) + shape:
        return a.copy()
    raise ValueError(f"{name}: expected shape {shape} or {(n_stages,) + shape}, got {a.shape}")


def _stage_view(a, n_stages: int, shape: tuple[int, ...], name: str) -> np.ndarray:
    """Like _stagewise, for read-only use: a per-stage array as itself, a constant one as a
    read-only broadcast view (no copy of N stages every sample)."""
    a = np.asarray(a, dtype=float)
    if a.shape == (n_stages,) + shape:
        return a
    if a.shape == shape:
        return np.broadcast_to(a, (n_stages,) + shape)
    raise ValueError(f"{name}: expected shape {shape} or {(n_stages,) + shape}, got {a.shape}")


@dataclass
class QPData:
    """A QP in OSQP form. P is the full symmetric matrix (use P_triu for OSQP)."""

    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    l: np.ndarray
    u: np.ndarray
    layout: "StageLayout"

    def P_triu(self) -> sp.csc_matrix:
        return sp.triu(self.P, format="csc")

    def objective(self, z: np.ndarray) -> float:
        return float(0.5 * z @ (self.P @ z) + self.q @ z)


@dataclass(frozen=True)
class StageLayout:
    """Index bookkeeping of the stage-ordered variables and rows."""

    N: int
    nx: int
    nu: int
    nh: int  # hard state rows
    ns: int  # soft state rows (= slacks per stage)

    @property
    def var_block(self) -> int:
        return self.nx + self.ns + self.nu

    @property
    def n_var(self) -> int:
        return self.N * self.var_block + self.nx + self.ns

    @property
    def row_block(self) -> int:
        return self.nx + self.nu + self.nh + 3 * self.ns

    @property
    def n_con(self) -> int:
        return self.nx + self.N * self.row_block + self.nh + 3 * self.ns

    def x(self, k: int) -> slice:
        o = k * self.var_block
        return slice(o, o + self.nx)

    def s(self, k: int) -> slice:
        o = k * self.var_block + self.nx
        return slice(o, o + self.ns)

    def u(self, k: int) -> slice:
        if not 0 <= k < self.N:
            raise IndexError(f"input stage {k} outside 0..{self.N - 1}")
        o = k * self.var_block + self.nx + self.ns
        return slice(o, o + self.nu)

    def split(self, z: np.ndarray):
        """(X (N+1, nx), U (N, nu), S (N+1, ns)) from a solution vector."""
        z = np.asarray(z)
        body = z[: self.N * self.var_block].reshape(self.N, self.var_block)
        tail = z[self.N * self.var_block:]
        X = np.vstack([body[:, : self.nx], tail[None, : self.nx]])
        S = np.vstack([body[:, self.nx: self.nx + self.ns], tail[None, self.nx:]])
        U = body[:, self.nx + self.ns:]
        return X, U, S

    def join(self, X: np.ndarray, U: np.ndarray, S: np.ndarray | None = None) -> np.ndarray:
        """Inverse of split (used for warm starts)."""
        if S is None:
            S = np.zeros((self.N + 1, self.ns))
        body = np.hstack([X[: self.N], S[: self.N], U])
        return np.concatenate([body.ravel(), X[self.N], S[self.N]])

    def dyn_rows(self, k: int) -> slice:
        o = self.nx + k * self.row_block
        return slice(o, o + self.nx)


class StageQP:
    """Builds P, q, A, l, u for a fixed horizon and constraint structure.

    The sparsity pattern is fixed at construction (from the union of the
    nonzeros of the given model matrices plus the full cost diagonal), so later
    value changes (time-varying dynamics, stage-varying weights) can be passed
    to OSQP as data-only updates. Values outside the pattern raise ValueError.
    """

    def __init__(self, N: int, nx: int, nu: int, G: np.ndarray | None = None, soft: np.ndarray | None = None,
                 A_pattern: np.ndarray | None = None, B_pattern: np.ndarray | None = None):
        if N < 1:
            raise ValueError(f"horizon N must be >= 1, got {N}")
        G = np.zeros((0, nx)) if G is None else np.atleast_2d(np.asarray(G, dtype=float))
        if G.shape[1] != nx:
            raise ValueError(f"state-constraint matrix G must have {nx} columns, got {G.shape}")
        soft = np.zeros(G.shape[0], bool) if soft is None else np.asarray(soft, bool)
        if soft.shape != (G.shape[0],):
            raise ValueError(f"soft mask must have {G.shape[0]} entries, got {soft.shape}")
        self.G, self.soft = G, soft
        self.Gh, self.Gs = G[~soft], G[soft]
        self.hard_idx, self.soft_idx = np.flatnonzero(~soft), np.flatnonzero(soft)
        self.lay = StageLayout(N, nx, nu, int((~soft).sum()), int(soft.sum()))
        self.A_mask = np.ones((nx, nx), bool) if A_pattern is None else np.asarray(A_pattern, bool)
        self.B_mask = np.ones((nx, nu), bool) if B_pattern is None else np.asarray(B_pattern, bool)
        self._build_A_structure()
        self._build_P_structure()

    # ------------------------------------------------------------ structure
    def _build_A_structure(self):
        L = self.lay
        nx, nu, nh, ns, N = L.nx, L.nu, L.nh, L.ns, L.N
        rows, cols = [], []
        const = []

        def add(r, c, v):
            rows.append(r)
            cols.append(c)
            const.append(v)

        def state_rows(r0, k):
            xo = k * L.var_block
            for i in range(nh):
                for j in np.flatnonzero(self.Gh[i]):
                    add(r0 + i, xo + j, self.Gh[i, j])
            so = xo + nx
            for i in range(ns):
                for j in np.flatnonzero(self.Gs[i]):
                    add(r0 + nh + i, xo + j, self.Gs[i, j])
                    add(r0 + nh + ns + i, xo + j, self.Gs[i, j])
                add(r0 + nh + i, so + i, 1.0)
                add(r0 + nh + ns + i, so + i, -1.0)
                add(r0 + nh + 2 * ns + i, so + i, 1.0)

        for i in range(nx):
            add(i, i, 1.0)
        ai, aj = np.nonzero(self.A_mask)
        bi, bj = np.nonzero(self.B_mask)
        self._nA, self._nB = ai.size, bi.size
        slot_pos = []
        for k in range(N):
            r0 = L.nx + k * L.row_block
            xo, uo, xn = k * L.var_block, k * L.var_block + nx + ns, (k + 1) * L.var_block
            for i in range(nx):
                add(r0 + i, xn + i, 1.0)
            slot_pos.append(len(rows))
            for i, j in zip(ai, aj):
                add(r0 + i, xo + j, 0.0)
            for i, j in zip(bi, bj):
                add(r0 + i, uo + j, 0.0)
            for i in range(nu):
                add(r0 + nx + i, uo + i, 1.0)
            state_rows(r0 + nx + nu, k)
        state_rows(L.nx + N * L.row_block, N)
        rows, cols, const = np.array(rows), np.array(cols), np.array(const)
        # Map COO entries to CSC data positions once; the pattern never changes.
        order = np.lexsort((rows, cols))
        self._A_rows, self._A_cols = rows[order], cols[order]
        inv = np.empty_like(order)
        inv[order] = np.arange(order.size)
        self._A_const = const[order]
        slot = np.concatenate([np.arange(p, p + self._nA + self._nB) for p in slot_pos]) if N else np.array([], int)
        self._A_slot_pos = inv[slot]
        self._A_indptr = np.searchsorted(self._A_cols, np.arange(L.n_var + 1))
        self._ai, self._aj, self._bi, self._bj = ai, aj, bi, bj

    def _build_P_structure(self):
        self._P_key = None  # pattern fixed on the first cost_matrix call

    def _P_pattern(self, Qs, R, QN):
        """Entries of P: union of the stage-cost nonzeros plus the full diagonal."""
        L = self.lay
        eye = lambda n: np.eye(n, dtype=bool)
        qm = np.any(Qs != 0, axis=0) | eye(L.nx)
        rm = (R != 0) | eye(L.nu)
        qnm = (QN != 0) | eye(L.nx)
        rows, cols = [], []
        qi, qj = np.nonzero(qm)
        ri, rj = np.nonzero(rm)
        base = np.arange(L.N)[:, None] * L.var_block
        so, uo = L.nx, L.nx + L.ns
        rows = np.hstack([base + qi, base + so + np.arange(L.ns), base + uo + ri]).ravel()
        cols = np.hstack([base + qj, base + so + np.arange(L.ns), base + uo + rj]).ravel()
        ni, nj = np.nonzero(qnm)
        t0 = L.N * L.var_block
        rows = np.concatenate([rows, t0 + ni, t0 + L.nx + np.arange(L.ns)])
        cols = np.concatenate([cols, t0 + nj, t0 + L.nx + np.arange(L.ns)])
        order = np.lexsort((rows, cols))
        self._P_masks = (qm, rm, qnm, (qi, qj), (ri, rj), (ni, nj))
        self._P_order = order
        self._P_rows = rows[order]
        self._P_indptr = np.searchsorted(cols[order], np.arange(L.n_var + 1))

    # ------------------------------------------------------------ values
    def constraint_matrix(self, A, B) -> sp.csc_matrix:
        L = self.lay
        As = _stagewise(A, L.N, (L.nx, L.nx), "A")
        Bs = _stagewise(B, L.N, (L.nx, L.nu), "B")
        if np.any(As[:, ~self.A_mask] != 0) or np.any(Bs[:, ~self.B_mask] != 0):
            raise ValueError("model matrices have nonzeros outside the fixed QP sparsity pattern")
        data = self._A_const.copy()
        vals = np.hstack([-As[:, self._ai, self._aj], -Bs[:, self._bi, self._bj]]).ravel()
        data[self._A_slot_pos] = vals
        return sp.csc_matrix((data, self._A_rows, self._A_indptr), shape=(L.n_con, L.n_var))

    def cost_matrix(self, Q, R, QN, rho2) -> sp.csc_matrix:
        """Full symmetric P (= 2 x the thesis weights) with a pattern fixed on first use."""
        L = self.lay
        Qs = _stagewise(Q, L.N, (L.nx, L.nx), "Q")
        R = np.asarray(R, dtype=float)
        QN = np.asarray(QN, dtype=float)
        rho2 = np.broadcast_to(np.asarray(rho2, dtype=float), (L.ns,))
        if self._P_key is None:
            self._P_pattern(Qs, R, QN)
            self._P_key = True
        qm, rm, qnm, (qi, qj), (ri, rj), (ni, nj) = self._P_masks
        if np.any(Qs[:, ~qm] != 0) or np.any(R[~rm] != 0) or np.any(QN[~qnm] != 0):
            raise ValueError("cost matrices have nonzeros outside the fixed QP sparsity pattern")
        body = np.hstack([2 * Qs[:, qi, qj], np.broadcast_to(2 * rho2, (L.N, L.ns)),
                          np.broadcast_to(2 * R[ri, rj], (L.N, ri.size))]).ravel()
        data = np.concatenate([body, 2 * QN[ni, nj], 2 * rho2])[self._P_order]
        return sp.csc_matrix((data, self._P_rows, self._P_indptr), shape=(L.n_var, L.n_var))

    def cost_vector(self, Q, R, QN, x_ref, u_ref, rho1) -> np.ndarray:
        L = self.lay
        Qs = _stagewise(Q, L.N, (L.nx, L.nx), "Q")
        xr = _stagewise(x_ref, L.N + 1, (L.nx,), "x_ref")
        ur = _stagewise(u_ref, L.N, (L.nu,), "u_ref")
        rho1 = np.broadcast_to(np.asarray(rho1, dtype=float), (L.ns,))
        qx = -2 * np.einsum("kij,kj->ki", Qs, xr[: L.N])
        qu = -2 * ur @ np.asarray(R, dtype=float).T
        body = np.hstack([qx, np.broadcast_to(rho1, (L.N, L.ns)), qu])
        return np.concatenate([body.ravel(), -2 * np.asarray(QN) @ xr[L.N], rho1])

    def bounds(self, x0, u_lb, u_ub, g_lb=None, g_ub=None, c=None):
        """Row bounds (l, u). g bounds apply to stages 1..N (shape (ng,) or (N, ng))."""
        L = self.lay
        ng = self.G.shape[0]
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (L.nx,):
            raise ValueError(f"x0 must have shape ({L.nx},), got {x0.shape}")
        c = _stagewise(np.zeros(L.nx) if c is None else c, L.N, (L.nx,), "c")
        ulb = _stagewise(u_lb, L.N, (L.nu,), "u_lb")
        uub = _stagewise(u_ub, L.N, (L.nu,), "u_ub")
        glb = _stagewise(np.full(ng, -np.inf) if g_lb is None else g_lb, L.N, (ng,), "g_lb")
        gub = _stagewise(np.full(ng, np.inf) if g_ub is None else g_ub, L.N, (ng,), "g_ub")
        # stage 0 state rows are free (x_0 is measured, s_0 pinned to 0)
        glb = np.vstack([np.full((1, ng), -np.inf), glb])
        gub = np.vstack([np.full((1, ng), np.inf), gub])
        hi, si = self.hard_idx, self.soft_idx
        inf = np.full((L.N + 1, L.ns), np.inf)
        zero = np.zeros((L.N + 1, L.ns))
        s_hi = np.vstack([np.zeros((1, L.ns)), inf[1:]])
        st_l = np.hstack([glb[:, hi], glb[:, si], -inf, zero])
        st_u = np.hstack([gub[:, hi], inf, gub[:, si], s_hi])
        lo = np.hstack([c, ulb, st_l[: L.N]])
        up = np.hstack([c, uub, st_u[: L.N]])
        l = np.concatenate([x0, lo.ravel(), st_l[L.N]])
        u = np.concatenate([x0, up.ravel(), st_u[L.N]])
        return l, u


def build_qp(A, B, N: int, x0, Q, R, QN, x_ref=None, u_ref=None, c=None, u_lb=None, u_ub=None,
             G=None, g_lb=None, g_ub=None, soft=None, slack_l1=1e3, slack_l2=1.0) -> QPData:
    """One-shot construction of the MPC QP (see module docstring).

    A, B, Q (stage 0..N-1), c may be constant or per-stage arrays; x_ref is
    (nx,) or (N+1, nx); u_ref, u_lb, u_ub are (nu,) or (N, nu); G (ng, nx)
    with g_lb/g_ub (ng,) or (N, ng) for stages 1..N and ``soft`` (ng,) bools.
    """
    A0 = np.asarray(A, dtype=float)
    B0 = np.asarray(B, dtype=float)
    nx = A0.shape[-1]
    nu = B0.shape[-1]
    A_pat = (A0 != 0) if A0.ndim == 2 else np.any(A0 != 0, axis=0)
    B_pat = (B0 != 0) if B0.ndim == 2 else np.any(B0 != 0, axis=0)
    sq = StageQP(N, nx, nu, G, soft, A_pat, B_pat)
    inf = np.full(nu, np.inf)
    x_ref = np.zeros(nx) if x_ref is None else x_ref
    u_ref = np.zeros(nu) if u_ref is None else u_ref
    P = sq.cost_matrix(Q, R, QN, slack_l2)
    q = sq.cost_vector(Q, R, QN, x_ref, u_ref, slack_l1)
    Acon = sq.constraint_matrix(A, B)
    l, u = sq.bounds(x0, -inf if u_lb is None else u_lb, inf if u_ub is None else u_ub, g_lb, g_ub, c)
    return QPData(P, q, Acon, l, u, sq.lay)


def stage_scales(sq: StageQP, x_scale, u_scale, slack_scale=None) -> tuple[np.ndarray, np.ndarray]:
    """Typical magnitudes (var_scale, con_scale) of every variable and row of the QP.

    x_scale (nx,), u_scale (nu,): typical size of each state and input in its
    own unit (e.g. 10 m, 5 m/s, 0.25 rad). A state row G_i x and its slack get
    max_j |G_ij| x_scale_j; dynamics rows get the scale of the state they define.
    slack_scale (scalar or (ns,)): typical slack size in its row's unit (default
    the row scale). For OSQPSolver's diagonal scaling (see there for why).
    """
    L = sq.lay
    xs = np.asarray(x_scale, float)
    us = np.asarray(u_scale, float)
    if xs.shape != (L.nx,) or us.shape != (L.nu,):
        raise ValueError(f"scales: x_scale must have {L.nx} and u_scale {L.nu} entries, got {xs.shape}, {us.shape}")
    if not (np.all(np.isfinite(xs)) and np.all(xs > 0) and np.all(np.isfinite(us)) and np.all(us > 0)):
        raise ValueError("scales: x_scale and u_scale must be finite and positive")
    gh = np.max(np.abs(sq.Gh) * xs, axis=1, initial=0.0)
    gs = np.max(np.abs(sq.Gs) * xs, axis=1, initial=0.0)
    if np.any(gh <= 0) or np.any(gs <= 0):
        raise ValueError("scales: a state-constraint row of G is all zeros")
    ss = gs if slack_scale is None else np.broadcast_to(np.asarray(slack_scale, float), gs.shape).copy()
    if np.any(~np.isfinite(ss)) or np.any(ss <= 0):
        raise ValueError("scales: slack_scale must be finite and positive")
    var = np.concatenate([np.tile(np.concatenate([xs, ss, us]), L.N), xs, ss])
    state = np.concatenate([gh, gs, gs, gs])
    con = np.concatenate([xs, np.tile(np.concatenate([xs, us, state]), L.N), state])
    return var, con
