"""Filter consistency checks: error state against a known truth, NEES and its chi-square bounds."""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2

from estimation.quaternion import quat_log, quat_multiply
from estimation.vehicle_model import NE


def error_state(x_true: np.ndarray, x_est: np.ndarray) -> np.ndarray:
    """Error state (truth minus estimate) of (2, 16) nominal states, in the filter's error
    coordinates: δp, δv (ENU), δθ with R_true = Exp(δθ) R_est (ENU rad), δb_a, δb_g; shape (30,)."""
    x_true = np.asarray(x_true, dtype=float)
    x_est = np.asarray(x_est, dtype=float)
    if x_true.shape != (2, 16) or x_est.shape != (2, 16):
        raise ValueError(f"states must have shape (2, 16), got {x_true.shape} and {x_est.shape}")
    e = np.empty(2 * NE)
    for i in (0, 1):
        a, b = x_true[i], x_est[i]
        qe_inv = b[6:10] * np.array([1.0, -1.0, -1.0, -1.0])
        e[NE * i:NE * i + 6] = a[0:6] - b[0:6]
        e[NE * i + 6:NE * i + 9] = quat_log(quat_multiply(a[6:10], qe_inv))
        e[NE * i + 9:NE * i + 15] = a[10:16] - b[10:16]
    return e


def nees(e: np.ndarray, P: np.ndarray) -> float:
    """Normalized estimation error squared e^T P^-1 e."""
    L = np.linalg.cholesky(P)
    w = np.linalg.solve(L, e)
    return float(w @ w)


def nees_bounds(dof: int, n_runs: int = 1, prob: float = 0.95) -> tuple[float, float]:
    """Two-sided `prob` interval of the NEES averaged over n_runs independent runs
    (n_runs * mean NEES ~ chi2(n_runs * dof))."""
    lo = chi2.ppf(0.5 * (1.0 - prob), dof * n_runs) / n_runs
    hi = chi2.ppf(0.5 * (1.0 + prob), dof * n_runs) / n_runs
    return float(lo), float(hi)
