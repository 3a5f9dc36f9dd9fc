"""Compiled kernels of the stage-wise OSQP iteration (thesis 5.5, Algorithm 3).

Why numba: the per-stage blocks are tiny (tens of rows), so the work is
dominated by loop overhead that numpy cannot vectorize across the recursion;
a pure-Python loop costs ~100x more.

Data layout, for a horizon N (arrays have a leading stage axis K >= N + 1):

* w_k in R^nv: the variables of stage k (the terminal stage N is padded to nv
  with unused variables that have zero cost and no rows, so they stay 0);
* local rows of stage k:   lo_k <= C_k w_k <= up_k            (m rows);
* coupling rows of block j: lc_j <= E_j w_j + F_j w_{j-1} <= uc_j  (nc rows,
  F_0 = 0; j = 0 is typically x_0 = x(0), j >= 1 the dynamics).

Eliminating the row multipliers of the KKT matrix
[[P + sigma I, A'], [A, -diag(1/rho)]] (all its odd pivots are diagonal once
the rows are grouped by stage, the permutation P0 of 5.5) leaves the block
tridiagonal positive definite matrix M = P + sigma I + A' diag(rho) A with

    M_kk = P_k + sigma I + C_k' r C_k + E_k' r E_k + F_{k+1}' r F_{k+1}   (no F term at k = N)
    M_k,k+1 = O_k = F_{k+1}' r E_{k+1},

factored by the forward recursion S_0 = M_00, S_{k+1} = M_{k+1,k+1} - W_k' W_k,
L_k = chol(S_k), W_k = L_k^-1 O_k. S_k depends on stages 0..k only, so the
factors of stages < N do not depend on the horizon: changing N only
recomputes the stages from min(N, N') on (and the terminal one), and a
change of the model from stage j recomputes from j. O_k is nonzero only in the
columns ``ecols`` touched by the coupling rows (the states), so W_k is stored
transposed as (ne, nv).
"""
from __future__ import annotations

import numpy as np
from numba import njit

INF_BOUND = 1e19  # |bound| above this is treated as infinite (OSQP uses 1e30)
_LA = {'reassoc', 'contract', 'arcp'}  # no 'ninf'/'nnan': bounds are infinite


# ------------------------------------------------------------------ dense helpers
@njit(cache=True)
def _chol(S, L):
    """Lower Cholesky S = L L' (row-major loops); False if S is not positive definite.

    L's diagonal holds the reciprocals 1/L_ii: the substitutions then multiply,
    and a division (~5x the latency of a multiply) is off their critical path.
    """
    n = S.shape[0]
    for j in range(n):
        s = S[j, j]
        for p in range(j):
            s -= L[j, p] * L[j, p]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        for i in range(j + 1, n):
            t = S[i, j]
            for p in range(j):
                t -= L[i, p] * L[j, p]
            L[i, j] = t / d
        L[j, j] = 1.0 / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True, fastmath=_LA)
def _fwd(L, b):
    """b <- L^-1 b (L from _chol, reciprocal diagonal)."""
    n = L.shape[0]
    for i in range(n):
        s = b[i]
        for p in range(i):
            s -= L[i, p] * b[p]
        b[i] = s * L[i, i]


@njit(cache=True, fastmath=_LA)
def _bwd(L, b):
    """b <- L^-T b (column sweep so that L is read by rows)."""
    n = L.shape[0]
    for i in range(n - 1, -1, -1):
        xi = b[i] * L[i, i]
        b[i] = xi
        for p in range(i):
            b[p] -= L[i, p] * xi


@njit(cache=True)
def _add_gram(H, M, r):
    """H += M' diag(r) M, skipping zero entries."""
    nr, n = M.shape
    for i in range(nr):
        ri = r[i]
        if ri == 0.0:
            continue
        for a in range(n):
            ma = M[i, a]
            if ma == 0.0:
                continue
            f = ri * ma
            for b in range(n):
                H[a, b] += f * M[i, b]


# ------------------------------------------------------------------ factorization
@njit(cache=True)
def _link(L, F, r, E, ecols, W):
    """W (ne, nv) <- (L^-1 F' diag(r) E[:, ecols])' : the off-diagonal factor block."""
    nv = L.shape[0]
    for c in range(ecols.shape[0]):
        col = ecols[c]
        for a in range(nv):
            s = 0.0
            for i in range(F.shape[0]):
                s += F[i, a] * r[i] * E[i, col]
            W[c, a] = s
        _fwd(L, W[c])


@njit(cache=True)
def factor(k0, N, sigma, Pc, Cc, rl, Ei, Et, F, rc, ecols, Lint, WT, WTt, Lterm, H):
    """Forward recursion of Algorithm 3 for stages k0..N (interior k < N, terminal N).

    Needs Lint/WT of the stages < k0 (the stored Schur complements). ``Pc``,
    ``Cc``, ``rl`` hold the terminal version at index N. Ei/Et are the coupling
    matrices E_k scaled for stage k in its interior/terminal role: the stored
    W_k always link to an interior stage k + 1, and the link to the terminal
    stage (WTt) is recomputed with every terminal pivot. Returns the first
    stage whose pivot is not positive definite, or -1.
    """
    nv = Pc.shape[1]
    ne = ecols.shape[0]
    for k in range(k0, N + 1):
        term = k == N
        for a in range(nv):
            for b in range(nv):
                H[a, b] = Pc[k, a, b]
            H[a, a] += sigma
        _add_gram(H, Cc[k], rl[k])
        _add_gram(H, Et[k] if term else Ei[k], rc[k])
        if not term:
            _add_gram(H, F[k + 1], rc[k + 1])
        if k > 0:
            if term:
                _link(Lint[k - 1], F[k], rc[k], Et[k], ecols, WTt)
            Wp = WTt if term else WT[k - 1]
            for c1 in range(ne):
                for c2 in range(ne):
                    s = 0.0
                    for a in range(nv):
                        s += Wp[c1, a] * Wp[c2, a]
                    H[ecols[c1], ecols[c2]] -= s
        if term:
            if not _chol(H, Lterm):
                return k
            return -1
        if not _chol(H, Lint[k]):
            return k
        _link(Lint[k], F[k + 1], rc[k + 1], Ei[k + 1], ecols, WT[k])
    return -1


@njit(cache=True, fastmath=_LA)
def kkt_solve(N, Lint, WT, WTt, Lterm, ecols, Lfirst, Wlo, Whi, b, x):
    """x <- M^-1 b for the block tridiagonal M factored by ``factor`` (b, x: (K, nv)).

    The factors are stored dense but only their profile is visited: row i of
    L_k is nonzero in columns Lfirst[i]..i and row c of W_k' in Wlo[c]..Whi[c]-1
    (union over the stages). StageOSQP orders each stage's variables by
    decoupled groups (e.g. the x and y axes of the landing model), which makes
    the profile tight while keeping contiguous, vectorizable loops.
    """
    nv = b.shape[1]
    ne = ecols.shape[0]
    for k in range(N + 1):
        L = Lterm if k == N else Lint[k]
        xk = x[k]
        for a in range(nv):
            xk[a] = b[k, a]
        if k > 0:
            Wp = WTt if k == N else WT[k - 1]
            xp = x[k - 1]
            for c in range(ne):
                s = 0.0
                for a in range(Wlo[c], Whi[c]):
                    s += Wp[c, a] * xp[a]
                xk[ecols[c]] -= s
        for i in range(nv):
            s = xk[i]
            for p in range(0 if k == N else Lfirst[i], i):  # the terminal factor is dense
                s -= L[i, p] * xk[p]
            xk[i] = s * L[i, i]
    for k in range(N, -1, -1):
        L = Lterm if k == N else Lint[k]
        xk = x[k]
        if k < N:
            Wk = WTt if k == N - 1 else WT[k]
            xn = x[k + 1]
            for c in range(ne):
                v = xn[ecols[c]]
                for a in range(Wlo[c], Whi[c]):
                    xk[a] -= Wk[c, a] * v
        for i in range(nv - 1, -1, -1):
            xi = xk[i] * L[i, i]
            xk[i] = xi
            for p in range(0 if k == N else Lfirst[i], i):
                xk[p] -= L[i, p] * xi


# ------------------------------------------------------------------ products with the stage matrices
@njit(cache=True, fastmath=_LA)
def a_mul(N, Cc, Cpi, Cpj, E, Epi, Epj, F, Fpi, Fpj, x, zl, zc):
    """(zl, zc) <- A x; Cc/E/F hold the values (K, nnz) on the union nonzero patterns (i, j)."""
    for k in range(N + 1):
        for i in range(zl.shape[1]):
            zl[k, i] = 0.0
        for i in range(zc.shape[1]):
            zc[k, i] = 0.0
        Ck, Ek = Cc[k], E[k]
        for p in range(Cpi.shape[0]):
            zl[k, Cpi[p]] += Ck[p] * x[k, Cpj[p]]
        for p in range(Epi.shape[0]):
            zc[k, Epi[p]] += Ek[p] * x[k, Epj[p]]
        if k > 0:
            Fk = F[k]
            for p in range(Fpi.shape[0]):
                zc[k, Fpi[p]] += Fk[p] * x[k - 1, Fpj[p]]


@njit(cache=True, fastmath=_LA)
def at_mul(N, Cc, Cpi, Cpj, E, Epi, Epj, F, Fpi, Fpj, yl, yc, out):
    """out <- A' y."""
    for k in range(N + 1):
        for a in range(out.shape[1]):
            out[k, a] = 0.0
        Ck, Ek = Cc[k], E[k]
        for p in range(Cpi.shape[0]):
            out[k, Cpj[p]] += Ck[p] * yl[k, Cpi[p]]
        for p in range(Epi.shape[0]):
            out[k, Epj[p]] += Ek[p] * yc[k, Epi[p]]
        if k < N:
            Fn = F[k + 1]
            for p in range(Fpi.shape[0]):
                out[k, Fpj[p]] += Fn[p] * yc[k + 1, Fpi[p]]


@njit(cache=True, fastmath=_LA)
def p_mul(N, Pc, Ppi, Ppj, x, out):
    for k in range(N + 1):
        for a in range(out.shape[1]):
            out[k, a] = 0.0
        Pk = Pc[k]
        for p in range(Ppi.shape[0]):
            out[k, Ppi[p]] += Pk[p] * x[k, Ppj[p]]


# ------------------------------------------------------------------ ADMM
@njit(cache=True)
def admm_iterate(N, n_iter, sigma, alpha,
                 Pc, qc, Cc, Cpi, Cpj, E, Epi, Epj, F, Fpi, Fpj,
                 lo, up, rl, rli, lc, uc, rc, rci, Lint, WT, WTt, Lterm, ecols, Lfirst, Wlo, Whi,
                 x, zl, zc, yl, yc, xp, ylp, ycp, xt, ztl, ztc, b, tl, tc):
    """n_iter OSQP iterations on the scaled problem (rli, rci = 1/rho); the previous
    iterate of the last one is left in (xp, ylp, ycp) for the infeasibility tests.

    Reference form of the iteration (one pass per ADMM step, substitutions with
    L_k): StageOSQP runs ``sweeps.admm_iterate``, which tests pin to this one."""
    K1 = N + 1
    nv = x.shape[1]
    m, nc = zl.shape[1], zc.shape[1]
    a1 = 1.0 - alpha
    for it in range(n_iter):
        if it == n_iter - 1:
            for k in range(K1):
                for a in range(nv):
                    xp[k, a] = x[k, a]
                for i in range(m):
                    ylp[k, i] = yl[k, i]
                for i in range(nc):
                    ycp[k, i] = yc[k, i]
        # right-hand side of the reduced KKT system: sigma x - q + A'(rho z - y)
        for k in range(K1):
            for i in range(m):
                tl[k, i] = rl[k, i] * zl[k, i] - yl[k, i]
            for i in range(nc):
                tc[k, i] = rc[k, i] * zc[k, i] - yc[k, i]
        at_mul(N, Cc, Cpi, Cpj, E, Epi, Epj, F, Fpi, Fpj, tl, tc, b)
        for k in range(K1):
            for a in range(nv):
                b[k, a] += sigma * x[k, a] - qc[k, a]
        kkt_solve(N, Lint, WT, WTt, Lterm, ecols, Lfirst, Wlo, Whi, b, xt)
        a_mul(N, Cc, Cpi, Cpj, E, Epi, Epj, F, Fpi, Fpj, xt, ztl, ztc)  # z~ = A x~
        # over-relaxed x, z and y steps (z projected on [l, u])
        for k in range(K1):
            for a in range(nv):
                x[k, a] = alpha * xt[k, a] + a1 * x[k, a]
            for i in range(m):
                zr = alpha * ztl[k, i] + a1 * zl[k, i]
                zn = zr + yl[k, i] * rli[k, i]
                if zn < lo[k, i]:
                    zn = lo[k, i]
                elif zn > up[k, i]:
                    zn = up[k, i]
                yl[k, i] += rl[k, i] * (zr - zn)
                zl[k, i] = zn
            for i in range(nc):
                zr = alpha * ztc[k, i] + a1 * zc[k, i]
                zn = zr + yc[k, i] * rci[k, i]
                if zn < lc[k, i]:
                    zn = lc[k, i]
                elif zn > uc[k, i]:
                    zn = uc[k, i]
                yc[k, i] += rc[k, i] * (zr - zn)
                zc[k, i] = zn


@njit(cache=True)
def _polar(v, lo, up):
    """Project a multiplier (step) onto the polar of the recession cone of [lo, up], as OSQP does."""
    if up >= INF_BOUND:
        if lo <= -INF_BOUND:
            return 0.0
        return min(v, 0.0)
    if lo <= -INF_BOUND:
        return max(v, 0.0)
    return v


@njit(cache=True)
def _support(v, lo, up):
    """u' v+ + l' v- after the projection (round-off on infinite sides ignored)."""
    v = _polar(v, lo, up)
    if v > 0.0:
        return up * v
    if v < 0.0:
        return lo * v
    return 0.0


@njit(cache=True)
def residuals(N, cscale, Pc, Ppi, Ppj, qc, Cc, Cpi, Cpj, E, Epi, Epj, F, Fpi, Fpj,
              lo, up, lc, uc, Dv, El, Ec, x, zl, zc, yl, yc, axl, axc, px, aty, out):
    """Unscaled OSQP residuals and tolerances' ingredients into ``out``:

    [prim_res, max|Ax|, max|z|, dual_res, max|Px|, max|A'y|, max|q|,
     gap, max(|x'Px|, |q'x|, |support|), scaled prim ratio, scaled dual ratio, objective]
    """
    K1 = N + 1
    a_mul(N, Cc, Cpi, Cpj, E, Epi, Epj, F, Fpi, Fpj, x, axl, axc)
    p_mul(N, Pc, Ppi, Ppj, x, px)
    at_mul(N, Cc, Cpi, Cpj, E, Epi, Epj, F, Fpi, Fpj, yl, yc, aty)
    pr = ax = zz = 0.0
    spr = sax = szz = 0.0
    supp = 0.0
    for k in range(K1):
        for i in range(zl.shape[1]):
            e = 1.0 / El[k, i]
            d = axl[k, i] - zl[k, i]
            pr = max(pr, abs(e * d))
            ax = max(ax, abs(e * axl[k, i]))
            zz = max(zz, abs(e * zl[k, i]))
            spr = max(spr, abs(d))
            sax = max(sax, abs(axl[k, i]))
            szz = max(szz, abs(zl[k, i]))
            supp += _support(yl[k, i], lo[k, i], up[k, i])
        for i in range(zc.shape[1]):
            e = 1.0 / Ec[k, i]
            d = axc[k, i] - zc[k, i]
            pr = max(pr, abs(e * d))
            ax = max(ax, abs(e * axc[k, i]))
            zz = max(zz, abs(e * zc[k, i]))
            spr = max(spr, abs(d))
            sax = max(sax, abs(axc[k, i]))
            szz = max(szz, abs(zc[k, i]))
            supp += _support(yc[k, i], lc[k, i], uc[k, i])
    dr = npx = naty = nq = 0.0
    sdr = spx = saty = sq = 0.0
    xpx = qx = 0.0
    for k in range(K1):
        for a in range(x.shape[1]):
            di = 1.0 / (Dv[k, a] * cscale)
            g = px[k, a] + qc[k, a] + aty[k, a]
            dr = max(dr, abs(di * g))
            npx = max(npx, abs(di * px[k, a]))
            naty = max(naty, abs(di * aty[k, a]))
            nq = max(nq, abs(di * qc[k, a]))
            sdr = max(sdr, abs(g))
            spx = max(spx, abs(px[k, a]))
            saty = max(saty, abs(aty[k, a]))
            sq = max(sq, abs(qc[k, a]))
            xpx += x[k, a] * px[k, a]
            qx += qc[k, a] * x[k, a]
    ic = 1.0 / cscale
    out[0] = pr
    out[1] = ax
    out[2] = zz
    out[3] = dr
    out[4] = npx
    out[5] = naty
    out[6] = nq
    # duality gap of OSQP 1.x: x'Px + q'x + support of [l, u] at y (unscaled)
    out[7] = (xpx + qx + supp) * ic
    out[8] = max(abs(xpx), max(abs(qx), abs(supp))) * ic
    out[9] = spr / (max(sax, szz) + 1e-30)
    out[10] = sdr / (max(spx, max(saty, sq)) + 1e-30)
    out[11] = (0.5 * xpx + qx) * ic
