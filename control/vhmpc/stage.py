"""Stage-structured QP data (the layout of ``kernels``) and conversions to and
from the flat sparse OSQP form.

A QP with horizon N in stage form has variables w_0..w_N (nv each; the
terminal stage may use only the first entries, ``tmask``), local rows
l_k <= C_k w_k <= u_k (m each; ``tmask_rows`` marks the rows the terminal stage
really has) and coupling rows lc_j <= E_j w_j + F_j w_{j-1} <= uc_j (nc each).
Every stage index k = 0..K-1 stores both an interior version (P, q, C, l, u:
used when k < N) and a terminal version (Pt, qt, Ct, lt, ut: used when k = N),
so one StageData serves every horizon N <= K - 1.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp


@dataclass
class StageData:
    """Raw (unscaled) stage data; shapes (K, ...) with K = N_max + 1.

    ``const``/``const_t``: objective constants of a stage (interior/terminal),
    so that the objective J_N = QP objective + sum_k<N const[k] + const_t[N]
    compares across horizons (e.g. the x_ref' Q x_ref terms of a tracking cost).
    """

    P: np.ndarray
    q: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray
    Pt: np.ndarray
    qt: np.ndarray
    Ct: np.ndarray
    lt: np.ndarray
    ut: np.ndarray
    E: np.ndarray
    F: np.ndarray
    lc: np.ndarray
    uc: np.ndarray
    tmask: np.ndarray | None = None
    tmask_rows: np.ndarray | None = None
    const: np.ndarray | None = None
    const_t: np.ndarray | None = None

    def __post_init__(self):
        K, nv, _ = self.P.shape
        m, nc = self.C.shape[1], self.E.shape[1]
        want = dict(P=(K, nv, nv), q=(K, nv), C=(K, m, nv), l=(K, m), u=(K, m), Pt=(K, nv, nv), qt=(K, nv),
                    Ct=(K, m, nv), lt=(K, m), ut=(K, m), E=(K, nc, nv), F=(K, nc, nv), lc=(K, nc), uc=(K, nc))
        for name, shape in want.items():
            a = np.ascontiguousarray(getattr(self, name), dtype=float)
            if a.shape != shape:
                raise ValueError(f"StageData.{name}: expected shape {shape}, got {a.shape}")
            if name in ("l", "u", "lt", "ut", "lc", "uc"):
                if np.any(np.isnan(a)):
                    raise ValueError(f"StageData.{name} contains NaN")
            elif not np.all(np.isfinite(a)):
                raise ValueError(f"StageData.{name} contains non-finite values")
            setattr(self, name, a)
        if np.any(self.l > self.u) or np.any(self.lt > self.ut) or np.any(self.lc > self.uc):
            raise ValueError("StageData: a lower bound exceeds its upper bound")
        self.tmask = np.ones(nv, bool) if self.tmask is None else np.asarray(self.tmask, bool)
        self.tmask_rows = np.ones(m, bool) if self.tmask_rows is None else np.asarray(self.tmask_rows, bool)
        self.const = np.zeros(K) if self.const is None else np.asarray(self.const, float)
        self.const_t = np.zeros(K) if self.const_t is None else np.asarray(self.const_t, float)

    @property
    def K(self) -> int:
        return self.P.shape[0]

    @property
    def N_max(self) -> int:
        return self.K - 1

    @property
    def nv(self) -> int:
        return self.P.shape[1]

    @property
    def m(self) -> int:
        return self.C.shape[1]

    @property
    def nc(self) -> int:
        return self.E.shape[1]

    def copy(self) -> "StageData":
        return replace(self, **{f: getattr(self, f).copy() for f in
                                ("P", "q", "C", "l", "u", "Pt", "qt", "Ct", "lt", "ut", "E", "F", "lc", "uc",
                                 "tmask", "tmask_rows", "const", "const_t")})

    def constant(self, N: int) -> float:
        return float(self.const[:N].sum() + self.const_t[N])


@dataclass(frozen=True)
class FlatMaps:
    """Where each stage entry lives in the flat vectors (-1: not present)."""

    var: np.ndarray  # (N+1, nv)
    loc: np.ndarray  # (N+1, m) local rows
    cpl: np.ndarray  # (N+1, nc) coupling rows
    n_var: int
    n_con: int

    def x_to_stage(self, x: np.ndarray) -> np.ndarray:
        out = np.zeros(self.var.shape)
        ok = self.var >= 0
        out[ok] = np.asarray(x)[self.var[ok]]
        return out

    def stage_to_x(self, w: np.ndarray) -> np.ndarray:
        out = np.zeros(self.n_var)
        ok = self.var >= 0
        out[self.var[ok]] = w[: self.var.shape[0]][ok]
        return out

    def y_to_stage(self, y: np.ndarray):
        yl = np.zeros(self.loc.shape)
        yc = np.zeros(self.cpl.shape)
        ok = self.loc >= 0
        yl[ok] = np.asarray(y)[self.loc[ok]]
        ok = self.cpl >= 0
        yc[ok] = np.asarray(y)[self.cpl[ok]]
        return yl, yc

    def stage_to_y(self, yl: np.ndarray, yc: np.ndarray) -> np.ndarray:
        out = np.zeros(self.n_con)
        n = self.loc.shape[0]
        ok = self.loc >= 0
        out[self.loc[ok]] = yl[:n][ok]
        ok = self.cpl >= 0
        out[self.cpl[ok]] = yc[:n][ok]
        return out


def flat_maps(d: StageData, N: int) -> FlatMaps:
    """Stage-ordered flat layout: variables w_0..w_N; rows [coupling_0, local_0, coupling_1, ...]."""
    if not 1 <= N <= d.N_max:
        raise ValueError(f"horizon N={N} outside 1..{d.N_max}")
    nv, m, nc = d.nv, d.m, d.nc
    var = -np.ones((N + 1, nv), int)
    var[:N] = np.arange(N * nv).reshape(N, nv)
    nt = int(d.tmask.sum())
    var[N, d.tmask] = N * nv + np.arange(nt)
    loc = -np.ones((N + 1, m), int)
    cpl = -np.ones((N + 1, nc), int)
    blk = nc + m
    base = np.arange(N)[:, None] * blk
    cpl[:N] = base + np.arange(nc)
    loc[:N] = base + nc + np.arange(m)
    cpl[N] = N * blk + np.arange(nc)
    ntr = int(d.tmask_rows.sum())
    loc[N, d.tmask_rows] = N * blk + nc + np.arange(ntr)
    return FlatMaps(var, loc, cpl, N * nv + nt, N * blk + nc + ntr)


def _coo(blocks: np.ndarray, rmap: np.ndarray, cmap: np.ndarray):
    """Nonzeros of stacked blocks (n, r, c) placed by row map (n, r) and column map (n, c)."""
    k, i, j = np.nonzero(blocks)
    r, c = rmap[k, i], cmap[k, j]
    keep = (r >= 0) & (c >= 0)
    return r[keep], c[keep], blocks[k, i, j][keep]


def to_sparse(d: StageData, N: int):
    """(P full symmetric CSC, q, A CSC, l, u, maps) of the horizon-N problem."""
    mp = flat_maps(d, N)
    P = np.concatenate([d.P[:N], d.Pt[N:N + 1]])
    C = np.concatenate([d.C[:N], d.Ct[N:N + 1]])
    pr, pc, pv = _coo(P, mp.var, mp.var)
    Pm = sp.csc_matrix((pv, (pr, pc)), shape=(mp.n_var, mp.n_var))
    r1, c1, v1 = _coo(C, mp.loc, mp.var)
    r2, c2, v2 = _coo(d.E[: N + 1], mp.cpl, mp.var)
    r3, c3, v3 = _coo(d.F[1: N + 1], mp.cpl[1:], mp.var[:N])
    Am = sp.csc_matrix((np.concatenate([v1, v2, v3]), (np.concatenate([r1, r2, r3]), np.concatenate([c1, c2, c3]))),
                       shape=(mp.n_con, mp.n_var))
    q = mp.stage_to_x(np.concatenate([d.q[:N], d.qt[N:N + 1]]))
    lo = np.concatenate([d.l[:N], d.lt[N:N + 1]])
    up = np.concatenate([d.u[:N], d.ut[N:N + 1]])
    l = mp.stage_to_y(lo, d.lc[: N + 1])
    u = mp.stage_to_y(up, d.uc[: N + 1])
    return Pm, q, Am, l, u, mp


def from_sparse(P, q, A, l, u, maps: FlatMaps) -> StageData:
    """Stage data (fixed horizon N = number of stages - 1) of a flat QP.

    ``maps`` says where each stage entry lives in the flat problem; an entry of
    P or A that does not fit the stage structure raises ValueError.
    """
    var, loc, cpl = maps.var, maps.loc, maps.cpl
    N = var.shape[0] - 1
    nv, m, nc = var.shape[1], loc.shape[1], cpl.shape[1]
    K = N + 1
    n_var, n_con = A.shape[1], A.shape[0]
    if P.shape != (n_var, n_var) or np.shape(q) != (n_var,) or np.shape(l) != (n_con,) or np.shape(u) != (n_con,):
        raise ValueError("from_sparse: inconsistent P, q, A, l, u shapes")
    vs, vi = -np.ones(n_var, int), -np.ones(n_var, int)
    k, i = np.nonzero(var >= 0)
    vs[var[k, i]], vi[var[k, i]] = k, i
    if np.any(vs < 0):
        raise ValueError(f"from_sparse: {np.sum(vs < 0)} variables are not assigned to a stage")
    rk, rs, ri = -np.ones(n_con, int), -np.ones(n_con, int), -np.ones(n_con, int)
    k, i = np.nonzero(loc >= 0)
    rk[loc[k, i]], rs[loc[k, i]], ri[loc[k, i]] = 0, k, i
    k, i = np.nonzero(cpl >= 0)
    rk[cpl[k, i]], rs[cpl[k, i]], ri[cpl[k, i]] = 1, k, i
    if np.any(rk < 0):
        raise ValueError(f"from_sparse: {np.sum(rk < 0)} constraint rows are not assigned to a stage")
    z = lambda *s: np.zeros(s)
    Pi, Ci, E, F = z(K, nv, nv), z(K, m, nv), z(K, nc, nv), z(K, nc, nv)
    Pc = sp.coo_matrix(P)
    ks, kc = vs[Pc.row], vs[Pc.col]
    if np.any(ks != kc):
        raise ValueError("from_sparse: P couples different stages")
    np.add.at(Pi, (ks, vi[Pc.row], vi[Pc.col]), Pc.data)
    Ac = sp.coo_matrix(A)
    kind, rst, rix = rk[Ac.row], rs[Ac.row], ri[Ac.row]
    cst, cix = vs[Ac.col], vi[Ac.col]
    lo_ = kind == 0
    if np.any(cst[lo_] != rst[lo_]):
        raise ValueError("from_sparse: a local row touches another stage's variables")
    np.add.at(Ci, (rst[lo_], rix[lo_], cix[lo_]), Ac.data[lo_])
    cp = kind == 1
    e_ = cp & (cst == rst)
    f_ = cp & (cst == rst - 1)
    if np.any(cp & ~e_ & ~f_):
        raise ValueError("from_sparse: a coupling row touches stages other than j and j-1")
    np.add.at(E, (rst[e_], rix[e_], cix[e_]), Ac.data[e_])
    np.add.at(F, (rst[f_], rix[f_], cix[f_]), Ac.data[f_])
    qs = maps.x_to_stage(q)
    lo, lcp = maps.y_to_stage(l)
    up, ucp = maps.y_to_stage(u)
    lo[loc < 0], up[loc < 0] = -np.inf, np.inf
    lcp[cpl < 0], ucp[cpl < 0] = -np.inf, np.inf
    tm = var[N] >= 0
    tr = loc[N] >= 0
    # The interior version lives at 0..N-1 and the terminal one at N only.
    Pt, Ct, qt = np.zeros_like(Pi), np.zeros_like(Ci), np.zeros_like(qs)
    lt, ut = np.full_like(lo, -np.inf), np.full_like(up, np.inf)
    Pt[N], Ct[N], qt[N], lt[N], ut[N] = Pi[N], Ci[N], qs[N], lo[N], up[N]
    Pi[N], Ci[N], qs[N] = 0.0, 0.0, 0.0
    lo[N], up[N] = -np.inf, np.inf
    return StageData(Pi, qs, Ci, lo, up, Pt, qt, Ct, lt, ut, E, F, lcp, ucp, tm, tr)


def qpdata_maps(lay) -> FlatMaps:
    """FlatMaps of a ``control.qp`` problem (its StageLayout): stage k = (x_k, s_k, u_k),
    local rows (inputs, hard, soft, s >= 0), coupling block 0 = x_0 rows and block
    j >= 1 = the dynamics of stage j - 1; the terminal stage has no inputs."""
    nx, ns, nu, nh, N = lay.nx, lay.ns, lay.nu, lay.nh, lay.N
    vb, rb = lay.var_block, lay.row_block
    nv, m = vb, rb - nx
    var = -np.ones((N + 1, nv), int)
    var[:N] = np.arange(N * vb).reshape(N, vb)
    var[N, : nx + ns] = N * vb + np.arange(nx + ns)
    loc = -np.ones((N + 1, m), int)
    loc[:N] = nx + np.arange(N)[:, None] * rb + nx + np.arange(m)
    loc[N, nu:] = nx + N * rb + np.arange(nh + 3 * ns)
    cpl = np.empty((N + 1, nx), int)
    cpl[0] = np.arange(nx)
    cpl[1:] = nx + np.arange(N)[:, None] * rb + np.arange(nx)
    return FlatMaps(var, loc, cpl, lay.n_var, lay.n_con)


def from_qpdata(qp) -> tuple[StageData, FlatMaps]:
    """Adapter for ``control.qp.QPData`` (issue 7's stage-ordered QP)."""
    maps = qpdata_maps(qp.layout)
    return from_sparse(qp.P, qp.q, qp.A, qp.l, qp.u, maps), maps
