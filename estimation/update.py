"""Measurement models and the stacked partial update (thesis Algorithm 4).

Each measurement contributes its own rows of H, R and the innovation y; whatever subset arrived
in a step (including none) is stacked into one update. This is the numpy reference
implementation (EkfConfig(use_numba=False)); kernels.assemble_rows / kernels.update_joint do
the same arithmetic compiled, and the tests check the two against each other.

A measurement taken τ = t_filter - t_meas seconds before the filter time (at most one step) is
compared with the state moved back along its velocity, h = p - τ v, so it is applied at the
time it was taken rather than at the step time.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.stats import chi2

from estimation.measurements import (GnssFix, HeadingFix, HeightFix, Measurement, RelativeBaseline,
                                     SharedState, vehicle_index)
from estimation.quaternion import quat_to_rot, wrap_angle
from estimation.vehicle_model import NE

MAX_ROWS = 32


def gate_thresholds(prob: float) -> dict[int, float]:
    """Chi-square innovation gate d^2 thresholds for 1..6 measurement rows at probability `prob`."""
    if not (0.0 < prob < 1.0):
        raise ValueError(f"gate probability must be in (0, 1), got {prob}")
    return dict(_gate_thresholds(float(prob)))


@lru_cache(maxsize=16)
def _gate_thresholds(prob: float) -> tuple:
    # scipy's chi2.ppf costs ~1 ms for the six values, paid twice per filter (config and filter)
    # and so per simulated landing: computed once per probability
    return tuple((d, float(chi2.ppf(prob, d))) for d in range(1, 7))


def measurement_rows(m: Measurement) -> int:
    """Number of H rows measurement `m` contributes."""
    if isinstance(m, GnssFix):
        return 3 if m.vel is None else 6
    if isinstance(m, (RelativeBaseline,)):
        return 3
    if isinstance(m, SharedState):
        return 6
    return 1


def _pos_rows(H, y, r0, X, i, z, tau):
    """Rows of a position measurement of vehicle i taken tau s before the filter time."""
    e = NE * i
    x = X[i]
    for k in range(3):
        H[r0 + k, e + k] = 1.0
        H[r0 + k, e + 3 + k] = -tau
        y[r0 + k] = z[k] - (x[k] - tau * x[3 + k])


def _vel_rows(H, y, r0, X, i, z):
    e = NE * i
    for k in range(3):
        H[r0 + k, e + 3 + k] = 1.0
        y[r0 + k] = z[k] - X[i, 3 + k]


def write_rows(m: Measurement, X: np.ndarray, tau: float, H: np.ndarray, y: np.ndarray,
               R: np.ndarray, r0: int) -> int:
    """Write measurement `m`'s rows into H, y, R starting at row r0 (rows already zero); return
    the number of rows written. X is the (2, 16) nominal state at the filter time."""
    if isinstance(m, GnssFix):
        i = vehicle_index(m.vehicle)
        _pos_rows(H, y, r0, X, i, m.pos, tau)
        R[r0:r0 + 3, r0:r0 + 3] = m.pos_cov
        if m.vel is None:
            return 3
        _vel_rows(H, y, r0 + 3, X, i, m.vel)
        R[r0 + 3:r0 + 6, r0 + 3:r0 + 6] = m.vel_cov
        return 6
    if isinstance(m, SharedState):
        i = vehicle_index(m.vehicle)
        _pos_rows(H, y, r0, X, i, m.pos, tau)
        _vel_rows(H, y, r0 + 3, X, i, m.vel)
        R[r0:r0 + 6, r0:r0 + 6] = m.cov
        return 6
    if isinstance(m, RelativeBaseline):
        for k in range(3):
            H[r0 + k, k] = 1.0
            H[r0 + k, 3 + k] = -tau
            H[r0 + k, NE + k] = -1.0
            H[r0 + k, NE + 3 + k] = tau
            pred = (X[0, k] - tau * X[0, 3 + k]) - (X[1, k] - tau * X[1, 3 + k])
            y[r0 + k] = m.baseline[k] - pred
        R[r0:r0 + 3, r0:r0 + 3] = m.cov
        return 3
    if isinstance(m, HeightFix):
        i = vehicle_index(m.vehicle)
        e = NE * i
        H[r0, e + 2] = 1.0
        H[r0, e + 5] = -tau
        y[r0] = m.height - (X[i, 2] - tau * X[i, 5])
        R[r0, r0] = m.var
        return 1
    if isinstance(m, HeadingFix):
        i = vehicle_index(m.vehicle)
        Rm = quat_to_rot(X[i, 6:10])
        c = Rm[0, 0] ** 2 + Rm[1, 0] ** 2
        if c < 1e-6:
            # body x-axis (nearly) vertical: yaw undefined, the row would carry no information
            return -1
        # yaw = atan2(R10, R00) under R -> Exp(δθ) R: dR = [δθ]x R, differentiated at δθ = 0
        e = NE * i + 6
        H[r0, e + 0] = -Rm[0, 0] * Rm[2, 0] / c
        H[r0, e + 1] = -Rm[1, 0] * Rm[2, 0] / c
        H[r0, e + 2] = 1.0
        y[r0] = wrap_angle(m.yaw - math.atan2(Rm[1, 0], Rm[0, 0]))
        R[r0, r0] = m.var
        return 1
    raise ValueError(f"unsupported measurement type {type(m).__name__}")


def joseph_update(P: np.ndarray, H: np.ndarray, R: np.ndarray, y: np.ndarray,
                  PHt: np.ndarray | None = None, S: np.ndarray | None = None):
    """Kalman update of error-state covariance P with stacked rows H (m x n), R (m x m),
    innovation y (m,); PHt = P H^T and S = H P H^T + R may be passed when already computed.
    Returns (dx, P_post) using the Joseph form P+ = (I - K H) P (I - K H)^T + K R K^T, which
    stays symmetric positive semi-definite even for a slightly wrong gain.
    Raises np.linalg.LinAlgError if S is not positive definite."""
    if PHt is None:
        PHt = P @ H.T
    if S is None:
        S = H @ PHt + R
    L = np.linalg.cholesky(S)  # raises LinAlgError when S is not positive definite
    # K^T = S^-1 H P via two triangular-structured solves instead of an explicit inverse
    Kt = np.linalg.solve(L.T, np.linalg.solve(L, PHt.T))
    K = Kt.T
    dx = K @ y
    IKH = -K @ H
    IKH[np.diag_indices_from(IKH)] += 1.0
    Pn = IKH @ P @ IKH.T + K @ R @ Kt
    Pn += Pn.T
    Pn *= 0.5
    return dx, Pn


def mahalanobis2(S: np.ndarray, y: np.ndarray) -> float:
    """Squared Mahalanobis distance y^T S^-1 y; inf when S is not positive definite."""
    try:
        L = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        return math.inf
    w = np.linalg.solve(L, y)
    return float(w @ w)


__all__ = ["MAX_ROWS", "measurement_rows", "write_rows", "joseph_update", "mahalanobis2",
           "gate_thresholds"]
