"""Compiled (numba) kernels of the 50 Hz filter step.

Why numba here: the numpy implementation in vehicle_model.py / update.py is correct but spends
~0.35 ms per step in per-call overhead of many tiny (3x3 .. 30x30) array operations, against a
0.1 ms goal (measured by benchmarks/estimation.py). These kernels do the same arithmetic in one
compiled call each; tests/test_estimation_kernels.py checks them against the numpy versions.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# noise row layout: accel_nd, gyro_nd, accel_bias_rw, gyro_bias_rw, free_accel_nd, free_rot_nd
G = -9.80665


@njit(cache=True)
def _rot(q, R):
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[0, 1] = 2.0 * (x * y - w * z)
    R[0, 2] = 2.0 * (x * z + w * y)
    R[1, 0] = 2.0 * (x * y + w * z)
    R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[1, 2] = 2.0 * (y * z - w * x)
    R[2, 0] = 2.0 * (x * z - w * y)
    R[2, 1] = 2.0 * (y * z + w * x)
    R[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@njit(cache=True)
def _qmul_exp(q, v, left):
    """q <- q ⊗ Exp(v) (left=False) or Exp(v) ⊗ q (left=True), normalised, w >= 0."""
    ang = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if ang < 1e-12:
        bw, bx, by, bz = 1.0 - ang * ang / 8.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2]
    else:
        s = math.sin(0.5 * ang) / ang
        bw, bx, by, bz = math.cos(0.5 * ang), s * v[0], s * v[1], s * v[2]
    aw, ax, ay, az = q[0], q[1], q[2], q[3]
    if left:
        aw, ax, ay, az, bw, bx, by, bz = bw, bx, by, bz, aw, ax, ay, az
    rw = aw * bw - ax * bx - ay * by - az * bz
    rx = aw * bx + ax * bw + ay * bz - az * by
    ry = aw * by - ax * bz + ay * bw + az * bx
    rz = aw * bz + ax * by - ay * bx + az * bw
    n = math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
    if rw < 0.0:
        n = -n
    q[0], q[1], q[2], q[3] = rw / n, rx / n, ry / n, rz / n


@njit(cache=True)
def predict_joint(X, P, F, Q, f, w, use_imu, dt, noise):
    """Advance the (2, 16) nominal state X and the 30x30 covariance P by dt (s), in place.
    f, w: (2, 3) IMU specific force / rate (FLU); use_imu: (2,) bool (False: free model);
    noise: (2, 6) rows as ProcessNoise. F, Q: 30x30 work arrays."""
    F[:, :] = 0.0
    Q[:, :] = 0.0
    R = np.empty((3, 3))
    for i in range(2):
        o = 15 * i
        x = X[i]
        for k in range(15):
            F[o + k, o + k] = 1.0
        for k in range(3):
            F[o + k, o + 3 + k] = dt
        if use_imu[i]:
            _rot(x[6:10], R)
            fb0, fb1, fb2 = f[i, 0] - x[10], f[i, 1] - x[11], f[i, 2] - x[12]
            a0 = R[0, 0] * fb0 + R[0, 1] * fb1 + R[0, 2] * fb2
            a1 = R[1, 0] * fb0 + R[1, 1] * fb1 + R[1, 2] * fb2
            a2 = R[2, 0] * fb0 + R[2, 1] * fb1 + R[2, 2] * fb2
            acc = (a0, a1, a2 + G)
            for k in range(3):
                x[k] += x[3 + k] * dt + 0.5 * dt * dt * acc[k]
                x[3 + k] += acc[k] * dt
            wv = np.empty(3)
            for k in range(3):
                wv[k] = (w[i, k] - x[13 + k]) * dt
            _qmul_exp(x[6:10], wv, False)
            # -[a]x blocks (velocity and position rows vs attitude error)
            Sx = ((0.0, -a2, a1), (a2, 0.0, -a0), (-a1, a0, 0.0))
            for r in range(3):
                for c in range(3):
                    F[o + 3 + r, o + 6 + c] = -Sx[r][c] * dt
                    F[o + r, o + 6 + c] = -0.5 * dt * dt * Sx[r][c]
                    F[o + 3 + r, o + 9 + c] = -R[r, c] * dt
                    F[o + r, o + 9 + c] = -0.5 * dt * dt * R[r, c]
                    F[o + 6 + r, o + 12 + c] = -R[r, c] * dt
            qa = noise[i, 0] ** 2
            qg = noise[i, 1] ** 2
            qba = noise[i, 2] ** 2 * dt
            qbg = noise[i, 3] ** 2 * dt
        else:
            for k in range(3):
                x[k] += x[3 + k] * dt
            qa = noise[i, 4] ** 2
            qg = noise[i, 5] ** 2
            qba = 0.0
            qbg = 0.0
        for k in range(3):
            Q[o + k, o + k] = qa * dt ** 3 / 3.0
            Q[o + k, o + 3 + k] = qa * dt ** 2 / 2.0
            Q[o + 3 + k, o + k] = qa * dt ** 2 / 2.0
            Q[o + 3 + k, o + 3 + k] = qa * dt
            Q[o + 6 + k, o + 6 + k] = qg * dt
            Q[o + 9 + k, o + 9 + k] = qba
            Q[o + 12 + k, o + 12 + k] = qbg
    Pn = F @ P @ F.T + Q
    P[:, :] = Pn


@njit(cache=True)
def _chol_d2(S, y):
    """y^T S^-1 y via Cholesky; -1 when S is not positive definite."""
    n = S.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = S[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return -1.0
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = S[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    d2 = 0.0
    z = np.empty(n)
    for i in range(n):
        s = y[i]
        for k in range(i):
            s -= L[i, k] * z[k]
        z[i] = s / L[i, i]
        d2 += z[i] * z[i]
    return d2


@njit(cache=True)
def update_joint(X, P, H, R, y, m, starts, gate, accepted):
    """Gate each measurement block (rows starts[b]:starts[b+1] of the m stacked rows) with its
    chi-square threshold gate[b], then one Joseph-form update with the accepted rows and inject
    the correction into X. accepted[b] is set per block. Returns 0 ok, 1 nothing accepted,
    2 singular innovation covariance, 3 non-finite result (X, P then left unchanged)."""
    Hm = H[:m]
    PHt = P @ Hm.T
    S = Hm @ PHt + R[:m, :m]
    nb = len(starts) - 1
    idx = np.empty(m, dtype=np.int64)
    na = 0
    for b in range(nb):
        a0, a1 = starts[b], starts[b + 1]
        d2 = _chol_d2(S[a0:a1, a0:a1].copy(), y[a0:a1].copy())
        accepted[b] = 0.0 <= d2 <= gate[b]
        if accepted[b]:
            for r in range(a0, a1):
                idx[na] = r
                na += 1
    if na == 0:
        return 1
    idx = idx[:na]
    Ha = np.empty((na, Hm.shape[1]))
    Sa = np.empty((na, na))
    Ra = np.empty((na, na))
    ya = np.empty(na)
    PHa = np.empty((P.shape[0], na))
    for r in range(na):
        Ha[r] = Hm[idx[r]]
        ya[r] = y[idx[r]]
        PHa[:, r] = PHt[:, idx[r]]
        for c in range(na):
            Sa[r, c] = S[idx[r], idx[c]]
            Ra[r, c] = R[idx[r], idx[c]]
    # S must be PD for the gain; a failed factorisation means the rows are degenerate
    for r in range(na):
        if not Sa[r, r] > 0.0:
            return 2
    try:
        Kt = np.linalg.solve(Sa, PHa.T)
    except Exception:  # noqa: BLE001 - numba raises a generic error for singular systems
        return 2
    K = Kt.T.copy()
    dx = K @ ya
    IKH = -(K @ Ha)
    for k in range(IKH.shape[0]):
        IKH[k, k] += 1.0
    Pn = IKH @ P @ IKH.T + K @ Ra @ Kt
    if not (np.all(np.isfinite(dx)) and np.all(np.isfinite(Pn))):
        return 3
    n = P.shape[0]
    for r in range(n):
        for c in range(r, n):
            v = 0.5 * (Pn[r, c] + Pn[c, r])
            P[r, c] = v
            P[c, r] = v
    for i in range(2):
        o = 15 * i
        x = X[i]
        for k in range(6):
            x[k] += dx[o + k]
        _qmul_exp(x[6:10], dx[o + 6:o + 9].copy(), True)
        for k in range(6):
            x[10 + k] += dx[o + 9 + k]
    return 0
