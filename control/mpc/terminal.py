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
    return TerminalSet(lqr, G, g_lb, g_ub, u_lb, u_ub).level(xs, us)


class TerminalSet:
    """terminal_level with the target-independent part (P^-1 and the row
    spreads h' P^-1 h) computed once; only the margins depend on (x_s, u_s)."""

    def __init__(self, lqr: LQR, G: np.ndarray, g_lb, g_ub, u_lb, u_ub):
        G = np.atleast_2d(np.asarray(G, float))
        self.lqr = lqr
        self._G = G
        self._H = np.vstack([G, -lqr.K])
        self._lo = np.concatenate([np.asarray(g_lb, float), np.asarray(u_lb, float)])
        self._hi = np.concatenate([np.asarray(g_ub, float), np.asarray(u_ub, float)])
        Pinv = np.linalg.inv(lqr.P)
        self._spread = np.einsum("ij,jk,ik->i", self._H, Pinv, self._H)

    def level(self, xs: np.ndarray, us: np.ndarray) -> float:
        off = np.concatenate([self._G @ xs, us])
        margin = np.minimum(self._hi - off, off - self._lo)
        if np.any(margin <= 0):
            return 0.0
        finite = np.isfinite(margin) & (self._spread > 0)
        if not np.any(finite):
            return np.inf
        return float(np.min(margin[finite] ** 2 / self._spread[finite]))

    def contains(self, x0: np.ndarray, xs: np.ndarray, us: np.ndarray) -> bool:
        e = np.asarray(x0, float) - xs
        return float(e @ self.lqr.P @ e) <= self.level(xs, us)
