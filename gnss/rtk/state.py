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
    ``rejects`` consecutive epochs with the phase rejected; ``fixed_epochs`` consecutive
    epochs in a validated fix."""

    codes: tuple[str, str]
    lam: float
    lock: int = 0
    outage: int = 0
    rejects: int = 0
    half_cycle: bool = False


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

    def update(self, H: np.ndarray, v: np.ndarray, R: np.ndarray) -> None:
        """Kalman measurement update with innovations ``v`` = z - h(x) (linearized at x)."""
        PHt = self.P @ H.T
        S = H @ PHt + R
        try:
            K = np.linalg.solve(S, PHt.T).T
        except np.linalg.LinAlgError:  # singular S (duplicate rows): least squares gain
            K = np.linalg.lstsq(S, PHt.T, rcond=None)[0].T
        self.x = self.x + K @ v
        P = self.P - K @ PHt.T
        self.P = 0.5 * (P + P.T)


def process_noise_cv(dt: float, q_enu: np.ndarray, rot_enu: np.ndarray) -> np.ndarray:
    """6x6 process noise of a constant-velocity model driven by white acceleration with ENU
    spectral densities ``q_enu`` (3,) [m^2/s^3], rotated to ECEF."""
    qe = rot_enu.T @ np.diag(q_enu) @ rot_enu
    Q = np.zeros((6, 6))
    Q[:3, :3] = qe * dt ** 3 / 3.0
    Q[:3, 3:] = Q[3:, :3] = qe * dt ** 2 / 2.0
    Q[3:, 3:] = qe * dt
    return Q
