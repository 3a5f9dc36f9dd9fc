"""Riccati factorization and solve of the interior-point Newton system
(control/qp/ipm_kernels.py): the equality-constrained stage QP with Hessian
H + C' W C, the slacks eliminated stage by stage, O(N (nx^3 + nu^3))."""
from __future__ import annotations

import numpy as np
from numba import njit


# Kernels only ever called from other kernels get no CPython or C-callable wrapper: numba
# otherwise compiles both for each, an argument unboxing per array (_factor has 29), and
# links them into every caller's module -- measured, fresh cache, best of three alternating
# runs: ipm_solve with its callees 17.1 -> 14.2 s of compilation, the same machine code.
INNER = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True}


# Why element copies (assign) instead of slice assignment (dst[...] = src): numba compiles a
# shape check with a formatted error message (its unicode and repr machinery) into every kernel
# with an array-valued setitem -- ~2-3 s of a first run's compilation per kernel family,
# measured with numba's compile events (tools.jit); the copies are the same bits.
@njit(cache=True)
def assign(dst, src):  # pragma: no cover - compiled
    """dst[...] = src for C-contiguous arrays of the same size (any shapes)."""
    if dst.size != src.size:
        raise ValueError("assign: arrays of different sizes")
    d = dst.reshape(dst.size)
    s = src.reshape(src.size)
    for i in range(d.size):
        d[i] = s[i]


@njit(cache=True, fastmath=True, error_model="numpy", **INNER)
def _chol_solve_inplace(M, b, n):  # pragma: no cover - compiled
    """Cholesky of the leading n x n of M (overwritten by L), then solve M y = b in place.
    Returns False if M is not positive definite."""
    for j in range(n):
        d = M[j, j]
        for l in range(j):
            d -= M[j, l] * M[j, l]
        if d <= 0.0:
            return False
        d = np.sqrt(d)
        M[j, j] = d
        for i in range(j + 1, n):
            a = M[i, j]
            for l in range(j):
                a -= M[i, l] * M[j, l]
            M[i, j] = a / d
    return True


@njit(cache=True, fastmath=True, error_model="numpy", **INNER)
def _lsolve(L, b, n):  # pragma: no cover - compiled
    for i in range(n):
        a = b[i]
        for l in range(i):
            a -= L[i, l] * b[l]
        b[i] = a / L[i, i]


@njit(cache=True, fastmath=True, error_model="numpy", **INNER)
def _ltsolve(L, b, n):  # pragma: no cover - compiled
    for i in range(n - 1, -1, -1):
        a = b[i]
        for l in range(i + 1, n):
            a -= L[l, i] * b[l]
        b[i] = a / L[i, i]


# No 'reassoc' here (the other fast-math flags kept): with it, ipm_solve freshly compiled
# in a process and the same ipm_solve loaded from numba's cache gave different last bits
# (a first run on a machine and the next ones, a Dask worker and the process that compiled,
# landed differently; tests/test_kernel_cache_bits.py). Without it they agree, at the same
# speed (12 random stage QPs, N = 40: 8.70 against 8.64 ms median per solve).
_FACTOR_MATH = {"nnan", "ninf", "nsz", "arcp", "afn", "contract"}


@njit(cache=True, fastmath=_FACTOR_MATH, error_model="numpy", **INNER)
def _factor(As, Bs, acnt, aidx, bcnt, bidx, Hx, Hu, hs, gnz, gidx, gval, rk, rg, rgs, rj, rv, W, Hd_s, Hxs, Ls, Ys,
            Ks, Ps, Hk, Hd_u, PA, PB, col):  # pragma: no cover
    """Riccati factorization of the Newton matrix H + C' W C (W the barrier weights per row):
    slack diagonal Hd_s, x-slack coupling Hxs, and per stage the Cholesky factor Ls of
    R_e = H_uu + B' P B, Ys = Ls^-1 B' P A, the feedback Ks = -R_e^-1 B' P A and the cost-to-go
    Hessians Ps. acnt/aidx, bcnt/bidx: the rows of the nonzeros in each column of A and B
    (union over the stages): the products skip the structural zeros. Returns False if R_e
    is not positive definite."""
    N, nx, nu = Bs.shape[0], Bs.shape[1], Bs.shape[2]
    ns = hs.size
    assign(Hk, Hx)
    Hd_u[:, :] = 0.0  # barrier weights of the input rows (added to Hu's diagonal)
    for k in range(N + 1):
        for j in range(ns):
            Hd_s[k, j] = hs[j]
    Hxs[:, :, :] = 0.0
    for i in range(rk.size):
        k, w = rk[i], W[i]
        g = rg[i]
        if g >= 0:
            for q in range(gnz[g]):
                a, ga = gidx[g, q], gval[g, q]
                for q2 in range(gnz[g]):
                    Hk[k, a, gidx[g, q2]] += w * ga * gval[g, q2]
                if rj[i] >= 0:
                    Hxs[k, a, rj[i]] += w * rgs[i] * ga
        if rj[i] >= 0:
            Hd_s[k, rj[i]] += w
        if rv[i] >= 0:
            Hd_u[k, rv[i]] += w
    # eliminate the slacks: ds = -(gs + Hxs' dx) / Hd_s
    for k in range(N + 1):
        for j in range(ns):
            inv = 1.0 / Hd_s[k, j]
            for a in range(nx):
                ca = Hxs[k, a, j]
                if ca != 0.0:
                    for b in range(nx):
                        Hk[k, a, b] -= ca * Hxs[k, b, j] * inv
    assign(Ps[N], Hk[N])
    for k in range(N - 1, -1, -1):
        A, B, P, L = As[k], Bs[k], Ps[k + 1], Ls[k]
        for a in range(nx):
            for b in range(nx):
                acc = 0.0
                for q in range(acnt[b]):
                    l = aidx[b, q]
                    acc += P[a, l] * A[l, b]
                PA[a, b] = acc
            for b in range(nu):
                acc = 0.0
                for q in range(bcnt[b]):
                    l = bidx[b, q]
                    acc += P[a, l] * B[l, b]
                PB[a, b] = acc
        for a in range(nu):
            for b in range(nu):
                acc = Hu[a, b] + (Hd_u[k, a] if a == b else 0.0)
                for q in range(bcnt[a]):
                    l = bidx[a, q]
                    acc += B[l, a] * PB[l, b]
                L[a, b] = acc
            for b in range(nx):
                acc = 0.0
                for q in range(bcnt[a]):
                    l = bidx[a, q]
                    acc += B[l, a] * PA[l, b]
                Ys[k, a, b] = acc
        if not _chol_solve_inplace(L, col, nu):
            return False
        for b in range(nx):
            for a in range(nu):
                col[a] = Ys[k, a, b]
            _lsolve(L, col, nu)
            for a in range(nu):
                Ys[k, a, b] = col[a]
            _ltsolve(L, col, nu)
            for a in range(nu):
                Ks[k, a, b] = -col[a]
        if k > 0:
            Pn = Ps[k]
            for a in range(nx):
                for b in range(a, nx):
                    acc = Hk[k, a, b]
                    for q in range(acnt[a]):
                        l = aidx[a, q]
                        acc += A[l, a] * PA[l, b]
                    for l in range(nu):
                        acc -= Ys[k, l, a] * Ys[k, l, b]
                    Pn[a, b] = acc
                    Pn[b, a] = acc
    return True


@njit(cache=True, fastmath=True, error_model="numpy", **INNER)
def _newton_solve(As, Bs, gx, gs, gu, f, Hd_s, Hxs, Ls, Ys, Ks, Ps, ps, kf, dX, dU, dS, gk, Pf):  # pragma: no cover
    """Newton step (dX, dU, dS) for the gradients gx (N+1, nx), gs (N+1, ns), gu (N, nu) and
    dynamics offsets f (dx_{k+1} = A dx_k + B du_k + f_k, dx_0 = 0) on a _factor result;
    ps (N+1, nx) receives the cost-to-go gradients (the dynamics multipliers' step)."""
    N, nx, nu = Bs.shape[0], Bs.shape[1], Bs.shape[2]
    ns = gs.shape[1]
    assign(gk, gx)
    for k in range(N + 1):
        for j in range(ns):
            inv = gs[k, j] / Hd_s[k, j]
            for a in range(nx):
                gk[k, a] -= Hxs[k, a, j] * inv
    assign(ps[N], gk[N])
    for k in range(N - 1, -1, -1):
        A, B, P, p, L = As[k], Bs[k], Ps[k + 1], ps[k + 1], Ls[k]
        for a in range(nx):
            acc = p[a]
            for b in range(nx):
                acc += P[a, b] * f[k, b]
            Pf[a] = acc
        y = kf[k]
        for a in range(nu):
            acc = gu[k, a]
            for l in range(nx):
                acc += B[l, a] * Pf[l]
            y[a] = acc
        _lsolve(L, y, nu)
        if k > 0:
            for a in range(nx):
                acc = gk[k, a]
                for l in range(nx):
                    acc += A[l, a] * Pf[l]
                for l in range(nu):
                    acc -= Ys[k, l, a] * y[l]
                ps[k, a] = acc
        _ltsolve(L, y, nu)
        for a in range(nu):
            y[a] = -y[a]
    for a in range(nx):
        dX[0, a] = 0.0
    for k in range(N):
        A, B = As[k], Bs[k]
        for a in range(nu):
            acc = kf[k, a]
            for b in range(nx):
                acc += Ks[k, a, b] * dX[k, b]
            dU[k, a] = acc
        for a in range(nx):
            acc = f[k, a]
            for b in range(nx):
                acc += A[a, b] * dX[k, b]
            for b in range(nu):
                acc += B[a, b] * dU[k, b]
            dX[k + 1, a] = acc
    for j in range(ns):
        dS[0, j] = 0.0
    for k in range(1, N + 1):
        for j in range(ns):
            acc = gs[k, j]
            for a in range(nx):
                acc += Hxs[k, a, j] * dX[k, a]
            dS[k, j] = -acc / Hd_s[k, j]
