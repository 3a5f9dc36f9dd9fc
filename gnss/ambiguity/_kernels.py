"""Compiled inner loops of LAMBDA: LtDL factorization, Z-reduction and the MLAMBDA search.

Written in the loop style of RTKLIB's ``lambda.c`` (Takasu), which follows de Jonge & Tiberius
(1996) for the factorization and Chang, Yang & Zhou (2005, MLAMBDA) for the reduction and the
search. Every kernel is plain Python + numpy that numba compiles; ``kernel.py_func`` is the same
code run by the interpreter and is what the benchmark times as the "pure numpy" path.

Measured on this machine (2 cores, benchmarks/lambda_ar.py, simulated dual-frequency DD float
covariances, whole lambda_search, two runs under different load): compiled 0.07-0.08 /
0.17-0.18 / 0.25-0.27 ms at n = 10 / 20 / 30, against 1.7-6.4 / 13-32 / 68-85 ms for the
same kernels interpreted (25-320x) and 3-7 / 15-31 / 56-64 ms for cssrlib's vectorized-numpy
mlambda, so numba is kept. The search is a branchy scalar loop of data-dependent length and
the reduction a chain of dependent rank-2 updates: neither vectorizes in numpy beyond a row.

Conventions (all row-major numpy, indices as in RTKLIB):
  Q = L^T diag(D) L, L unit lower triangular; D[n-1] is the unconditional variance of the last
  ambiguity and D[i] the variance of ambiguity i conditioned on i+1..n-1, so the search and the
  bootstrap run from index n-1 down to 0. z = Z^T a, Qz = Z^T Q Z.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Status codes shared with lambda_.py.
OK = 0
NOT_POSITIVE_DEFINITE = 1
LOOP_LIMIT = 2


# Why hand-written sorts and element loops below instead of np.sort / np.argsort, slice
# assignment and fancy indexing: numba compiles its quicksort and the shape-checking (with
# formatted error message) paths of those array operations into every kernel using them --
# measured, 4.8 s and 1.8 s of the 13.4 s of CPU that a first `coopland post` spent compiling
# the LAMBDA kernels. The arrays sorted here hold m (1-2) or n + 1 (<= ~100) values.
@njit(cache=True)
def _sort_nan_last(x, order=None):
    """Stable insertion sort of x in place, NaN last (np.sort's order; for fewer than 15
    values also numba's np.argsort, an insertion sort there); ``order`` permuted alike."""
    for i in range(1, x.shape[0]):
        v = x[i]
        o = order[i] if order is not None else 0
        j = i - 1
        while j >= 0 and (x[j] > v or (x[j] != x[j] and v == v)):
            x[j + 1] = x[j]
            if order is not None:
                order[j + 1] = order[j]
            j -= 1
        x[j + 1] = v
        if order is not None:
            order[j + 1] = o


@njit(cache=True)
def ltdl(Q, pivot):
    """Q[perm][:, perm] = L^T diag(D) L. Returns (L, D, perm, status).

    pivot=True: symmetric pivoting of MLAMBDA (Chang et al. 2005, sec. 3.1): at each step
    (from the last index down) the smallest remaining diagonal of the Schur complement is
    moved to the current position, so D comes out nearly decreasing and the reduction needs
    far fewer permutations (measured on the simulated DD covariances, n = 60: 1504 -> 341
    swaps, reduction 1.15 ms -> 0.20 ms). pivot=False: plain factorization, perm = identity
    (RTKLIB's ``LD``). status NOT_POSITIVE_DEFINITE stops at a pivot D <= 0 (or NaN).
    """
    n = Q.shape[0]
    A = Q.copy()
    L = np.zeros((n, n))
    D = np.zeros(n)
    perm = np.empty(n, np.int64)
    for i in range(n):
        perm[i] = i
    for i in range(n - 1, -1, -1):
        if pivot:
            p = i
            for j in range(i):
                if A[j, j] < A[p, p]:
                    p = j
            if p != i:
                for c in range(n):
                    t = A[p, c]
                    A[p, c] = A[i, c]
                    A[i, c] = t
                for r in range(n):
                    t = A[r, p]
                    A[r, p] = A[r, i]
                    A[r, i] = t
                for r in range(i + 1, n):
                    t = L[r, p]
                    L[r, p] = L[r, i]
                    L[r, i] = t
                tp = perm[p]
                perm[p] = perm[i]
                perm[i] = tp
        D[i] = A[i, i]
        if not D[i] > 0.0:  # also catches NaN
            return L, D, perm, NOT_POSITIVE_DEFINITE
        L[i, i] = 1.0
        for j in range(i):
            L[i, j] = A[i, j] / D[i]
        # Schur complement of the leading block, kept full and symmetric for the pivoting.
        for j in range(i):
            lij = L[i, j]
            for k in range(i):
                A[j, k] -= lij * A[i, k]
    return L, D, perm, OK


@njit(cache=True)
def _gauss(L, Z, Zi, i, j):
    """Integer Gauss transformation: make |L[i, j]| <= 1/2 by subtracting mu * column i; the
    inverse Zi of Z gets mu * row j added to row i (Z G with G = I - mu e_i e_j^T, whose
    inverse is I + mu e_i e_j^T)."""
    n = L.shape[0]
    mu = np.floor(L[i, j] + 0.5)
    if mu != 0.0:
        for k in range(i, n):
            L[k, j] -= mu * L[k, i]
        for k in range(n):
            Z[k, j] -= mu * Z[k, i]
        for k in range(n):
            Zi[i, k] += mu * Zi[j, k]


@njit(cache=True)
def _perm(L, D, j, delta, Z, Zi):
    """Swap ambiguities j and j+1 and update the factorization in place (columns j, j+1 of Z,
    rows j, j+1 of its inverse Zi)."""
    n = L.shape[0]
    eta = D[j] / delta
    lam = D[j + 1] * L[j + 1, j] / delta
    D[j] = eta * D[j + 1]
    D[j + 1] = delta
    for k in range(j):
        a0 = L[j, k]
        a1 = L[j + 1, k]
        L[j, k] = -L[j + 1, j] * a0 + a1
        L[j + 1, k] = eta * a0 + lam * a1
    L[j + 1, j] = lam
    for k in range(j + 2, n):
        t = L[k, j]
        L[k, j] = L[k, j + 1]
        L[k, j + 1] = t
    for k in range(n):
        t = Z[k, j]
        Z[k, j] = Z[k, j + 1]
        Z[k, j + 1] = t
        t = Zi[j, k]
        Zi[j, k] = Zi[j + 1, k]
        Zi[j + 1, k] = t


@njit(cache=True)
def reduction(L, D, Z, Zi):
    """Decorrelate L, D in place (LAMBDA reduction as in RTKLIB); Z (float, unimodular, e.g.
    the pivoting permutation) is updated in place so that Z^T Q Z = L^T diag(D) L holds, and
    Zi (its inverse on entry) so that it stays Z^-1: the integer transformations are exact in
    floating point, so the inverse comes out exact, without inverting Z afterwards.

    A permutation is done only if it lowers D[j+1] by more than a relative 1e-12: RTKLIB uses
    an absolute 1e-6, which for well-determined ambiguities (D ~ 1e-5 cycle^2 after a few
    epochs) suppresses useful swaps; a relative margin still rules out swap cycling caused by
    rounding.
    """
    n = D.shape[0]
    j = n - 2
    k = n - 2
    while j >= 0:
        if j <= k:
            for i in range(j + 1, n):
                _gauss(L, Z, Zi, i, j)
        delta = D[j] + L[j + 1, j] * L[j + 1, j] * D[j + 1]
        if delta < D[j + 1] * (1.0 - 1e-12):
            _perm(L, D, j, delta, Z, Zi)
            k = j
            j = n - 2
        else:
            j -= 1


@njit(cache=True)
def initial_radius(L, D, zs, m):
    """Upper bound of the m-th smallest squared norm, to start the search with a finite radius.

    de Jonge & Tiberius (1996) "chistart": the bootstrapped (sequentially rounded) vector and
    its n neighbours (one level rounded the other way, the levels below re-bootstrapped) are
    n + 1 distinct integer vectors, so the m-th smallest of their norms bounds the m-th best.
    Without it the shrinking search's first radius comes from the zig-zag at level 0, which
    can be 1/D[0] and makes the search explode when all D are small (measured: random SPD
    Q, n = 40, cond 6e6: 159 ms -> see benchmarks/lambda_ar.py "rand" rows). O(n^3 / 3).
    Returns inf when m > n + 1.
    """
    n = D.shape[0]
    if m > n + 1:
        return np.inf
    S = np.zeros((n, n))
    zb = np.zeros(n)
    z = np.zeros(n)
    dist = np.zeros(n)
    norms = np.zeros(n + 1)
    zb[n - 1] = zs[n - 1]
    for k in range(n - 1, -1, -1):
        z[k] = np.floor(zb[k] + 0.5)
        y = zb[k] - z[k]
        d = dist[k] + y * y / D[k]
        if k > 0:
            dist[k - 1] = d
            dz = z[k] - zb[k]
            for i in range(k):
                S[k - 1, i] = S[k, i] + dz * L[k, i]
            zb[k - 1] = zs[k - 1] + S[k - 1, k - 1]
        else:
            norms[n] = d
    srow = np.zeros(n)
    for k in range(n):
        y = zb[k] - z[k]
        zk = z[k] + (-1.0 if y <= 0.0 else 1.0)
        yk = zb[k] - zk
        d = dist[k] + yk * yk / D[k]
        for i in range(k):
            srow[i] = S[k, i] + (zk - zb[k]) * L[k, i]
        for j in range(k - 1, -1, -1):
            zbj = zs[j] + srow[j]
            zj = np.floor(zbj + 0.5)
            yj = zbj - zj
            d += yj * yj / D[j]
            for i in range(j):
                srow[i] += (zj - zbj) * L[j, i]
        norms[k] = d
    _sort_nan_last(norms)
    return norms[m - 1]


@njit(cache=True)
def search(L, D, zs, m, maxloop, radius=np.inf):
    """MLAMBDA depth-first search with shrinking ellipsoid for the m best integer vectors.

    Minimizes (z - zs)^T (L^T D L)^{-1} (z - zs). Returns (zn (m, n), s (m,), status), sorted
    by squared norm s ascending. Enumeration starts at index n-1 (see module docstring).
    radius: initial squared radius; must be >= the m-th best norm (see initial_radius).
    """
    n = D.shape[0]
    S = np.zeros((n, n))
    dist = np.zeros(n)
    zb = np.zeros(n)
    z = np.zeros(n)
    step = np.zeros(n)
    zn = np.zeros((m, n))
    s = np.empty(m)
    for i in range(m):
        s[i] = np.inf
    nn = 0
    imax = 0
    maxdist = radius
    k = n - 1
    zb[k] = zs[k]
    z[k] = np.floor(zb[k] + 0.5)
    y = zb[k] - z[k]
    step[k] = -1.0 if y <= 0.0 else 1.0
    status = LOOP_LIMIT
    for _ in range(maxloop):
        newdist = dist[k] + y * y / D[k]
        if newdist < maxdist:
            if k != 0:
                k -= 1
                dist[k] = newdist
                dz = z[k + 1] - zb[k + 1]
                for i in range(k + 1):
                    S[k, i] = S[k + 1, i] + dz * L[k + 1, i]
                zb[k] = zs[k] + S[k, k]
                z[k] = np.floor(zb[k] + 0.5)
                y = zb[k] - z[k]
                step[k] = -1.0 if y <= 0.0 else 1.0
            else:
                if nn < m:
                    if nn == 0 or newdist > s[imax]:
                        imax = nn
                    for i in range(n):
                        zn[nn, i] = z[i]
                    s[nn] = newdist
                    nn += 1
                    if nn == m:
                        maxdist = s[imax]
                else:
                    if newdist < s[imax]:
                        for i in range(n):
                            zn[imax, i] = z[i]
                        s[imax] = newdist
                        imax = 0
                        for i in range(1, m):
                            if s[i] > s[imax]:
                                imax = i
                    maxdist = s[imax]
                z[0] += step[0]
                y = zb[0] - z[0]
                step[0] = -step[0] - (-1.0 if step[0] <= 0.0 else 1.0)
        else:
            if k == n - 1:
                status = OK
                break
            k += 1
            z[k] += step[k]
            y = zb[k] - z[k]
            step[k] = -step[k] - (-1.0 if step[k] <= 0.0 else 1.0)
    order = np.empty(m, np.int64)
    for i in range(m):
        order[i] = i
    _sort_nan_last(s, order)
    zo = np.empty((m, n))
    for i in range(m):
        for j in range(n):
            zo[i, j] = zn[order[i], j]
    return zo, s, status
