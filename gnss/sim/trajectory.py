"""Antenna trajectories for the simulator: a callable GPSTime -> ECEF [m] (3,).

:func:`as_trajectory` turns what users have (a fixed ECEF point, samples with times, a callable)
into that one form; :func:`boat_path` is a boat-like path near a reference point (the bundled
sample's rover), :func:`drive_path` a car lapping a track; velocities come from
:func:`velocity` by central differences.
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


def drive_path(ref_ecef, t0: GPSTime, centre_enu=(1200.0, 400.0, 0.0), straight_m: float = 600.0,
               radius_m: float = 60.0, speed_mps: float = 15.0, stop_s: float = 20.0,
               heading_deg: float = 30.0) -> Trajectory:
    """A car lapping a stadium-shaped track (two straights of ``straight_m`` joined by half
    circles of ``radius_m``) centred at ``centre_enu`` [m, ENU of ``ref_ecef``], long axis
    ``heading_deg`` east of north, at ``speed_mps``. It waits ``stop_s`` at the start, then
    accelerates at 2 m/s^2 to the speed (turns then pull speed^2 / radius sideways: 3.75 m/s^2
    at the defaults), with a 5 cm road bump every 40 m. Time origin ``t0`` (GPST)."""
    ref = np.asarray(ref_ecef, dtype=float)
    c = np.asarray(centre_enu, dtype=float)
    lap = 2.0 * straight_m + 2.0 * math.pi * radius_m
    acc = 2.0
    t_acc = speed_mps / acc
    h = math.radians(heading_deg)
    ax = np.array([math.sin(h), math.cos(h)])        # long axis (E, N)
    side = np.array([ax[1], -ax[0]])                  # to the right of it

    def along(s: float) -> np.ndarray:
        """Horizontal ENU offset [m] from the centre after ``s`` metres on the track."""
        s = s % lap
        half = straight_m / 2.0
        if s < straight_m:                            # right side, going along +ax
            return side * radius_m + ax * (s - half)
        s -= straight_m
        if s < math.pi * radius_m:                    # far half circle
            a = s / radius_m
            return ax * half + radius_m * (side * math.cos(a) + ax * math.sin(a))
        s -= math.pi * radius_m
        if s < straight_m:                            # left side, going back
            return -side * radius_m + ax * (half - s)
        a = (s - straight_m) / radius_m
        return -ax * half + radius_m * (-side * math.cos(a) - ax * math.sin(a))

    def pos(t: GPSTime) -> np.ndarray:
        tt = max(t - t0 - stop_s, 0.0)
        s = 0.5 * acc * tt * tt if tt < t_acc else 0.5 * acc * t_acc ** 2 + speed_mps * (tt - t_acc)
        en = along(s)
        bump = 0.05 * math.sin(math.pi * (s % 40.0) / 40.0) ** 8
        return enu_to_ecef(np.array([c[0] + en[0], c[1] + en[1], c[2] + bump]), ref)

    return pos
