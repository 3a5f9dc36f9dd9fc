"""Compiled inner loops of LAMBDA: LtDL factorization, Z-reduction and the MLAMBDA search.

Written in the loop style of RTKLIB's ``lambda.c`` (Takasu), which follows de Jonge & Tiberius
(1996) for the factorization and Chang, Yang & Zhou (2005, MLAMBDA) for the reduction and the
search. Every kernel is plain Python + numpy that numba compiles; ``kernel.py_func`` is the same
code run by the interpreter and is what the benchmark times as the "pure numpy" path.

Measured on this machine (2 cores, benchmarks/lambda_ar.py, simulated dual-frequency DD float
covariances): the compiled path is ~100-400x faster than the interpreted one (n = 10: ~0.03 ms
vs ~4 ms; n = 40: ~0.3 ms vs ~70 ms), so numba is kept. The search is a branchy scalar
loop with data-dependent length, which numpy cannot vectorize, hence the compilation.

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


@njit(cache=True)
def ltdl(Q):
    """Q = L^T diag(D) L. Returns (L, D, status); status NOT_POSITIVE_DEFINITE stops at a D <= 0."""
    n = Q.shape[0]
    A = Q.copy()
    L = np.zeros((n, n))
    D = np.zeros(n)
    for i in range(n - 1, -1, -1):
        D[i] = A[i, i]
        if not D[i] > 0.0:  # also catches NaN
            return L, D, NOT_POSITIVE_DEFINITE
        a = np.sqrt(D[i])
        for j in range(i + 1):
            L[i, j] = A[i, j] / a
        for j in range(i):
            lij = L[i, j]
            for k in range(j + 1):
                A[j, k] -= L[i, k] * lij
        lii = L[i, i]
        for j in range(i + 1):
            L[i, j] /= lii
    return L, D, OK


@njit(cache=True)
def _gauss(L, Z, i, j):
    """Integer Gauss transformation: make |L[i, j]| <= 1/2 by subtracting mu * column i."""
    n = L.shape[0]
    mu = np.floor(L[i, j] + 0.5)
    if mu != 0.0:
        for k in range(i, n):
            L[k, j] -= mu * L[k, i]
        for k in range(n):
            Z[k, j] -= mu * Z[k, i]


@njit(cache=True)
def _perm(L, D, j, delta, Z):
    """Swap ambiguities j and j+1 and update the factorization in place."""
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


@njit(cache=True)
def reduction(L, D):
    """Decorrelate in place (MLAMBDA reduction); returns the integer unimodular Z (float array).

    A permutation is done only if it lowers D[j+1] by more than a relative 1e-12: RTKLIB uses
    an absolute 1e-6, which for well-determined ambiguities (D ~ 1e-5 cycle^2 after a few
    epochs) suppresses useful swaps; a relative margin still rules out swap cycling caused by
    rounding.
    """
    n = D.shape[0]
    Z = np.eye(n)
    j = n - 2
    k = n - 2
    while j >= 0:
        if j <= k:
            for i in range(j + 1, n):
                _gauss(L, Z, i, j)
        delta = D[j] + L[j + 1, j] * L[j + 1, j] * D[j + 1]
        if delta < D[j + 1] * (1.0 - 1e-12):
            _perm(L, D, j, delta, Z)
            k = j
            j = n - 2
        else:
            j -= 1
    return Z


@njit(cache=True)
def search(L, D, zs, m, maxloop):
    """MLAMBDA depth-first search with shrinking ellipsoid for the m best integer vectors.

    Minimizes (z - zs)^T (L^T D L)^{-1} (z - zs). Returns (zn (m, n), s (m,), status), sorted
    by squared norm s ascending. Enumeration starts at index n-1 (see module docstring).
    """
    n = D.shape[0]
    S = np.zeros((n, n))
    dist = np.zeros(n)
    zb = np.zeros(n)
    z = np.zeros(n)
    step = np.zeros(n)
    zn = np.zeros((m, n))
    s = np.full(m, np.inf)
    nn = 0
    imax = 0
    maxdist = np.inf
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
                    zn[nn, :] = z
                    s[nn] = newdist
                    nn += 1
                    if nn == m:
                        maxdist = s[imax]
                else:
                    if newdist < s[imax]:
                        zn[imax, :] = z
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
    order = np.argsort(s)
    return zn[order], s[order], status
