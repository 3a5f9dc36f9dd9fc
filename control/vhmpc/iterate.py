"""The OSQP iteration of StageOSQP, fused into two sweeps over the stages.

Same ADMM steps (and, except for round-off, the same iterates) as the
reference ``kernels.admm_iterate``; what changes is how the work is laid out,
because at these block sizes (tens of variables per stage) the iteration is
latency-bound, not flop-bound (measured in the report of issue 8):

* the triangular factors L_k are replaced by their explicit inverses
  (``invert``, done once per refactor): a substitution is a chain of
  dependent dot products, a product with L_k^-1 is independent dot products
  that pipeline and vectorize;
* one forward sweep builds the right-hand side sigma x - q + A'(rho z - y)
  of stage k and applies the forward half of the block recursion at once;
  one backward sweep finishes x~_k, forms the rows of A x~ as soon as their
  stages are final, and does the relaxed z/y updates of those rows — instead
  of six passes (rhs, A'y, forward, backward, A x, projection) over
  memory-resident intermediates.

Layout and notation as in ``kernels`` (stage variables w_k, local rows C_k,
coupling rows E_j w_j + F_j w_{j-1}, ``ecols`` the state columns of the
off-diagonal factor blocks W stored transposed).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .kernels import _LA, _fwd


@njit(cache=True)
def invert(k0, N, Lint, Lterm, Li, LiT, LiN, LiNT, e):
    """Li[k] = L_k^-1 (lower), LiT[k] = its transpose for stages k0..N-1, and the
    terminal pair (LiN, LiNT) from Lterm. L's diagonal holds reciprocals (kernels._chol)."""
    nv = Lterm.shape[0]
    for k in range(k0, N + 1):
        L = Lterm if k == N else Lint[k]
        A = LiN if k == N else Li[k]
        AT = LiNT if k == N else LiT[k]
        for j in range(nv):
            for i in range(nv):
                e[i] = 0.0
            e[j] = 1.0
            _fwd(L, e)
            for i in range(nv):
                v = e[i] if i >= j else 0.0
                A[i, j] = v
                AT[j, i] = v


@njit(cache=True, fastmath=_LA)
def kkt_solve_inv(N, Lv, Lr, Lc, LvT, LrT, LcT, LiN, LiNT, Wv, Wr, Wc, WvT, WrT, WcT, WTt, ecols, b, x):
    """x <- M^-1 b with the inverted factors (b, x: (K, nv); b is overwritten). The factor
    arrays are StageOSQP._fargs."""
    for k in range(N):
        _fwd_interior(k, Lv, Lr, Lc, Wv, Wr, Wc, b[k], x)
    _fwd_terminal(N, LiN, WTt, ecols, b[N], x)
    _bwd_terminal(N, LiNT, WTt, ecols, x, b[N])
    for k in range(N - 1, -1, -1):
        if k < N - 1:
            _bwd_link(k, WvT, WrT, WcT, x)
        _bwd_interior(k, LvT, LrT, LcT, x, b[k])


# The interior factors are applied as sparse products on the union pattern of
# the stages (values (K, nnz), an index pair per entry), ordered so that
# consecutive entries update different outputs: no store-to-load chains and no
# per-row loop bounds. The terminal pivot (a Riccati cost couples it) is dense.
# The terminal stage is handled outside the stage loops so that they have no branches.

@njit(cache=True, fastmath=_LA, inline="always")
def _fwd_interior(k, Lv, Lr, Lc, Wv, Wr, Wc, bk, x):
    """x[k] <- L_k^-1 (b_k - S W_{k-1}' x[k-1]), k < N; bk is overwritten."""
    if k > 0:
        xp = x[k - 1]
        for p in range(Wr.shape[0]):
            bk[Wr[p]] -= Wv[k - 1, p] * xp[Wc[p]]
    xk = x[k]
    for i in range(xk.shape[0]):
        xk[i] = 0.0
    for p in range(Lr.shape[0]):
        xk[Lr[p]] += Lv[k, p] * bk[Lc[p]]


@njit(cache=True, fastmath=_LA, inline="always")
def _fwd_terminal(N, LiN, WTt, ecols, bk, x):
    nv = bk.shape[0]
    xp = x[N - 1]
    for c in range(ecols.shape[0]):
        s = 0.0
        for a in range(nv):
            s += WTt[c, a] * xp[a]
        bk[ecols[c]] -= s
    xk = x[N]
    for i in range(nv):
        s = 0.0
        for j in range(nv):
            s += LiN[i, j] * bk[j]
        xk[i] = s


@njit(cache=True, fastmath=_LA, inline="always")
def _bwd_terminal(N, LiNT, WTt, ecols, x, v):
    """x[N] <- L_N^-T x[N]; then x[N-1] -= W_{N-1} x[N][ecols] (v: scratch)."""
    nv = v.shape[0]
    xk = x[N]
    for a in range(nv):
        v[a] = xk[a]
    for p in range(nv):
        s = 0.0
        for i in range(nv):
            s += LiNT[p, i] * v[i]
        xk[p] = s
    xm = x[N - 1]
    for c in range(ecols.shape[0]):
        t = xk[ecols[c]]
        for a in range(nv):
            xm[a] -= WTt[c, a] * t


@njit(cache=True, fastmath=_LA, inline="always")
def _bwd_interior(k, LvT, LrT, LcT, x, v):
    """x[k] <- L_k^-T x[k], k < N (after the link to stage k + 1, v: scratch)."""
    xk = x[k]
    for a in range(v.shape[0]):
        v[a] = xk[a]
    for a in range(v.shape[0]):
        xk[a] = 0.0
    for p in range(LrT.shape[0]):
        xk[LcT[p]] += LvT[k, p] * v[LrT[p]]


@njit(cache=True, fastmath=_LA, inline="always")
def _bwd_link(k, WvT, WrT, WcT, x):
    """x[k] -= W_k x[k+1][ecols] for an interior link (k + 1 < N)."""
    xk, xn = x[k], x[k + 1]
    for p in range(WrT.shape[0]):
        xk[WcT[p]] -= WvT[k, p] * xn[WrT[p]]


@njit(cache=True, fastmath=_LA, inline="always")
def _rows_update(alpha, a1, zt, z, y, lo, up, r, ri):
    """Relaxed z step projected on [lo, up] and the y step, for one stage's rows."""
    for i in range(zt.shape[0]):
        zr = alpha * zt[i] + a1 * z[i]
        zn = zr + y[i] * ri[i]
        if zn < lo[i]:
            zn = lo[i]
        elif zn > up[i]:
            zn = up[i]
        y[i] += r[i] * (zr - zn)
        z[i] = zn


@njit(cache=True, fastmath=_LA)
def admm_iterate(N, n_iter, sigma, alpha, qc, Cc, Cpi, Cpj, E, Epi, Epj, F, Fpi, Fpj,
                 lo, up, rl, rli, lc, uc, rc, rci, Lv, Lr, Lc, LvT, LrT, LcT, LiN, LiNT, Wv, Wr, Wc, WvT, WrT, WcT, WTt, ecols,
                 x, zl, zc, yl, yc, xp, ylp, ycp, xt):
    """n_iter OSQP iterations on the scaled problem (rli, rci = 1/rho), as kernels.admm_iterate;
    x~ is left in xt and the previous iterate of the last iteration in (xp, ylp, ycp)."""
    K1 = N + 1
    nv = x.shape[1]
    m, nc = zl.shape[1], zc.shape[1]
    a1 = 1.0 - alpha
    b = np.empty(nv)
    v = np.empty(nv)
    tl = np.empty(m)
    tc = np.empty(nc)
    tn = np.empty(nc)
    ztl = np.empty(m)
    ztc = np.empty(nc)
    for it in range(n_iter):
        if it == n_iter - 1:
            for k in range(K1):
                for a in range(nv):
                    xp[k, a] = x[k, a]
                for i in range(m):
                    ylp[k, i] = yl[k, i]
                for i in range(nc):
                    ycp[k, i] = yc[k, i]
        # forward sweep: b_k = A'(rho z - y) restricted to stage k, + sigma x_k - q_k, then
        # the forward half of the block recursion (summation order as the reference)
        for i in range(nc):
            tc[i] = rc[0, i] * zc[0, i] - yc[0, i]
        for k in range(K1):
            for i in range(m):
                tl[i] = rl[k, i] * zl[k, i] - yl[k, i]
            for a in range(nv):
                b[a] = 0.0
            Ck, Ek = Cc[k], E[k]
            for p in range(Cpi.shape[0]):
                b[Cpj[p]] += Ck[p] * tl[Cpi[p]]
            for p in range(Epi.shape[0]):
                b[Epj[p]] += Ek[p] * tc[Epi[p]]
            if k < N:
                for i in range(nc):
                    tn[i] = rc[k + 1, i] * zc[k + 1, i] - yc[k + 1, i]
                Fn = F[k + 1]
                for p in range(Fpi.shape[0]):
                    b[Fpj[p]] += Fn[p] * tn[Fpi[p]]
                for i in range(nc):
                    tc[i] = tn[i]
            for a in range(nv):
                b[a] += sigma * x[k, a] - qc[k, a]
            if k < N:
                _fwd_interior(k, Lv, Lr, Lc, Wv, Wr, Wc, b, xt)
            else:
                _fwd_terminal(N, LiN, WTt, ecols, b, xt)
        # backward sweep: x~_k final, then the rows whose stages are all final
        _bwd_terminal(N, LiNT, WTt, ecols, xt, v)
        for k in range(N, -1, -1):
            if k < N:
                if k < N - 1:
                    _bwd_link(k, WvT, WrT, WcT, xt)
                _bwd_interior(k, LvT, LrT, LcT, xt, v)
            if k < N:  # coupling block k + 1: E_{k+1} x~_{k+1} + F_{k+1} x~_k
                j = k + 1
                for i in range(nc):
                    ztc[i] = 0.0
                Ej, Fj, xj, xk = E[j], F[j], xt[j], xt[k]
                for p in range(Epi.shape[0]):
                    ztc[Epi[p]] += Ej[p] * xj[Epj[p]]
                for p in range(Fpi.shape[0]):
                    ztc[Fpi[p]] += Fj[p] * xk[Fpj[p]]
                _rows_update(alpha, a1, ztc, zc[j], yc[j], lc[j], uc[j], rc[j], rci[j])
                for a in range(nv):
                    x[j, a] = alpha * xj[a] + a1 * x[j, a]
            for i in range(m):
                ztl[i] = 0.0
            Ck, xk = Cc[k], xt[k]
            for p in range(Cpi.shape[0]):
                ztl[Cpi[p]] += Ck[p] * xk[Cpj[p]]
            _rows_update(alpha, a1, ztl, zl[k], yl[k], lo[k], up[k], rl[k], rli[k])
        for i in range(nc):
            ztc[i] = 0.0
        E0, x0 = E[0], xt[0]
        for p in range(Epi.shape[0]):
            ztc[Epi[p]] += E0[p] * x0[Epj[p]]
        _rows_update(alpha, a1, ztc, zc[0], yc[0], lc[0], uc[0], rc[0], rci[0])
        for a in range(nv):
            x[0, a] = alpha * x0[a] + a1 * x[0, a]
