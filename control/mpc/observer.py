"""Offset-free disturbance observer (thesis 4.2.1).

Augmented model x+ = A x + B u + B_d d, d+ = d, y = C x + C_d d. Following the
thesis, [B_d; C_d] is an orthonormal basis of the null space of [A' - I, C'],
which makes [[A - I, B_d], [C, C_d]] full rank (detectability of the augmented
pair) with n_d = n_y. The gain is the steady-state Kalman gain of the augmented
system, which is stable by construction; stability is checked anyway.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import null_space, solve_discrete_are


def disturbance_model(A: np.ndarray, C: np.ndarray):
    """(B_d, C_d) from the null space of [A' - I, C'] (orthonormal columns)."""
    nx = A.shape[0]
    Z = null_space(np.hstack([A.T - np.eye(nx), C.T]))
    return Z[:nx], Z[nx:]


@dataclass
class DisturbanceObserver:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    L: np.ndarray
    xhat: np.ndarray
    dhat: np.ndarray

    @classmethod
    def design(cls, A, B, C=None, q_x: float = 1e-4, q_d: float = 1e-2, r_y: float = 1e-4, x0=None):
        """Kalman-gain observer: process noise q_x (states), q_d (disturbances), measurement r_y."""
        A, B = np.asarray(A, float), np.asarray(B, float)
        nx = A.shape[0]
        C = np.eye(nx) if C is None else np.asarray(C, float)
        Bd, Cd = disturbance_model(A, C)
        nd = Bd.shape[1]
        Aa = np.block([[A, Bd], [np.zeros((nd, nx)), np.eye(nd)]])
        Ca = np.hstack([C, Cd])
        Qn = np.diag(np.r_[np.full(nx, q_x), np.full(nd, q_d)])
        Rn = np.eye(C.shape[0]) * r_y
        try:
            S = solve_discrete_are(Aa.T, Ca.T, Qn, Rn)
        except (np.linalg.LinAlgError, ValueError) as e:
            raise ValueError(f"observer design failed (augmented system not detectable?): {e}") from None
        L = S @ Ca.T @ np.linalg.inv(Ca @ S @ Ca.T + Rn)
        rho = max(abs(np.linalg.eigvals((np.eye(nx + nd) - L @ Ca) @ Aa)))
        if rho >= 1.0:
            raise ValueError(f"observer error dynamics unstable (spectral radius {rho:.4f})")
        x0 = np.zeros(nx) if x0 is None else np.asarray(x0, float)
        return cls(A, B, C, Bd, Cd, L, x0.copy(), np.zeros(nd))

    @property
    def error_dynamics(self) -> np.ndarray:
        nx, nd = self.A.shape[0], self.Bd.shape[1]
        Aa = np.block([[self.A, self.Bd], [np.zeros((nd, nx)), np.eye(nd)]])
        return (np.eye(nx + nd) - self.L @ np.hstack([self.C, self.Cd])) @ Aa

    def reset(self, y):
        """Initialise from a measurement (zero disturbance)."""
        self.xhat = np.linalg.lstsq(self.C, np.asarray(y, float), rcond=None)[0]
        self.dhat = np.zeros_like(self.dhat)

    def correct(self, y):
        """Measurement update with y; returns (xhat, dhat) to hand to the MPC."""
        innov = np.asarray(y, float) - self.C @ self.xhat - self.Cd @ self.dhat
        corr = self.L @ innov
        nx = self.A.shape[0]
        self.xhat = self.xhat + corr[:nx]
        self.dhat = self.dhat + corr[nx:]
        return self.xhat.copy(), self.dhat.copy()

    def predict(self, u):
        """Time update with the applied input u."""
        self.xhat = self.A @ self.xhat + self.B @ np.asarray(u, float) + self.Bd @ self.dhat
