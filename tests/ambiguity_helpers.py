"""Independent references for the ambiguity tests: brute-force ILS and random problems."""

from __future__ import annotations

import numpy as np


def sq_norm(a, Qinv, N):
    """(a - N)^T Q^-1 (a - N) for each row of N."""
    r = np.atleast_2d(N) - a
    return np.einsum("ij,jk,ik->i", r, Qinv, r)


def brute_force(a, Q, m=2):
    """The m best integer vectors by exhaustive enumeration of a box that provably holds them.

    The box bound: every N with norm <= chi2 satisfies |N_i - a_i| <= sqrt(chi2 Q_ii). chi2 is
    the m-th smallest norm among round(a) and its unit-step neighbours, an upper bound on the
    m-th best norm. Returns (N (m, n), norms (m,)), or raises if the box is too big.
    """
    a = np.asarray(a, float)
    n = a.size
    Qinv = np.linalg.inv(Q)
    seeds = []
    for base in (np.rint(a), _bootstrap(a, Q)):
        seeds += [base] + [base + s * e for e in np.eye(n) for s in (1, -1)]
    seeds = np.unique(np.array(seeds), axis=0)  # distinct vectors, else chi2 is too small
    chi2 = np.sort(sq_norm(a, Qinv, seeds))[m - 1] * (1 + 1e-9)
    half = np.sqrt(chi2 * np.diag(Q))
    ranges = [np.arange(np.ceil(a[i] - half[i]), np.floor(a[i] + half[i]) + 1) for i in range(n)]
    size = np.prod([len(r) for r in ranges], dtype=float)
    if size > 4e6:
        raise RuntimeError(f"brute-force box too large ({size:.0f} points)")
    grid = np.stack(np.meshgrid(*ranges, indexing="ij"), -1).reshape(-1, n)
    d = sq_norm(a, Qinv, grid)
    idx = np.argsort(d, kind="stable")[:m]
    return grid[idx].astype(np.int64), d[idx]


def _bootstrap(a, Q):
    """Sequential conditional rounding in the original order (only to tighten the box)."""
    n = a.size
    x = a.copy()
    N = np.zeros(n)
    Qc = Q.copy()
    for i in range(n):
        N[i] = np.rint(x[i])
        g = Qc[:, i] / Qc[i, i]
        x = x - g * (x[i] - N[i])
        Qc = Qc - np.outer(g, Qc[i, :])
    return N


def random_problem(rng, n, corr=0.95, scale=1.0):
    """Correlated SPD covariance (cycles^2) and float ambiguities around random integers.

    Q = S (corr * 11^T + (1 - corr) * W) S with W a random Wishart-like SPD and S random
    scales: high correlation like DD ambiguities sharing a baseline.
    """
    A = rng.normal(size=(n, n))
    W = A @ A.T / n + 0.05 * np.eye(n)
    C = corr * np.outer(np.ones(n), np.ones(n)) * np.mean(np.diag(W)) + (1 - corr) * W
    s = scale * rng.uniform(0.5, 1.5, n)
    Q = C * np.outer(s, s)
    N = rng.integers(-50, 50, n)
    a = N + rng.multivariate_normal(np.zeros(n), Q)
    return a, Q
