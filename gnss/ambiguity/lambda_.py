"""Integer least-squares ambiguity estimation by (M)LAMBDA.

Given float ambiguities a (cycles) with covariance Q (cycles^2), find the m integer vectors with
the smallest squared distance (a - N)^T Q^{-1} (a - N). Steps: LtDL factorization (de Jonge &
Tiberius 1996), Z-transform decorrelation with integer Gauss transformations and permutations,
and the depth-first shrinking search of Chang, Yang & Zhou (2005), as in RTKLIB's ``lambda()``;
the candidates are mapped back with N = Z^{-T} z.

Written here rather than taken from a library: the only Python LAMBDA on PyPI (cssrlib's
``mlambda``) is pure numpy, pulls in a GNSS toolkit with heavy dependencies and exits the
interpreter on a non-positive-definite Q; its search is slower than the compiled one here
(see benchmarks/lambda_ar.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gnss.ambiguity import _kernels as K

_STATUS = {K.OK: "ok", K.LOOP_LIMIT: "search loop limit reached"}


@dataclass(frozen=True)
class Decorrelation:
    """LtDL factorization of the decorrelated covariance Qz = Z^T Q Z = L^T diag(D) L.

    Z: (n, n) integer unimodular matrix, z = Z^T a. L: (n, n) unit lower triangular. D: (n,)
    conditional variances (cycles^2); D[i] is conditioned on i+1..n-1. Zinv: (n, n) integer
    Z^-1 (from :func:`decorrelate`; None for a sub-problem that has no square Z).
    """

    Z: np.ndarray
    L: np.ndarray
    D: np.ndarray
    Zinv: np.ndarray | None = None


@dataclass(frozen=True)
class LambdaResult:
    """Output of :func:`lambda_search`.

    candidates: (m, n) int64, the m best integer ambiguity vectors in the ORIGINAL space, best
        first. sq_norms: (m,) squared norms (a - N)^T Q^{-1} (a - N), ascending (dimensionless).
    Z: (n, n) int64 unimodular decorrelating matrix (z = Z^T a). L, D: LtDL of Z^T Q Z.
    status: "ok", or "search loop limit reached" (then candidates are the best found so far).
    """

    candidates: np.ndarray
    sq_norms: np.ndarray
    Z: np.ndarray
    L: np.ndarray
    D: np.ndarray
    status: str

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def check_inputs(a_float, Q) -> tuple[np.ndarray, np.ndarray]:
    """Validate and return (a (n,), Q (n, n) symmetrized) as float64; ValueError otherwise."""
    a = np.asarray(a_float, dtype=float)
    Qm = np.asarray(Q, dtype=float)
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"a_float must be a non-empty 1-D array, got shape {a.shape}")
    n = a.size
    if Qm.shape != (n, n):
        raise ValueError(f"Q must have shape ({n}, {n}) to match a_float, got {Qm.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.isfinite(a)).tolist()
        raise ValueError(f"a_float has non-finite entries at indices {bad}")
    if not np.all(np.isfinite(Qm)):
        bad = np.argwhere(~np.isfinite(Qm))[0]
        raise ValueError(f"Q has non-finite entries (first at [{bad[0]}, {bad[1]}])")
    scale = np.max(np.abs(Qm))
    asym = np.max(np.abs(Qm - Qm.T))
    if asym > 1e-8 * scale:
        raise ValueError(f"Q is not symmetric (max |Q - Q^T| = {asym:.3g}, max |Q| = {scale:.3g})")
    return a, 0.5 * (Qm + Qm.T)


def decorrelate(Q: np.ndarray) -> Decorrelation:
    """LtDL-factorize and Z-reduce a symmetric positive-definite Q (cycles^2).

    Raises ValueError if Q is not positive definite (a conditional variance D[i] <= 0).
    """
    Qm = np.ascontiguousarray(Q, dtype=float)
    L, D, perm, st = K.ltdl(Qm, True)
    if st != K.OK:
        i = int(np.flatnonzero(~(D > 0))[-1])
        raise ValueError(
            f"Q is not positive definite: conditional variance {D[i]:.3g} <= 0 for ambiguity "
            f"{int(perm[i])} in the LtDL factorization")
    Z = np.ascontiguousarray(np.eye(Qm.shape[0])[:, perm])
    Zinv = Z.T.copy()  # of a permutation; a copy: the reduction updates Z and Zinv apart
    K.reduction(L, D, Z, Zinv)
    # Integer steps on integers are exact in floating point below 2^53.
    if max(np.abs(Z).max(), np.abs(Zinv).max()) >= 2.0 ** 52:
        raise ArithmeticError("the decorrelating Z or its inverse left the exact integer range")
    return Decorrelation(np.rint(Z).astype(np.int64), L, D, np.rint(Zinv).astype(np.int64))


def start_radius(dec: Decorrelation, z_float: np.ndarray, m: int = 2) -> float:
    """The squared radius :func:`search_decorrelated` starts from for the m best (the m-th
    smallest norm of the bootstrapped vector and its neighbours), for searches that share it."""
    z = np.asarray(z_float, dtype=float)
    zf = z - np.floor(z + 0.5)
    # Slightly enlarged so the bounding vectors themselves are not lost to rounding.
    return K.initial_radius(dec.L, dec.D, zf, int(m)) * (1.0 + 1e-9) + 1e-12


def search_decorrelated(dec: Decorrelation, z_float: np.ndarray, m: int = 2,
                        maxloop: int = 10_000_000, radius: float | None = None,
                        start: float | None = None) -> tuple[np.ndarray, np.ndarray, str]:
    """Search the m best integer z given the decorrelated factorization; z-space output.

    The integer part of z_float is removed before the search and added back, so precision and
    the result do not depend on how large the ambiguities are (integer-shift invariance).
    radius: optional cap on the squared norm; then only vectors with norm < radius are found
    and missing candidates have sq_norm inf (their rows are meaningless). start: the
    :func:`start_radius` of (dec, z_float, m) when already known.
    Returns (zc (m, n) int64, sq_norms (m,), status).
    """
    z = np.asarray(z_float, dtype=float)
    z0 = np.floor(z + 0.5)
    zf = z - z0
    r0 = start_radius(dec, z_float, m) if start is None else start
    if radius is not None:
        r0 = min(r0, float(radius))
    zn, s, st = K.search(dec.L, dec.D, zf, int(m), int(maxloop), r0)
    zc = np.rint(zn).astype(np.int64) + z0.astype(np.int64)
    return zc, s, _STATUS[st]


def lambda_search(a_float: np.ndarray, Q: np.ndarray, m: int = 2,
                  maxloop: int = 10_000_000) -> LambdaResult:
    """m best integer least-squares solutions of float ambiguities a_float (cycles), cov Q.

    maxloop bounds the search's node visits (10M is ~0.1-0.2 s here); on reaching it the
    status says so and the candidates are the best found, not necessarily the optimum.
    Raises ValueError on shape mismatch, NaN/inf, asymmetric or non-positive-definite Q, m < 1.
    """
    if int(m) != m or m < 1:
        raise ValueError(f"m (number of candidates) must be a positive integer, got {m!r}")
    a, Qs = check_inputs(a_float, Q)
    dec = decorrelate(Qs)
    # Work on the fractional part: large ambiguities (1e5 cycles) then cost no precision.
    a0 = np.floor(a + 0.5)
    zf = dec.Z.T.astype(float) @ (a - a0)
    zc, s, status = search_decorrelated(dec, zf, int(m), maxloop)
    # N = Z^{-T} z; Z^{-1} is integral because Z is unimodular.
    cands = zc @ dec.Zinv + a0.astype(np.int64)
    return LambdaResult(cands, s, dec.Z, dec.L, dec.D, status)


def compile_kernels() -> None:
    """Load (or, without a numba cache, compile) the search's kernels on a 2-ambiguity problem,
    with the argument types every caller passes (one signature per kernel): a live session does
    it before its streams open, the demo's compile helper ahead of the demo (tools.jit.BESIDE)."""
    lambda_search(np.array([0.3, -0.2]), np.array([[0.02, 0.01], [0.01, 0.03]]))
