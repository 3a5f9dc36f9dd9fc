"""Riccati terminal cost, LQR gain and the ellipsoidal terminal set X_f of the
LQR hand-over (thesis 4.2.5 and Algorithm 2)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are


@dataclass(frozen=True)
class LQR:
    """u = u_s - K (x - x_s); P solves the discrete algebraic Riccati equation."""

    P: np.ndarray
    K: np.ndarray


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> LQR:
    try:
        P = solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise ValueError(f"discrete Riccati equation has no stabilizing solution: {e}") from None
    P = 0.5 * (P + P.T)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return LQR(P, K)


def terminal_level(lqr: LQR, xs: np.ndarray, us: np.ndarray, G: np.ndarray, g_lb, g_ub, u_lb, u_ub) -> float:
    """Largest c with {e : e' P e <= c} inside all state rows and LQR input limits.

    Because e' P e does not increase under the LQR (P from the DARE with Q >= 0),
    this sublevel set is positively invariant and constraint-admissible: once the
    state is inside, the LQR keeps it inside and feasible (Algorithm 2's X_f).
    The support of h'e over the ellipsoid is sqrt(c h' P^-1 h).
    """
    Pinv = np.linalg.inv(lqr.P)
    rows = [np.atleast_2d(G), -lqr.K]
    lo = np.concatenate([np.asarray(g_lb, float) - G @ xs, np.asarray(u_lb, float) - us])
    hi = np.concatenate([np.asarray(g_ub, float) - G @ xs, np.asarray(u_ub, float) - us])
    H = np.vstack(rows)
    margin = np.minimum(hi, -lo)
    if np.any(margin <= 0):
        return 0.0
    spread = np.einsum("ij,jk,ik->i", H, Pinv, H)
    finite = np.isfinite(margin) & (spread > 0)
    if not np.any(finite):
        return np.inf
    return float(np.min(margin[finite] ** 2 / spread[finite]))
