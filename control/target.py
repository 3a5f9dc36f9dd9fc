"""Steady-state target of offset-free tracking (thesis 4.3)."""
from __future__ import annotations

import numpy as np


def steady_state_target(A, B, H, r, Bd=None, Cd=None, d=None):
    """Solve [[A - I, B], [H, 0]] [x_s; u_s] = [-B_d d; r - H C_d d].

    A, B discrete; H (nr, nx) selects the tracked combinations; r (nr,).
    Raises ValueError if the system is not square or singular.
    """
    A, B, H = np.asarray(A, float), np.asarray(B, float), np.atleast_2d(np.asarray(H, float))
    nx, nu = B.shape
    r = np.asarray(r, float).ravel()
    if H.shape != (r.size, nx):
        raise ValueError(f"target: H must be ({r.size}, {nx}), got {H.shape}")
    if r.size != nu:
        raise ValueError(f"target: need as many tracked variables as inputs ({nu}), got {r.size}")
    M = np.block([[A - np.eye(nx), B], [H, np.zeros((r.size, nu))]])
    rhs = np.concatenate([np.zeros(nx), r])
    if d is not None:
        d = np.asarray(d, float).ravel()
        rhs[:nx] -= np.asarray(Bd) @ d
        rhs[nx:] -= H @ (np.asarray(Cd) @ d)
    if np.linalg.cond(M) > 1e12:
        raise ValueError("target: [[A-I, B], [H, 0]] is singular for this choice of tracked variables")
    sol = np.linalg.solve(M, rhs)
    return sol[:nx], sol[nx:]
