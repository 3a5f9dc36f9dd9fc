"""The 12-state discrete test model of thesis appendix B.1 (dt = 0.1 s), verbatim.

States [x, y, z, vx, vy, vz, phi, theta, psi, w1, w2, w3]; inputs
[vz_cmd, phi_cmd, theta_cmd, psidot_cmd] (as read from the B matrix columns).
The constraint rows are C x + D u with rows [vx, vy, vz, phi, theta, psi,
u1..u4]. The thesis lists 9 limits for these 10 rows; the listing is applied to
the first 9 rows and the last row (yaw-rate command) is left unbounded here —
a gap in the source, not a choice of ours.
"""
from __future__ import annotations

import numpy as np

from control.mpc.linear_model import LinearModel

DT = 0.1

A = np.array([
    [1, 0, 0, 0.0995, 0, 0, 0.0086, 0.0422, 0, 0.0002, 0.0011, 0],
    [0, 1, 0, 0, 0.0995, 0, -0.0422, 0.0085, 0, -0.0011, 0.0002, 0],
    [0, 0, 1, 0, 0, 0.0885, 0, 0, 0, 0, 0, 0],
    [0, 0, 0, 0.99, 0, 0, 0.1622, 0.7996, 0, 0.0057, 0.0286, 0],
    [0, 0, 0, 0, 0.99, 0, -0.8001, 0.1621, 0, -0.0283, 0.0058, 0],
    [0, 0, 0, 0, 0, 0.779, 0, 0, 0, 0, 0, 0],
    [0, 0, 0, 0, 0, 0, 0.7411, 0, 0, 0.0489, 0, 0],
    [0, 0, 0, 0, 0, 0, 0, 0.7386, 0, 0, 0.0496, 0],
    [0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0.063],
    [0, 0, 0, 0, 0, 0, -3.958, 0, 0, 0.1078, 0, 0],
    [0, 0, 0, 0, 0, 0, 0, -4.015, 0, 0, 0.1141, 0],
    [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.367],
], dtype=float)

B = np.array([
    [0, 0.00043, 0.00228787, 0],
    [0, -0.0021, 0.000463775, 0],
    [0.0115202, 0, 0, 0],
    [0, 0.0166, 0.0885726, 0],
    [0, -0.0820, 0.0179546, 0],
    [0.2212, 0, 0, 0],
    [0, 0.2459, 0, 0],
    [0, 0, 0.266648, 0],
    [0, 0, 0, 0.0366667],
    [0, 3.7604, 0, 0],
    [0, 0, 4.09484, 0],
    [0, 0, 0, 0.633333],
], dtype=float)

C = np.zeros((10, 12))
C[np.arange(6), np.arange(3, 9)] = 1.0
D = np.zeros((10, 4))
D[np.arange(6, 10), np.arange(4)] = 1.0

LOWER = np.array([-3.0, -3.0, -3.0, -0.2, -0.2, -0.2, -0.2, -0.2, -0.2, -np.inf])
UPPER = -LOWER

STATES = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "w1", "w2", "w3")
INPUTS = ("vz_cmd", "phi_cmd", "theta_cmd", "psidot_cmd")


def model() -> LinearModel:
    return LinearModel(A.copy(), B.copy(), STATES, INPUTS, DT)
