"""The RTK filter state: baseline (and velocity) plus one single-difference ambiguity per
(satellite, slot), added and removed as satellites rise, set and slip (RTKLIB's approach).

x = [b (3) ECEF rover - base [m], v (3) [m/s] if kinematic with dynamics, N_1..N_k cycles].
Only double differences of the N are observable; the SD states make satellites rising or
slipping touch one state, whatever the reference satellite of the epoch is.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class AmbInfo:
    """Book-keeping of one ambiguity state. ``codes`` (rover, base) signal codes it belongs
    to; ``lock`` epochs since (re)initialisation; ``outage`` epochs since last used;
    ``rejects`` consecutive epochs with the phase rejected; ``half_cycle`` flagged."""

    codes: tuple[str, str]
    lam: float
    lock: int = 0
    outage: int = 0
    rejects: int = 0
    half_cycle: bool = False
    after_slip: bool = False   # re-created after its predecessor was reset by a slip


@dataclass
class FilterState:
    npos: int                                   # 3 (static / white-noise) or 6 (with velocity)
    x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    P: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    amb: dict = field(default_factory=dict)     # (sat, slot) -> column index in x
    info: dict = field(default_factory=dict)    # (sat, slot) -> AmbInfo

    @property
    def initialized(self) -> bool:
        return self.x.size >= self.npos

    def init_position(self, b: np.ndarray, var_pos: float, var_vel: float = 100.0) -> None:
        n = self.npos
        self.x = np.zeros(n)
        self.P = np.zeros((n, n))
        self.x[:3] = b
        self.P[:3, :3] = np.eye(3) * var_pos
        if n == 6:
            self.P[3:, 3:] = np.eye(3) * var_vel
        self.amb.clear()
        self.info.clear()

    def reseed_position(self, b: np.ndarray, var_pos: float, v: np.ndarray | None = None,
                        var_vel: float = 100.0) -> None:
        """A new baseline ``b`` [m] (and velocity ``v`` [m/s], ECEF) from outside the filter
        (the rover's SPP) with variances ``var_pos`` / ``var_vel`` [m^2, (m/s)^2], keeping the
        ambiguities and their covariance: their correlations with the old position are
        dropped, as RTKLIB's udpos re-seeds a kinematic position every epoch."""
        n = self.npos
        self.x = self.x.copy()
        self.P = self.P.copy()
        self.x[:3] = b
        self.P[:n, :] = 0.0
        self.P[:, :n] = 0.0
        self.P[:3, :3] = np.eye(3) * var_pos
        if n == 6:
            if v is not None:
                self.x[3:6] = v
            self.P[3:6, 3:6] = np.eye(3) * var_vel

    def add_ambiguity(self, key, value: float, var: float, info: AmbInfo) -> None:
        n = self.x.size
        self.x = np.append(self.x, value)
        P = np.zeros((n + 1, n + 1))
        P[:n, :n] = self.P
        P[n, n] = var
        self.P = P
        self.amb[key] = n
        self.info[key] = info

    def remove_ambiguities(self, keys) -> None:
        keys = [k for k in keys if k in self.amb]
        if not keys:
            return
        drop = np.array([self.amb[k] for k in keys], int)
        keep = np.setdiff1d(np.arange(self.x.size), drop)
        self.x = self.x[keep]
        self.P = self.P[np.ix_(keep, keep)]
        for k in keys:
            del self.amb[k]
            del self.info[k]
        remap = {int(old): new for new, old in enumerate(keep)}
        self.amb = {k: remap[i] for k, i in self.amb.items()}

    def update(self, H: np.ndarray, v: np.ndarray, R: np.ndarray,
               pm: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Kalman measurement update with innovations ``v`` = z - h(x) (linearized at x).
        ``pm``: when every row of H is one +1 and one -1 (DD ambiguity constraints), their
        columns; the products are then differences of columns, the matrix products' bits."""
        if pm is not None:
            ip, im = pm
            PHt = self.P[:, ip] - self.P[:, im]
            S = (PHt[ip] - PHt[im]) + R
        else:
            PHt = self.P @ H.T
            S = H @ PHt + R
        try:
            K = np.linalg.solve(S, PHt.T).T
        except np.linalg.LinAlgError:  # singular S (duplicate rows): least squares gain
            K = np.linalg.lstsq(S, PHt.T, rcond=None)[0].T
        self.x = self.x + K @ v
        P = self.P - K @ PHt.T
        self.P = 0.5 * (P + P.T)


def length_constraint(st: FilterState, length_m: float, sigma_m: float) -> bool:
    """Known antenna separation |b| = L as a measurement of the baseline of ``st``, by the
    iterated EKF: |b| is relinearized at each iterate, so a loose float baseline does not bias
    the update. Skipped (False) while the baseline is still metres uncertain (the first
    SPP-differenced epochs): the sphere |b| = L is far from linear over that uncertainty and
    a tight constraint would make the float over-confident; wait for the phase to converge."""
    x0, P0 = st.x, st.P
    if np.trace(P0[:3, :3]) > (0.1 * max(length_m, 1.0)) ** 2:
        return False
    r = sigma_m ** 2
    xi = x0.copy()
    for _ in range(5):
        b = xi[:3]
        L = float(np.linalg.norm(b))
        if L < 1e-6:
            return False
        h = np.zeros(x0.size)
        h[:3] = b / L
        Ph = P0 @ h
        s = float(h @ Ph) + r
        k = Ph / s
        x_new = x0 + k * (length_m - L - h @ (x0 - xi))
        done = np.linalg.norm(x_new[:3] - xi[:3]) < 1e-5
        xi = x_new
        if done:
            break
    st.x = xi
    P = P0 - np.outer(k, Ph)
    st.P = 0.5 * (P + P.T)
    return True


def process_noise_cv(dt: float, q_enu: np.ndarray, rot_enu: np.ndarray) -> np.ndarray:
    """6x6 process noise of a constant-velocity model driven by white acceleration with ENU
    spectral densities ``q_enu`` (3,) [m^2/s^3], rotated to ECEF."""
    qe = rot_enu.T @ np.diag(q_enu) @ rot_enu
    Q = np.zeros((6, 6))
    Q[:3, :3] = qe * dt ** 3 / 3.0
    Q[:3, 3:] = Q[3:, :3] = qe * dt ** 2 / 2.0
    Q[3:, 3:] = qe * dt
    return Q
