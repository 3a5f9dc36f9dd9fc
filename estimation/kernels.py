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

# kernels called only from kernels: no CPython/C wrappers to compile (control/qp/ipm_riccati.py)
INNER = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True}


@njit(cache=True)
def assign(dst, src):
    """dst[...] = src for C-contiguous arrays of the same size. Why not slice assignment: numba
    compiles a shape check with a formatted message into every kernel that assigns arrays, ~1.5 s
    of a first run's compilation here (as control.qp.ipm_riccati.assign, which estimation may
    not import)."""
    if dst.size != src.size:
        raise ValueError("assign: arrays of different sizes")
    d = dst.reshape(dst.size)
    s = src.reshape(src.size)
    for i in range(d.size):
        d[i] = s[i]


@njit(cache=True, inline="always")
def _all_finite(a):
    """np.all(np.isfinite(a)) for a C-contiguous array, in a loop: numba compiles its ufunc and
    reduction machinery for the numpy form into every kernel that uses it."""
    v = a.reshape(a.size)
    for i in range(v.size):
        if not math.isfinite(v[i]):
            return False
    return True


# noise row layout: accel_nd, gyro_nd, accel_bias_rw, gyro_bias_rw, free_accel_nd, free_rot_nd,
# known_accel_nd
G = -9.80665
# per-vehicle prediction mode of a step (int8): constant velocity, strapdown on the vehicle's IMU,
# or constant velocity plus a known acceleration (e.g. what the commands sent to it imply)
MODE_FREE, MODE_IMU, MODE_ACCEL = 0, 1, 2


@njit(cache=True, **INNER)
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


@njit(cache=True, **INNER)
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


@njit(cache=True, inline="always")  # into predict_safe, inlined into predict_slots: see there
def predict_joint(X, P, F, Q, f, w, mode, dt, noise):
    """Advance the (2, 16) nominal state X and the 30x30 covariance P by dt (s), in place.
    mode: (2,) per vehicle, MODE_FREE / MODE_IMU (f, w: IMU specific force / rate, FLU) /
    MODE_ACCEL (f: known acceleration, ENU m/s^2; w unused); noise: (2, 7) rows as
    ProcessNoise. F, Q: 30x30 work arrays."""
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
        if mode[i] == MODE_IMU:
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
        elif mode[i] == MODE_ACCEL:
            for k in range(3):
                x[k] += x[3 + k] * dt + 0.5 * dt * dt * f[i, k]
                x[3 + k] += f[i, k] * dt
            qa = noise[i, 6] ** 2
            qg = noise[i, 5] ** 2
            qba = 0.0
            qbg = 0.0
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
    _propagate_cov(F, P, Q)


@njit(cache=True, inline="always")  # into predict_joint
def _propagate_cov(F, P, Q):
    """P <- F P F^T + Q for the transition predict_joint builds: F = I + E with E nonzero only
    in rows o..o+8 and columns o+3..o+14 of each vehicle's block (o = 0, 15). The products are
    formed from those <= 9 entries per row (contiguous row updates) instead of two dense 30^3
    BLAS products, the larger part of a filter step; P symmetric gives F P F^T = F (F P)^T.
    Same result as the dense form to round-off (the EKF tests compare it with the numpy path)."""
    n = P.shape[0]
    G = P.copy()  # F P
    _add_offdiag_rows(F, P, G)
    GT = np.ascontiguousarray(G.T)  # rows of G^T: the columns of F P
    for r in range(n):
        for i in range(n):
            P[r, i] = GT[r, i]
    _add_offdiag_rows(F, GT, P)  # F (F P)^T
    for r in range(n):
        for i in range(n):
            P[r, i] += Q[r, i]


@njit(cache=True, **INNER)
def _add_offdiag_rows(F, src, dst):
    """dst += (F - I) src over the nonzero block of F that _propagate_cov describes (dst
    already holds I src)."""
    n = src.shape[1]
    for o in (0, 15):
        for r in range(o, o + 9):
            for k in range(o + 3, o + 15):
                e = F[r, k]
                if e != 0.0 and k != r:  # the identity is dst's own row
                    for i in range(n):
                        dst[r, i] += e * src[k, i]


# inline="always": numba inlines this body into predict_slots' own code instead of compiling it
# as a function of its own, which numba would optimize and emit once for itself and again
# inside predict_slots (~1.3 s of a first run's compilation each, numba's compile events)
@njit(cache=True, inline="always")
def predict_safe(X, P, F, Q, f, w, mode, dt, max_substep, noise, X0, P0):
    """Advance X, P by dt s in ceil(dt / max_substep) predict_joint steps, never leaving a
    non-finite X or P (the compiled form of CooperativeEKF._safe_predict: one call per filter
    step instead of a Python-level copy / errstate / finiteness round). On overflow X, P are
    restored and the free model (mode all MODE_FREE, set in place) is tried; failing that they
    are held. X0, P0: work arrays shaped like X, P. Returns 0 (as asked), 1 (free model) or 2 (held)."""
    n_sub = max(1, int(math.ceil(dt / max_substep - 1e-9)))
    h = dt / n_sub
    assign(X0, X)
    assign(P0, P)
    for attempt in range(2):
        for _ in range(n_sub):
            predict_joint(X, P, F, Q, f, w, mode, h, noise)
        if _all_finite(X) and _all_finite(P):
            return attempt
        assign(X, X0)
        assign(P, P0)
        mode[:] = MODE_FREE
    return 2


@njit(cache=True)
def predict_slots(X, P, F, Q, hX, hP, hf, hw, huse, hdt, slots, max_substep, noise, X0, P0, use, keep_modes):
    """Predict the history slots `slots` in order: for each, predict_safe over its interval
    hdt[s] with its stored inputs (hf[s], hw[s], huse[s]), then store X, P in hX[s], hP[s].
    A filter step predicts the one slot it is about to push (keep_modes False: the modes
    predict_safe gives up are cleared in huse[s]); a late-measurement replay re-predicts a run
    of slots (keep_modes True: huse is left as recorded, `use` ((2,) int8) is the work copy).
    Returns predict_safe's status of the last slot. One kernel for both, so numba compiles the
    prediction once."""
    status = 0
    for s in slots:
        mode = huse[s]
        if keep_modes:
            assign(use, mode)
            mode = use
        status = predict_safe(X, P, F, Q, hf[s], hw[s], mode, hdt[s], max_substep, noise, X0, P0)
        assign(hX[s], X)
        assign(hP[s], P)
    return status


@njit(cache=True)
def assemble_rows(X, pk, nm, t_slot, H, y, R, starts):
    """Write the rows of nm packed measurements pk[:nm] (see measurements._pack) into H, y, R
    for filter time t_slot, as update.write_rows does. starts[j] is set to the first row of
    measurement j (starts[nm] = total rows); a heading with undefined yaw (body x-axis
    vertical) gets no rows. Returns the number of rows."""
    r = 0
    Rm = np.empty((3, 3))
    for j in range(nm):
        starts[j] = r
        kd, i, tj = int(pk[j, 0]), int(pk[j, 1]), t_slot - pk[j, 2]
        e = 15 * i
        x = X[i]
        nr = 0
        if kd == 0 or kd == 1 or kd == 5:  # position (+ velocity)
            for k in range(3):
                H[r + k, :] = 0.0
                H[r + k, e + k] = 1.0
                H[r + k, e + 3 + k] = -tj
                y[r + k] = pk[j, 3 + k] - (x[k] - tj * x[3 + k])
            nr = 3
            if kd != 0:
                for k in range(3):
                    H[r + 3 + k, :] = 0.0
                    H[r + 3 + k, e + 3 + k] = 1.0
                    y[r + 3 + k] = pk[j, 3 + 3 + k] - x[3 + k]
                nr = 6
        elif kd == 2:  # baseline drone - boat
            for k in range(3):
                H[r + k, :] = 0.0
                H[r + k, k] = 1.0
                H[r + k, 3 + k] = -tj
                H[r + k, 15 + k] = -1.0
                H[r + k, 18 + k] = tj
                y[r + k] = pk[j, 3 + k] - ((X[0, k] - tj * X[0, 3 + k]) - (X[1, k] - tj * X[1, 3 + k]))
            nr = 3
        elif kd == 3:  # height
            H[r, :] = 0.0
            H[r, e + 2] = 1.0
            H[r, e + 5] = -tj
            y[r] = pk[j, 3 + 0] - (x[2] - tj * x[5])
            nr = 1
        elif kd == 4:  # heading
            _rot(x[6:10], Rm)
            c = Rm[0, 0] ** 2 + Rm[1, 0] ** 2
            if c >= 1e-6:
                H[r, :] = 0.0
                H[r, e + 6] = -Rm[0, 0] * Rm[2, 0] / c
                H[r, e + 7] = -Rm[1, 0] * Rm[2, 0] / c
                H[r, e + 8] = 1.0
                d = pk[j, 3 + 0] - math.atan2(Rm[1, 0], Rm[0, 0])
                y[r] = (d + math.pi) % (2.0 * math.pi) - math.pi
                nr = 1
        for a in range(nr):
            for b in range(r + nr):
                R[r + a, b] = 0.0
                R[b, r + a] = 0.0
            for b in range(nr):
                R[r + a, r + b] = pk[j, 9 + 6 * a + b]
        r += nr
    starts[nm] = r
    return r


@njit(cache=True, **INNER)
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


@njit(cache=True, **INNER)
def _cholesky(A, L):
    """Lower Cholesky factor of A into L; False when A is not positive definite."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True)
def update_joint(X, P, H, R, y, m, starts, gate, accepted):
    """Gate each measurement block (rows starts[b]:starts[b+1] of the m stacked rows) with the
    chi-square threshold gate[rows of the block] (gate[0] < 0 refuses empty blocks), then one Joseph-form update with the accepted rows and inject
    the correction into X. accepted[b] is set per block. Returns 0 ok, 1 nothing accepted,
    2 singular innovation covariance, 3 non-finite result (X, P then left unchanged).

    H rows are sparse (<= 4 entries each), so P H^T, H P H^T and K H are formed from the
    nonzeros; the Joseph products themselves are dense."""
    n = P.shape[0]
    nzc = np.empty((m, n), dtype=np.int64)
    nzv = np.empty((m, n))
    nnz = np.zeros(m, dtype=np.int64)
    for r in range(m):
        for j in range(n):
            if H[r, j] != 0.0:
                nzc[r, nnz[r]] = j
                nzv[r, nnz[r]] = H[r, j]
                nnz[r] += 1
    # HP = H P row by row (P symmetric, so HP = (P H^T)^T); rows of P are contiguous
    HP = np.zeros((m, n))
    for r in range(m):
        for k in range(nnz[r]):
            j, v = nzc[r, k], nzv[r, k]
            for i in range(n):
                HP[r, i] += v * P[j, i]
    S = np.empty((m, m))
    for r in range(m):
        for c in range(m):
            s = R[r, c]
            for k in range(nnz[c]):
                s += nzv[c, k] * HP[r, nzc[c, k]]
            S[r, c] = s
    nb = len(starts) - 1
    idx = np.empty(m, dtype=np.int64)
    na = 0
    for b in range(nb):
        a0, a1 = starts[b], starts[b + 1]
        d2 = _chol_d2(S[a0:a1, a0:a1], y[a0:a1])
        accepted[b] = a1 - a0 < len(gate) and 0.0 <= d2 <= gate[a1 - a0]
        if accepted[b]:
            for r in range(a0, a1):
                idx[na] = r
                na += 1
    if na == 0:
        return 1
    Sa = np.empty((na, na))
    Ra = np.empty((na, na))
    ya = np.empty(na)
    for r in range(na):
        ya[r] = y[idx[r]]
        for c in range(na):
            Sa[r, c] = S[idx[r], idx[c]]
            Ra[r, c] = R[idx[r], idx[c]]
    L = np.empty((na, na))
    if not _cholesky(Sa, L):
        return 2
    # K^T = S^-1 (P H^T)^T by forward and back substitution with the Cholesky factor
    Kt = np.empty((na, n))
    for r in range(na):
        for i in range(n):
            Kt[r, i] = HP[idx[r], i]
    # explicit inner loops: row-vector expressions would allocate a temporary per (r, k)
    for r in range(na):
        for k in range(r):
            lrk = L[r, k]
            for i in range(n):
                Kt[r, i] -= lrk * Kt[k, i]
        d = 1.0 / L[r, r]
        for i in range(n):
            Kt[r, i] *= d
    for r in range(na - 1, -1, -1):
        for k in range(r + 1, na):
            lkr = L[k, r]
            for i in range(n):
                Kt[r, i] -= lkr * Kt[k, i]
        d = 1.0 / L[r, r]
        for i in range(n):
            Kt[r, i] *= d
    K = np.empty((n, na))  # Kt.T, C-contiguous
    for i in range(n):
        for a in range(na):
            K[i, a] = Kt[a, i]
    dx = np.zeros(n)
    for a in range(na):
        for i in range(n):
            dx[i] += Kt[a, i] * ya[a]
    IKH = np.zeros((n, n))
    for i in range(n):
        IKH[i, i] = 1.0
    for a in range(na):
        r = idx[a]
        for k in range(nnz[r]):
            j, v = nzc[r, k], nzv[r, k]
            for i in range(n):
                IKH[i, j] -= Kt[a, i] * v
    Pn = (IKH @ P) @ IKH.T + (K @ Ra) @ Kt
    if not (_all_finite(dx) and _all_finite(Pn)):
        return 3
    for r in range(n):
        for c in range(r, n):
            v = 0.5 * Pn[r, c] + 0.5 * Pn[c, r]
            P[r, c] = v
            P[c, r] = v
    for i in range(2):
        o = 15 * i
        x = X[i]
        for k in range(6):
            x[k] += dx[o + k]
        _qmul_exp(x[6:10], dx[o + 6:o + 9], True)
        for k in range(6):
            x[10 + k] += dx[o + 9 + k]
    return 0


@njit(cache=True)
def publish(X, P):
    """What CooperativeEKF.output publishes, in one call: a copy of X, each vehicle's ZYX Euler
    angles [roll, pitch, yaw] and body velocity R^T v, copies of its 15x15 covariance block,
    and the relative (drone - boat) position/velocity with its symmetrized 6x6 covariance.
    The same formulas as quaternion.quat_to_rot / rot_to_euler and CooperativeEKF.relative."""
    Xc = X.copy()
    euler = np.empty((2, 3))
    vel_body = np.empty((2, 3))
    cov = np.empty((2, 15, 15))
    R = np.empty((3, 3))
    for i in range(2):
        _rot(Xc[i, 6:10], R)
        euler[i, 0] = math.atan2(R[2, 1], R[2, 2])
        euler[i, 1] = -math.asin(max(-1.0, min(1.0, R[2, 0])))
        euler[i, 2] = math.atan2(R[1, 0], R[0, 0])
        for k in range(3):
            vel_body[i, k] = R[0, k] * Xc[i, 3] + R[1, k] * Xc[i, 4] + R[2, k] * Xc[i, 5]
        o = 15 * i
        for r in range(15):
            for c in range(15):
                cov[i, r, c] = P[o + r, o + c]
    rel = np.empty(6)
    c6 = np.empty((6, 6))
    for r in range(6):
        rel[r] = X[0, r] - X[1, r]
        for c in range(6):
            c6[r, c] = P[r, c] + P[15 + r, 15 + c] - P[r, 15 + c] - P[15 + r, c]
    rel_cov = np.empty((6, 6))
    for r in range(6):
        for c in range(6):
            rel_cov[r, c] = 0.5 * (c6[r, c] + c6[c, r])
    return Xc, euler, vel_body, cov, rel, rel_cov
