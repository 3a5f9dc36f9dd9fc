"""The OSQP iteration of StageOSQP with the stage-local work vectorized across stages.

Same ADMM steps as the reference ``kernels.admm_iterate`` (same iterates up
to round-off, pinned by tests/test_vhmpc_iterate.py). Why a second form: at
these block sizes (tens of variables, ~60 nonzeros per factor) a loop over
the entries of one stage is bound by scalar loads/stores (~1 ns per entry),
whereas a loop over the stages for one entry is a contiguous SIMD loop. The
only truly sequential part of the block recursion is the interface through
the coupled states (``ecols``, ne of them). With c_k = L_k^-1 b_k and
s_k = W'_k y_k (W'_k (ne, nv) the stored off-diagonal factor, transposed):

    forward   s_k = W'_k c_k - H_k s_{k-1},      y_k = c_k - L_k^-1[:, ecols] s_{k-1}
    backward  u_k = (L_k^-T y_k)[ecols] - H_k' u_{k+1},  x_k = L_k^-T y_k - Z_k u_{k+1}

with H_k = W'_k L_k^-1[:, ecols] (ne x ne) and Z_k = (W'_k L_k^-1)' (nv x ne)
precomputed per refactor (``links``). Everything but the two ne-sized
recursions runs over all stages at once, in a transposed layout (entry, stage);
the operators are packed by StageOSQP._gather_factors as values (entries, K) on
union patterns; H and H' are kept dense (K, ne, ne): in the scalar recursions
a fixed-length dot product per row (vectorizable, accumulated in a register)
measured faster than a sparse scatter over its ~50 nonzeros. Stage N
(terminal, dense factor) is done on its own; the link of stage N-1 to it uses
the terminal versions, packed into slot N-1.

Measured (benchmark problem, N = 100, nv = 19, ne = 10, min CPU time): 61 us
per iteration for the reference, ~27 us for this form, of which ~6 us the
two interface recursions and ~7.5 us the stage-vectorized products.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from control.vhmpc.kernels import _LA


@njit(cache=True)
def invert(k0, N, Lint, Lterm, Li, LiN, LiNT):
    """Li[k] = L_k^-1 for the interior stages k0..N-1 and (LiN, LiNT) = (L_N^-1, L_N^-T) of the
    terminal factor Lterm; L's diagonal holds reciprocals (kernels._chol)."""
    nv = Lterm.shape[0]
    for k in range(k0, N + 1):
        L = Lterm if k == N else Lint[k]
        A = LiN if k == N else Li[k]
        for j in range(nv):  # column j = L^-1 e_j: zero above j, so the substitution starts at j
            for i in range(j):
                A[i, j] = 0.0
            for i in range(j, nv):
                s = 1.0 if i == j else 0.0
                for p in range(j, i):
                    s -= L[i, p] * A[p, j]
                A[i, j] = s * L[i, i]
    for i in range(nv):
        for j in range(nv):
            LiNT[j, i] = LiN[i, j]


@njit(cache=True)
def outside(k0, N, Lint, Li, WT, WTt, Lmask, Wmask):
    """True if a factor of the stages k0..N-1 (L, L^-1, W') or the terminal link WTt has a
    nonzero outside the union patterns (Lmask, Wmask)."""
    nv, ne = Lmask.shape[0], Wmask.shape[0]
    for k in range(k0, N):
        for i in range(nv):
            for j in range(nv):
                if not Lmask[i, j] and (Lint[k, i, j] != 0.0 or Li[k, i, j] != 0.0):
                    return True
        for c in range(ne):
            for a in range(nv):
                if not Wmask[c, a] and WT[k, c, a] != 0.0:
                    return True
    for c in range(ne):
        for a in range(nv):
            if not Wmask[c, a] and WTt[c, a] != 0.0:
                return True
    return False


@njit(cache=True)
def links(k0, N, Li, WT, WTt, ecols, H, Z, Ht, Zt):
    """Z[k] = (W'_k L_k^-1)', H[k] = Z[k][ecols]' for interior stages k0..N-1 and the
    terminal-link versions (Ht, Zt) of stage N-1 (W' = WTt)."""
    ne, nv = WT.shape[1], WT.shape[2]
    for kk in range(k0, N + 1):
        k = min(kk, N - 1)
        W = WTt if kk == N else WT[k]
        Hk = Ht if kk == N else H[k]
        Zk = Zt if kk == N else Z[k]
        L = Li[k]
        for c in range(ne):
            for j in range(nv):
                s = 0.0
                for a in range(j, nv):
                    s += W[c, a] * L[a, j]
                Zk[j, c] = s
        for c in range(ne):
            for d in range(ne):
                Hk[c, d] = Zk[ecols[d], c]


@njit(cache=True, fastmath=_LA, inline="always")
def _spmv(out, V, R, C, inp, n, sign):
    """out[R[p], k] += sign V[p, k] inp[C[p], k] for k < n (inner loop over stages: SIMD)."""
    for p in range(R.shape[0]):
        o, v, i = out[R[p]], V[p], inp[C[p]]
        for k in range(n):
            o[k] += sign * v[k] * i[k]


@njit(cache=True, fastmath=_LA, inline="always")
def _a_t(N, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj, xT, axl, axc):
    """(axl, axc) <- A x, transposed."""
    n = N + 1
    axl[:, :n] = 0.0
    _spmv(axl, CT, Cpi, Cpj, xT, n, 1.0)
    axc[:, :n] = 0.0
    _spmv(axc, ET, Epi, Epj, xT, n, 1.0)
    for p in range(Fpi.shape[0]):
        o, v, i = axc[Fpi[p]], FT[p], xT[Fpj[p]]
        for k in range(1, n):
            o[k] += v[k] * i[k - 1]


@njit(cache=True, fastmath=_LA, inline="always")
def _at_t(N, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj, ylT, ycT, out):
    """out <- A' y, transposed."""
    n = N + 1
    out[:, :n] = 0.0
    _spmv(out, CT, Cpj, Cpi, ylT, n, 1.0)
    _spmv(out, ET, Epj, Epi, ycT, n, 1.0)
    for p in range(Fpi.shape[0]):
        o, v, i = out[Fpj[p]], FT[p], ycT[Fpi[p]]
        for k in range(N):
            o[k] += v[k + 1] * i[k + 1]


@njit(cache=True, fastmath=_LA)
def _solve_t(N, Lv, Lr, Lc, Yv, Yr, Yc, Dv, Dr, Dc, Hp, HpT, Zv, Zr, Zc, LiN, LiNT, ecols,
             b, c, d, sT, uT, e, x, sv, tv, wv):
    """x <- M^-1 b in the transposed layout (b, x: (nv, >= N+1)); c, d, e, sT, uT scratch."""
    nv = b.shape[0]
    ne = ecols.shape[0]
    # stage-local: c = L^-1 b, d = W' c   (stages 0..N-1)
    c[:, :N] = 0.0
    _spmv(c, Lv, Lr, Lc, b, N, 1.0)
    d[:, :N] = 0.0
    _spmv(d, Dv, Dr, Dc, c, N, 1.0)
    # sequential interface: s_k = d_k - H_k s_{k-1}; sT[:, k+1] = s_k
    for i in range(ne):
        sT[i, 0] = 0.0
        sv[i] = 0.0
    for k in range(N):
        h = Hp[k]
        for i in range(ne):
            acc = d[i, k]
            for j in range(ne):
                acc -= h[i, j] * sv[j]
            tv[i] = acc
        for i in range(ne):
            sv[i] = tv[i]
            sT[i, k + 1] = tv[i]
    # y = c - L^-1[:, ecols] s_{k-1}   (into c)
    _spmv(c, Yv, Yr, Yc, sT, N, -1.0)
    # terminal stage: y_N = L_N^-1 (b_N - S s_{N-1}), x_N = L_N^-T y_N
    for a in range(nv):
        wv[a] = b[a, N]
    for i in range(ne):
        wv[ecols[i]] -= sT[i, N]
    for i in range(nv):
        s = 0.0
        for j in range(nv):
            s += LiN[i, j] * wv[j]
        c[i, N] = s
    for p in range(nv):
        s = 0.0
        for i in range(nv):
            s += LiNT[p, i] * c[i, N]
        x[p, N] = s
    # stage-local: e = L^-T y
    e[:, :N] = 0.0
    _spmv(e, Lv, Lc, Lr, c, N, 1.0)
    # sequential interface backward: u_k = e_k[ecols] - H_k' u_{k+1}, u_N = x_N[ecols]
    for i in range(ne):
        sv[i] = x[ecols[i], N]
        uT[i, N] = sv[i]
    for k in range(N - 1, -1, -1):
        h = HpT[k]
        for i in range(ne):
            acc = e[ecols[i], k]
            for j in range(ne):
                acc -= h[i, j] * sv[j]
            tv[i] = acc
        for i in range(ne):
            sv[i] = tv[i]
            uT[i, k] = tv[i]
    # x = e - Z u_{k+1}
    for a in range(nv):
        for k in range(N):
            x[a, k] = e[a, k]
    for p in range(Zr.shape[0]):
        o, v, i = x[Zr[p]], Zv[p], uT[Zc[p]]
        for k in range(N):
            o[k] -= v[k] * i[k + 1]


@njit(cache=True)
def kkt_solve_t(N, Lv, Lr, Lc, Yv, Yr, Yc, Dv, Dr, Dc, Hp, HpT, Zv, Zr, Zc, LiN, LiNT, ecols, b, x):
    """x <- M^-1 b with b, x in the stage layout (K, nv) (for tests and one-off solves)."""
    K, nv = b.shape
    ne = ecols.shape[0]
    bT = np.ascontiguousarray(b.T)
    xT = np.zeros((nv, K))
    c, e = np.zeros((nv, K)), np.zeros((nv, K))
    d = np.zeros((ne, K))
    sT, uT = np.zeros((ne, K + 1)), np.zeros((ne, K + 1))
    _solve_t(N, Lv, Lr, Lc, Yv, Yr, Yc, Dv, Dr, Dc, Hp, HpT, Zv, Zr, Zc, LiN, LiNT, ecols,
             bT, c, d, sT, uT, e, xT, np.zeros(ne), np.zeros(ne), np.zeros(nv))
    for k in range(N + 1):
        for a in range(nv):
            x[k, a] = xT[a, k]


@njit(cache=True)
def _tr(a, n):
    """(n, cols) rows of a stage array -> (cols, n) contiguous."""
    out = np.empty((a.shape[1], n))
    for k in range(n):
        for i in range(a.shape[1]):
            out[i, k] = a[k, i]
    return out


@njit(cache=True)
def _untr(aT, a, n):
    for k in range(n):
        for i in range(a.shape[1]):
            a[k, i] = aT[i, k]


@njit(cache=True, fastmath=_LA, inline="always")
def _rows(alpha, a1, zt, z, y, lo, up, r, ri, n):
    """Relaxed z step projected on [lo, up] and the y step (rows x stages)."""
    for i in range(zt.shape[0]):
        for k in range(n):
            zr = alpha * zt[i, k] + a1 * z[i, k]
            zn = min(max(zr + y[i, k] * ri[i, k], lo[i, k]), up[i, k])
            y[i, k] += r[i, k] * (zr - zn)
            z[i, k] = zn


@njit(cache=True)
def problem_t(N, qc, Cc, E, F, lo, up, rl, rli, lc, uc, rc, rci):
    """The per-solve constant data of ``admm_iterate`` in the transposed layout
    (entry, stage), stages 0..N: (q, C, E, F, lo, up, rl, rli, lc, uc, rc, rci)."""
    n = N + 1
    return (_tr(qc, n), _tr(Cc, n), _tr(E, n), _tr(F, n), _tr(lo, n), _tr(up, n), _tr(rl, n), _tr(rli, n),
            _tr(lc, n), _tr(uc, n), _tr(rc, n), _tr(rci, n))


@njit(cache=True, fastmath=_LA)
def steps_t(N, n_iter, sigma, alpha, qT, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj,
            loT, upT, rlT, rliT, lcT, ucT, rcT, rciT,
            Lv, Lr, Lc, Yv, Yr, Yc, Dv, Dr, Dc, Hp, HpT, Zv, Zr, Zc, LiN, LiNT, ecols,
            xT, zlT, zcT, ylT, ycT, xpT, ylpT, ycpT,
            tl, tc, b, xt, ztl, ztc, c, e, d, sT, uT, sv, tv, wv):
    """n_iter OSQP iterations, everything transposed (entry, stage); the iterate before
    the last iteration is left in (xpT, ylpT, ycpT). The remaining arguments are scratch."""
    n = N + 1
    nv = xT.shape[0]
    m, nc = zlT.shape[0], zcT.shape[0]
    a1 = 1.0 - alpha
    for it in range(n_iter):
        if it == n_iter - 1:
            xpT[:, :n] = xT[:, :n]
            ylpT[:, :n] = ylT[:, :n]
            ycpT[:, :n] = ycT[:, :n]
        for i in range(m):
            for k in range(n):
               tl[i, k] = rlT[i, k] * zlT[i, k] - ylT[i, k]
        for i in range(nc):
            for k in range(n):
               tc[i, k] = rcT[i, k] * zcT[i, k] - ycT[i, k]
        # b = A'(rho z - y) + sigma x - q, summed per entry in the reference's order (C, E, F)
        _at_t(N, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj, tl, tc, b)
        for a in range(nv):
            for k in range(n):
               b[a, k] += sigma * xT[a, k] - qT[a, k]
        _solve_t(N, Lv, Lr, Lc, Yv, Yr, Yc, Dv, Dr, Dc, Hp, HpT, Zv, Zr, Zc, LiN, LiNT, ecols,
                b, c, d, sT, uT, e, xt, sv, tv, wv)
        # z~ = A x~ (C; E then F per entry as the reference), relaxed/projected steps
        _a_t(N, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj, xt, ztl, ztc)
        for a in range(nv):
            for k in range(n):
               xT[a, k] = alpha * xt[a, k] + a1 * xT[a, k]
        _rows(alpha, a1, ztl, zlT, ylT, loT, upT, rlT, rliT, n)
        _rows(alpha, a1, ztc, zcT, ycT, lcT, ucT, rcT, rciT, n)



@njit(cache=True)
def admm_iterate(N, n_iter, sigma, alpha, qT, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj,
                 loT, upT, rlT, rliT, lcT, ucT, rcT, rciT,
                 Lv, Lr, Lc, Yv, Yr, Yc, Dv, Dr, Dc, Hp, HpT, Zv, Zr, Zc, LiN, LiNT, ecols,
                 x, zl, zc, yl, yc, xp, ylp, ycp):
    """n_iter OSQP iterations on the scaled problem, as kernels.admm_iterate, with the
    iterates in the stage layout (``steps_t`` on transposed copies; tests pin it to the
    reference). The problem data come transposed from ``problem_t`` (rliT, rciT = 1/rho);
    the previous iterate of the last iteration is left in (xp, ylp, ycp)."""
    n = N + 1
    nv, ne = x.shape[1], ecols.shape[0]
    xT, zlT, zcT, ylT, ycT = _tr(x, n), _tr(zl, n), _tr(zc, n), _tr(yl, n), _tr(yc, n)
    m, nc = zlT.shape[0], zcT.shape[0]
    xpT, ylpT, ycpT = np.empty((nv, n)), np.empty((m, n)), np.empty((nc, n))
    steps_t(N, n_iter, sigma, alpha, qT, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj,
            loT, upT, rlT, rliT, lcT, ucT, rcT, rciT,
            Lv, Lr, Lc, Yv, Yr, Yc, Dv, Dr, Dc, Hp, HpT, Zv, Zr, Zc, LiN, LiNT, ecols,
            xT, zlT, zcT, ylT, ycT, xpT, ylpT, ycpT,
            np.empty((m, n)), np.empty((nc, n)), np.empty((nv, n)), np.empty((nv, n)), np.empty((m, n)),
            np.empty((nc, n)), np.empty((nv, n)), np.empty((nv, n)), np.empty((ne, n)), np.empty((ne, n + 1)),
            np.empty((ne, n + 1)), np.empty(ne), np.empty(ne), np.empty(nv))
    for src, dst in ((xT, x), (zlT, zl), (zcT, zc), (ylT, yl), (ycT, yc)):
        _untr(src, dst, n)
    if n_iter > 0:
        _untr(xpT, xp, n)
        _untr(ylpT, ylp, n)
        _untr(ycpT, ycp, n)
