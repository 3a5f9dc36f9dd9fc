"""Unit-quaternion helpers for the attitude of a vehicle.

Convention: q = [w, x, y, z] (scalar first, as the thesis' state vectors in 6.2.2), Hamilton
product, and q rotates body (FLU) vectors into the inertial frame (ENU): v_enu = R(q) v_flu.
Euler angles follow thesis eq. (2.15): R = Rz(yaw) Ry(pitch) Rx(roll), yaw measured from east,
positive counter-clockwise about up.

Written as scalar math on 3/4-element arrays rather than a library call: these run twice per
50 Hz filter step and per-call overhead of general rotation libraries dominates at this size.
"""

from __future__ import annotations

import math

import numpy as np


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of two [w, x, y, z] quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def quat_exp(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternion of the rotation vector `rotvec` (rad, axis * angle)."""
    angle = math.sqrt(rotvec[0] ** 2 + rotvec[1] ** 2 + rotvec[2] ** 2)
    if angle < 1e-12:
        # second-order series keeps the result unit-norm to machine precision for tiny steps
        return np.array([1.0 - angle * angle / 8.0, 0.5 * rotvec[0], 0.5 * rotvec[1], 0.5 * rotvec[2]])
    s = math.sin(0.5 * angle) / angle
    return np.array([math.cos(0.5 * angle), s * rotvec[0], s * rotvec[1], s * rotvec[2]])


def quat_log(q: np.ndarray) -> np.ndarray:
    """Rotation vector (rad) of unit quaternion q; the shorter of the two equivalent rotations."""
    w = q[0]
    v = np.asarray(q[1:4], dtype=float)
    if w < 0.0:
        w, v = -w, -v
    n = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
    if n < 1e-12:
        return 2.0 * v
    return (2.0 * math.atan2(n, w) / n) * v


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """q scaled to unit norm, sign fixed so w >= 0 (q and -q are the same attitude)."""
    n = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    if not n > 0.0 or not math.isfinite(n):
        raise ValueError(f"quaternion {q!r} has no finite nonzero norm")
    return q / (n if q[0] >= 0.0 else -n)


def quat_to_rot(q: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix R(q) mapping body FLU vectors to ENU."""
    # Python floats: the same IEEE arithmetic as numpy scalars at a fraction of the cost
    w, x, y, z = q.tolist() if isinstance(q, np.ndarray) else q
    return np.array([
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ])


def rot_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w >= 0) of rotation matrix R (Shepperd's method, stable for all angles)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    return quat_normalize(q)


def euler_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion of R = Rz(yaw) Ry(pitch) Rx(roll) (thesis eq. 2.15), angles in rad."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return quat_normalize(np.array([
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    ]))


def rot_to_euler(R: np.ndarray) -> np.ndarray:
    """[roll, pitch, yaw] (rad) of R = Rz(yaw) Ry(pitch) Rx(roll); yaw in (-pi, pi]."""
    pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix S(v) with S(v) u = v x u (thesis S(ζ) after eq. 2.18)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def wrap_angle(a: float) -> float:
    """Angle (rad) wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
