"""Steady-state target of offset-free tracking (thesis 4.3)."""
from __future__ import annotations

import numpy as np
from scipy.linalg import lu_factor, lu_solve


def _target_matrix(A, B, H):
    A, B, H = np.asarray(A, float), np.asarray(B, float), np.atleast_2d(np.asarray(H, float))
    nx, nu = B.shape
    if H.shape[1] != nx:
        raise ValueError(f"target: H must have {nx} columns, got {H.shape}")
    if H.shape[0] != nu:
        raise ValueError(f"target: need as many tracked variables as inputs ({nu}), got {H.shape[0]}")
    M = np.block([[A - np.eye(nx), B], [H, np.zeros((nu, nu))]])
    if np.linalg.cond(M) > 1e12:
        raise ValueError("target: [[A-I, B], [H, 0]] is singular for this choice of tracked variables")
    return M


class SteadyStateTarget:
    """(x_s, u_s) of (4.3) for a fixed model: [[A - I, B], [H, 0]] is factorized once.

    The controller asks for the target twice per sample (terminal-set test and
    the MPC reference); the condition check and LU of the 14x14 system were a
    tenth of a sample's Python time at N = 100 (benchmarks/mpc.py profile).
    """

    def __init__(self, A, B, H, Bd=None, Cd=None):
        M = _target_matrix(A, B, H)
        self.nx, self.nu = np.asarray(B).shape
        self.H = np.atleast_2d(np.asarray(H, float))
        self.Bd = None if Bd is None else np.asarray(Bd, float)
        self.Cd = None if Cd is None else np.asarray(Cd, float)
        self._lu = lu_factor(M)

    def __call__(self, r, d=None):
        r = np.asarray(r, float).ravel()
        if r.size != self.nu:
            raise ValueError(f"target: reference must have {self.nu} entries, got {r.size}")
        rhs = np.concatenate([np.zeros(self.nx), r])
        if d is not None:
            if self.Bd is None or self.Cd is None:
                raise ValueError("target: a disturbance estimate needs the Bd/Cd disturbance model")
            d = np.asarray(d, float).ravel()
            rhs[: self.nx] -= self.Bd @ d
            rhs[self.nx:] -= self.H @ (self.Cd @ d)
        sol = lu_solve(self._lu, rhs)
        return sol[: self.nx], sol[self.nx:]


def steady_state_target(A, B, H, r, Bd=None, Cd=None, d=None):
    """Solve [[A - I, B], [H, 0]] [x_s; u_s] = [-B_d d; r - H C_d d].

    A, B discrete; H (nr, nx) selects the tracked combinations; r (nr,).
    Raises ValueError if the system is not square or singular.
    """
    H = np.atleast_2d(np.asarray(H, float))
    r = np.asarray(r, float).ravel()
    if H.shape[0] != r.size:
        raise ValueError(f"target: H must be ({r.size}, {np.asarray(A).shape[0]}), got {H.shape}")
    return SteadyStateTarget(A, B, H, Bd, Cd)(r, None if d is None else d)
