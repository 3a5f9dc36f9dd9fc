"""Compiled Gauss-Newton sinusoid fit of the heave estimator (estimation.heave._fit).

Why numba here: the boat refits its heave model once a second over a 50 s window (1250
samples at 25 Hz, two components); the numpy fit spends ~1.3 ms per refit in per-call
overhead of ~100 array operations on (1 + 3K, n) arrays, ~4 % of a simulated landing's CPU
(cProfile / sampling of benchmarks/sim.py). This kernel does the same arithmetic in loops;
tests/test_estimation_fast_paths.py checks it against the numpy reference to round-off.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

# kernels called only from kernels: no CPython/C wrappers to compile (control/qp/ipm_riccati.py)
INNER = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True}

# numba's C helper for LAPACK ?gesv (kind, n, nrhs, a, lda, ipiv, b, ldb) -> info: the routine its
# np.linalg.solve calls (dgesv of scipy.linalg.cython_lapack). Declared by symbol name, not as
# a ctypes pointer, so the kernels that call it stay cacheable.
_xgesv = types.ExternalFunction("numba_xgesv", types.intc(
    types.char, types.intp, types.intp, types.CPointer(types.float64), types.intp,
    types.CPointer(types.int32), types.CPointer(types.float64), types.intp))
_DOUBLE = 100  # ord("d"): the kind argument (a constant: ord() in a kernel compiles numba's unicode support)


@njit(cache=True, **INNER)
def _solve(M, v):
    """np.linalg.solve(M, v) for a square C-contiguous M ((m, m)) and v ((m,)): the same LAPACK
    call on the same copies as numba's, so the same bits, and the same LinAlgError on
    non-finite input or a singular M (estimation.heave stops adding components on it). Why not
    numba's: its copy of v goes through an array slice assignment whose shape check formats an
    error message, which compiles numba's string and repr machinery -- ~4 s of the first
    `coopland demo`'s compilation (numba's compile events, tools.jit)."""
    m = M.shape[0]
    if M.shape[1] != m or v.size != m:
        raise np.linalg.LinAlgError("Incompatible array sizes, system is not dimensionally valid.")
    for r in range(m):
        for c in range(m):
            if not math.isfinite(M[r, c]):
                raise np.linalg.LinAlgError("Array must not contain infs or NaNs.")
    for r in range(m):
        if not math.isfinite(v[r]):
            raise np.linalg.LinAlgError("Array must not contain infs or NaNs.")
    a = np.empty((m, m))  # LAPACK overwrites its matrix: a copy, column-major (a[c, r] = M[r, c])
    for r in range(m):
        for c in range(m):
            a[c, r] = M[r, c]
    b = v.copy()  # overwritten by the solution
    ipiv = np.empty(m, np.int32)
    info = _xgesv(_DOUBLE, m, 1, a.ctypes, m, ipiv.ctypes, b.ctypes, m)
    if info < 0:
        raise RuntimeError("LAPACK dgesv: invalid argument")
    if info > 0:
        raise np.linalg.LinAlgError("Matrix is singular to machine precision.")
    return b


@njit(cache=True, fastmath={"reassoc", "contract"}, **INNER)
def _dot(x, y):
    """x . y over the samples. Reassociation lets the loop vectorize (~3x); the sum then
    differs from numpy's BLAS dot by round-off only."""
    s = 0.0
    for j in range(x.size):
        s += x[j] * y[j]
    return s


@njit(cache=True, **INNER)
def _normal_eq(Jt, y):
    """Normal equations (Jt Jt^T, Jt y) of the rows Jt ((m, n)) against y (n)."""
    m = Jt.shape[0]
    M = np.empty((m, m))
    v = np.empty(m)
    for r in range(m):
        for c in range(r, m):
            M[r, c] = M[c, r] = _dot(Jt[r], Jt[c])
        v[r] = _dot(Jt[r], y)
    return M, v


@njit(cache=True, **INNER)
def _linear_fit(tau, a, w, At, resid):
    """Least-squares c0, α, β of a(τ) = c0 + Σ α_i cos(w_i τ) + β_i sin(w_i τ) at fixed w.
    Writes the design matrix transposed into At ((1 + 2K, n)) and the residual into resid;
    returns the coefficients [c0, α (K), β (K)]."""
    K, n = w.size, tau.size
    m = 1 + 2 * K
    for j in range(n):
        At[0, j] = 1.0
    for i in range(K):
        for j in range(n):
            ph = w[i] * tau[j]
            At[1 + i, j] = math.cos(ph)
            At[1 + K + i, j] = math.sin(ph)
    M, v = _normal_eq(At, a)
    coef = _solve(M, v)
    for j in range(n):
        resid[j] = a[j]
    for r in range(m):
        c = coef[r]
        for j in range(n):
            resid[j] -= c * At[r, j]
    return coef


@njit(cache=True)
def fit(tau, a, w0, max_iter):
    """Gauss-Newton refinement of the frequencies w0 (rad/s) of a(τ) = c0 + Σ α_i cos(w_i τ) +
    β_i sin(w_i τ), as estimation.heave._fit; returns (w, alpha, beta, c0, residual)."""
    n, K = tau.size, w0.size
    span = tau[n - 1] - tau[0]
    lim = math.pi / span  # half an FFT bin (rad/s)
    w = w0.copy()
    Jt = np.empty((1 + 3 * K, n))  # rows: the linear fit's design (1 + 2K), then the frequencies
    At = Jt[:1 + 2 * K]
    resid = np.empty(n)
    coef = _linear_fit(tau, a, w, At, resid)
    for _ in range(max_iter):
        # frequency columns scaled by the window span so the normal matrix is well conditioned
        for i in range(K):
            al, be = coef[1 + i], coef[1 + K + i]
            for j in range(n):
                Jt[1 + 2 * K + i, j] = tau[j] * span * (-al * At[1 + K + i, j] + be * At[1 + i, j])
        M, v = _normal_eq(Jt, resid)
        sol = _solve(M, v)
        big = 0.0
        for i in range(K):
            dw = sol[1 + 2 * K + i] * span
            big = max(big, abs(dw))
            # never move more than half a bin per iteration: keeps GN in the basin it started in
            w[i] += min(max(dw, -lim), lim)
        coef = _linear_fit(tau, a, w, At, resid)
        if big < 1e-6 * lim:
            break
    return w, coef[1:1 + K].copy(), coef[1 + K:].copy(), coef[0], resid
