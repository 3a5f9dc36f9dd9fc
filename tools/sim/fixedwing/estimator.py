"""Relative-position Kalman filter of the fixed-wing landing (UAV minus car, ENU m).

The project's CooperativeEKF (estimation/) is an IMU-driven error-state filter with
attitude quaternions; the fixed-wing truth plants here provide no IMU, and what the
controller needs from estimation is the relative position and velocity. So this is a
6-state constant-velocity Kalman filter (filterpy) on [dx, dy, dz, dvx, dvy, dvz] aided by
the moving-baseline RTK solution and the two receivers' Doppler velocities.

The GNSS epoch reaches the UAV over the Wi-Fi link (the car's RTCM is needed for the
baseline), so every measurement is late. The link keeps the order, so the filter keeps
its posterior at the newest measurement time and predicts it forward to the query time:
exact for in-order late measurements, no state history needed.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter


@dataclass
class RelativeEstimate:
    """At time t (s): relative position pos (m) and velocity vel (m/s), both UAV - car ENU;
    pos_sigma: 1-sigma of the horizontal position (m); t_meas: time stamp of the newest
    measurement in it (s)."""

    t: float
    pos: np.ndarray
    vel: np.ndarray
    pos_sigma: float
    t_meas: float


class RelativeKF:
    def __init__(self, t0: float, pos0, vel0, pos_sigma0: float = 1.0, vel_sigma0: float = 0.5,
                 accel_psd: float = 4.0):
        """accel_psd: white relative-acceleration spectral density (m^2/s^3): the turn and
        acceleration manoeuvres of both vehicles (a few m/s^2) the CV model does not know."""
        self.kf = KalmanFilter(dim_x=6, dim_z=6)
        self.kf.x = np.r_[np.asarray(pos0, float), np.asarray(vel0, float)]
        self.kf.P = np.diag([pos_sigma0**2] * 3 + [vel_sigma0**2] * 3)
        self.q = float(accel_psd)
        self.t = float(t0)
        self.n_updates = 0
        self.rejected_old = 0  # measurements older than the posterior (out of order): skipped

    def _FQ(self, dt: float):
        F = np.eye(6)
        F[0:3, 3:6] = dt * np.eye(3)
        q = self.q
        Q = np.zeros((6, 6))
        Q[0:3, 0:3] = q * dt**3 / 3 * np.eye(3)
        Q[0:3, 3:6] = Q[3:6, 0:3] = q * dt**2 / 2 * np.eye(3)
        Q[3:6, 3:6] = q * dt * np.eye(3)
        return F, Q

    def _predict(self, x, P, dt):
        F, Q = self._FQ(dt)
        return F @ x, F @ P @ F.T + Q

    def update(self, t_meas: float, pos=None, pos_cov=None, vel=None, vel_cov=None) -> None:
        """Fuse a (late) measurement taken at t_meas: relative position and/or velocity."""
        if t_meas < self.t - 1e-9:
            self.rejected_old += 1
            return
        F, Q = self._FQ(t_meas - self.t)
        self.kf.predict(F=F, Q=Q)
        self.t = float(t_meas)
        rows, z, R = [], [], []
        if pos is not None:
            rows += [0, 1, 2]
            z.append(pos)
            R.append(pos_cov)
        if vel is not None:
            rows += [3, 4, 5]
            z.append(vel)
            R.append(vel_cov)
        if not rows:
            return
        H = np.zeros((len(rows), 6))
        H[np.arange(len(rows)), rows] = 1.0
        Rm = np.zeros((len(rows), len(rows)))
        i = 0
        for r in R:
            Rm[i:i + 3, i:i + 3] = r
            i += 3
        self.kf.update(np.concatenate(z), R=Rm, H=H)
        self.n_updates += 1

    def estimate(self, t: float) -> RelativeEstimate:
        x, P = self._predict(self.kf.x, self.kf.P, max(0.0, t - self.t))
        return RelativeEstimate(t, x[0:3].copy(), x[3:6].copy(), float(np.sqrt(max(P[0, 0], P[1, 1]))), self.t)
