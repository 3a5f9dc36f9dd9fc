"""The thesis' GNSS baseline test (section 8.1.1): two receivers solved independently by SPP,
their relative vector and the Haversine distance between them. This is the reference that any
relative (RTK) mode must beat.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from gnss.geodesy import (covariance_ecef_to_enu, ecef_to_enu, ecef_to_geodetic, enu_rotation,
                          haversine_m)
from gnss.solution.model import Q_SINGLE, Solution
from gnss.time import GPSTime


@dataclass(frozen=True, slots=True)
class BaselineResult:
    """Rover minus base at one epoch. ``enu`` [m] in the local frame at the base solution,
    ``ecef`` [m], ``length_m`` 3-D length, ``haversine_m`` great-circle distance of the two
    latitude/longitude pairs (horizontal, on the mean Earth sphere), ``cov_enu`` (3,3) [m^2]
    of the difference assuming independent solutions; ``base_pos`` the base's SPP ECEF [m]."""

    time: GPSTime
    ecef: np.ndarray
    enu: np.ndarray
    length_m: float
    haversine_m: float
    cov_enu: np.ndarray
    ns: int
    base_pos: np.ndarray | None = None


def spp_baseline(base: Solution, rover: Solution) -> BaselineResult | None:
    """Relative vector between two SPP solutions of the same epoch (None if either failed)."""
    if not (base.ok and rover.ok):
        return None
    d = rover.pos - base.pos
    enu = ecef_to_enu(rover.pos, base.pos)
    lb, lr = ecef_to_geodetic(base.pos), ecef_to_geodetic(rover.pos)
    hav = float(haversine_m(lb[0], lb[1], lr[0], lr[1]))
    cov = np.nan_to_num(base.cov) + np.nan_to_num(rover.cov)
    return BaselineResult(rover.time, d, enu, float(np.linalg.norm(d)), hav,
                          covariance_ecef_to_enu(cov, base.pos), min(base.ns, rover.ns),
                          np.array(base.pos, dtype=float))


def baseline_series(base_sols: Iterable[Solution], rover_sols: Iterable[Solution],
                    tolerance_s: float = 0.05) -> list[BaselineResult]:
    """Baselines for every epoch both receivers solved, paired by time within
    ``tolerance_s`` (SPP times carry the receiver clock correction, so pairs are matched by
    the nearest time, not by equality)."""
    base = [s for s in base_sols if s.ok]
    times = np.array([s.time.seconds for s in base])
    out = []
    for r in rover_sols:
        if not r.ok or not len(times):
            continue
        k = int(np.argmin(np.abs(times - r.time.seconds)))
        if abs(times[k] - r.time.seconds) <= tolerance_s:
            b = spp_baseline(base[k], r)
            if b is not None:
                out.append(b)
    return out


def baseline_solution(b: BaselineResult, base_pos_ecef=None) -> Solution:
    """A :class:`Solution` carrying the baseline as an ENU-baseline output (rover position =
    ``base_pos_ecef`` (default: the base's SPP position) + baseline), so the .pos writer can
    emit it with ``pos_format="enu"``."""
    base_pos = np.asarray(b.base_pos if base_pos_ecef is None else base_pos_ecef, float)
    lat, lon, _ = ecef_to_geodetic(base_pos)
    e = enu_rotation(lat, lon)
    sol = Solution(time=b.time, status=Q_SINGLE, pos=base_pos + e.T @ b.enu,
                   cov=e.T @ b.cov_enu @ e, ns=b.ns, quality="spp-baseline",
                   base_pos=base_pos)
    return sol


def baseline_stats(results: Iterable[BaselineResult], true_length_m: float | None = None
                   ) -> dict[str, float]:
    """Mean/std/RMS-error summary of baseline lengths [m] (and of the Haversine distance)."""
    rs = list(results)
    if not rs:
        return {"epochs": 0}
    ln = np.array([r.length_m for r in rs])
    hv = np.array([r.haversine_m for r in rs])
    out = {"epochs": len(rs), "length_mean_m": float(ln.mean()), "length_std_m": float(ln.std()),
           "haversine_mean_m": float(hv.mean()), "haversine_std_m": float(hv.std())}
    if true_length_m is not None:
        out["length_rms_error_m"] = float(math.sqrt(np.mean((ln - true_length_m) ** 2)))
        out["length_max_error_m"] = float(np.max(np.abs(ln - true_length_m)))
    return out

