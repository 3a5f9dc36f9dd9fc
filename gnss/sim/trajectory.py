"""Antenna trajectories for the simulator: a callable GPSTime -> ECEF [m] (3,).

:func:`as_trajectory` turns what users have (a fixed ECEF point, samples with times, a callable)
into that one form; :func:`boat_path` is a boat-like path near a reference point (the bundled
sample's rover); velocities come from :func:`velocity` by central differences.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from gnss.geodesy import enu_to_ecef
from gnss.time import GPSTime

Trajectory = Callable[[GPSTime], np.ndarray]


def as_trajectory(pos, times: Sequence[GPSTime] | None = None) -> Trajectory:
    """A trajectory from ``pos``: a callable (returned as is), a fixed ECEF point (3,) [m], or
    samples (n, 3) [m] at ``times`` (GPST, increasing), linearly interpolated (held constant
    outside the samples)."""
    if callable(pos):
        return pos
    arr = np.asarray(pos, dtype=float)
    if arr.shape == (3,):
        if not np.all(np.isfinite(arr)) or np.linalg.norm(arr) < 6.0e6:
            raise ValueError(f"antenna position {arr.tolist()} is not an ECEF point near the Earth")
        fixed = arr.copy()
        return lambda t: fixed
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"antenna positions of shape {arr.shape}: expected (3,) or (n, 3)")
    if times is None or len(times) != len(arr):
        raise ValueError(f"{len(arr)} antenna positions need as many sample times, "
                         f"got {None if times is None else len(times)}")
    ts = np.array([t.seconds for t in times])
    if np.any(np.diff(ts) <= 0):
        raise ValueError("antenna sample times must increase")

    def interp(t: GPSTime) -> np.ndarray:
        s = t.seconds
        return np.array([np.interp(s, ts, arr[:, k]) for k in range(3)])

    return interp


def velocity(traj: Trajectory, t: GPSTime, h: float = 0.05) -> np.ndarray:
    """ECEF velocity [m/s] of ``traj`` at ``t`` by a central difference over +-``h`` s."""
    return (traj(t + h) - traj(t - h)) / (2.0 * h)


def boat_path(ref_ecef, t0: GPSTime, centre_enu=(30.0, 15.0, 0.0), radius_m: float = 10.0,
              speed_mps: float = 1.5, heave_m: float = 0.4, heave_period_s: float = 8.0,
              sway_m: float = 0.3) -> Trajectory:
    """A boat antenna circling ``centre_enu`` [m, ENU of ``ref_ecef``] at ``radius_m`` and
    ``speed_mps``, heaving ``heave_m`` (sinusoid of ``heave_period_s``) and swaying ``sway_m``
    sideways (roll of the mast) at 0.7 times the heave frequency. Time origin ``t0`` (GPST)."""
    ref = np.asarray(ref_ecef, dtype=float)
    c = np.asarray(centre_enu, dtype=float)
    w = speed_mps / radius_m
    wh = 2.0 * math.pi / heave_period_s

    def pos(t: GPSTime) -> np.ndarray:
        s = t - t0
        ang = w * s
        r = radius_m + sway_m * math.sin(0.7 * wh * s)
        enu = c + np.array([r * math.cos(ang), r * math.sin(ang), heave_m * math.sin(wh * s)])
        return enu_to_ecef(enu, ref)

    return pos
