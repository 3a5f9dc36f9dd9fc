"""Truth models and per-epoch errors of a solution in the local ENU frame of the truth.

A truth is a static point (ECEF, or an ENU baseline rover - base), a trajectory (another
``.pos`` file, matched by time), or - without any truth - the mean of the solution's own fixed
epochs, which turns the error statistics into precision figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from gnss.geodesy import ecef_to_enu, ecef_to_geodetic, enu_rotation, geodetic_to_ecef
from gnss.time import GPS_EPOCH, GPSTime, SECONDS_IN_WEEK

from tools.report.posfile import STATUS_NAMES, PosSolution, read_pos

MATCH_TOL_S = 5e-4   # epochs closer than this are the same instant (files print ms)


@dataclass(frozen=True)
class Truth:
    """Where the receiver really was.

    ``mode``: ``"static"`` (``point`` = ECEF [m] if ``frame == "ecef"``, else the ENU baseline
    [m] rover - base in the base's frame), ``"trajectory"`` (``trajectory`` matched by time,
    linear interpolation across gaps up to ``max_gap_s``) or ``"mean"`` (no truth: the mean of
    the solution's fixed epochs, or of all epochs if none is fixed).
    ``base_ecef`` [m], when known, gives the baseline length of ECEF solutions.
    """

    mode: str
    frame: str = "ecef"
    point: np.ndarray | None = None
    trajectory: PosSolution | None = None
    base_ecef: np.ndarray | None = None
    max_gap_s: float = 1.0
    label: str = ""

    def describe(self) -> dict:
        d: dict = {"mode": self.mode, "frame": self.frame, "label": self.label}
        if self.point is not None:
            d["point_m"] = [float(v) for v in self.point]
        if self.trajectory is not None:
            d["trajectory"] = self.trajectory.path
            d["trajectory_bad_lines"] = len(self.trajectory.bad_lines)
        if self.base_ecef is not None:
            d["base_ecef_m"] = [float(v) for v in self.base_ecef]
        return d


def _vec3(v, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} needs three finite numbers, got {v!r}")
    return a


def truth_ecef(xyz, base_ecef=None) -> Truth:
    """Static truth at ECEF ``xyz`` [m]; ``base_ecef`` [m] optional (baseline length)."""
    p = _vec3(xyz, "truth ECEF X Y Z")
    if np.linalg.norm(p) < 6.0e6:
        raise ValueError(f"truth ECEF {p.tolist()} is {np.linalg.norm(p) / 1e3:.0f} km from the "
                         "Earth's centre, not on the Earth's surface: ECEF X Y Z in metres expected "
                         "(use --truth-llh for latitude/longitude/height)")
    b = None if base_ecef is None else _vec3(base_ecef, "base ECEF X Y Z")
    return Truth("static", "ecef", p, base_ecef=b, label=f"ECEF ({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) m")


def truth_llh(lat_deg: float, lon_deg: float, h_m: float, base_ecef=None) -> Truth:
    """Static truth at geodetic latitude/longitude [deg] and ellipsoidal height [m]."""
    if not (-90.0 <= lat_deg <= 90.0 and -360.0 <= lon_deg <= 360.0 and abs(h_m) < 1e5):
        raise ValueError(f"truth latitude/longitude/height ({lat_deg}, {lon_deg}, {h_m}) out of "
                         "range: degrees, degrees, metres expected")
    p = geodetic_to_ecef(np.array([math.radians(lat_deg), math.radians(lon_deg), h_m]))
    t = truth_ecef(p, base_ecef)
    return Truth("static", "ecef", p, base_ecef=t.base_ecef,
                 label=f"lat {lat_deg:.9f} lon {lon_deg:.9f} deg, h {h_m:.4f} m")


def truth_enu(enu) -> Truth:
    """Static truth baseline rover - base, ENU [m] in the base's local frame."""
    p = _vec3(enu, "truth baseline E N U")
    return Truth("static", "enu", p, label=f"baseline ENU ({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) m")


def truth_baseline(rover_ecef, base_ecef) -> Truth:
    """Static truth baseline from rover and base ECEF positions [m] (ENU in the base frame)."""
    r = _vec3(rover_ecef, "truth ECEF X Y Z")
    b = _vec3(base_ecef, "base ECEF X Y Z")
    lat, lon, _ = ecef_to_geodetic(b)
    p = enu_rotation(lat, lon) @ (r - b)
    return Truth("static", "enu", p, base_ecef=b,
                 label=f"baseline ENU ({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) m = truth - base")


def truth_trajectory(path_or_sol, max_gap_s: float = 1.0, base_ecef=None) -> Truth:
    """Trajectory truth from a ``.pos`` file (any variant) matched to the solution by time."""
    sol = path_or_sol if isinstance(path_or_sol, PosSolution) else read_pos(path_or_sol)
    b = None if base_ecef is None else _vec3(base_ecef, "base ECEF X Y Z")
    return Truth("trajectory", sol.kind, trajectory=sol, base_ecef=b, max_gap_s=max_gap_s,
                 label=f"trajectory {sol.path}")


def match_epochs(ta: np.ndarray, tb: np.ndarray, tol: float = MATCH_TOL_S):
    """Index pairs (ia, ib) of the epochs of sorted ``ta`` and ``tb`` [s] equal within ``tol``."""
    if len(ta) == 0 or len(tb) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    j = np.clip(np.searchsorted(tb, ta), 1, len(tb) - 1) if len(tb) > 1 else np.zeros(len(ta), int)
    if len(tb) > 1:
        j = np.where(np.abs(tb[j - 1] - ta) <= np.abs(tb[j] - ta), j - 1, j)
    ok = np.abs(tb[j] - ta) <= tol
    return np.nonzero(ok)[0], j[ok]


def _interp_truth(t: np.ndarray, tr: PosSolution, max_gap_s: float):
    """Truth values at solution times ``t``: exact matches, else linear interpolation between
    truth epochs no more than ``max_gap_s`` apart. Returns (mask of matched epochs, values)."""
    tt, xx = tr.t, tr.xyz
    out = np.full((len(t), 3), np.nan)
    ia, ib = match_epochs(t, tt)
    out[ia] = xx[ib]
    k = np.searchsorted(tt, t)
    inside = (k > 0) & (k < len(tt)) & np.isnan(out[:, 0])
    kk = k[inside]
    gap = tt[kk] - tt[kk - 1]
    ok = gap <= max_gap_s + 1e-9
    rows = np.nonzero(inside)[0][ok]
    kk = kk[ok]
    w = ((t[rows] - tt[kk - 1]) / (tt[kk] - tt[kk - 1]))[:, None]
    out[rows] = xx[kk - 1] * (1.0 - w) + xx[kk] * w
    return ~np.isnan(out[:, 0]), out


def _enu_at(d: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """ECEF differences ``d`` (n, 3) rotated into ENU at the per-epoch ECEF points ``ref``."""
    llh = ecef_to_geodetic(ref)
    sl, cl = np.sin(llh[:, 0]), np.cos(llh[:, 0])
    so, co = np.sin(llh[:, 1]), np.cos(llh[:, 1])
    dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
    return np.column_stack([-so * dx + co * dy,
                            -sl * co * dx - sl * so * dy + cl * dz,
                            cl * co * dx + cl * so * dy + sl * dz])


def _frame_error(sol: PosSolution, truth: Truth) -> str:
    if sol.kind == "enu":
        return (f"{sol.path}: this is an ENU baseline solution (rover - base); give the truth as a "
                "baseline: --truth X Y Z together with --base X Y Z, --truth-enu E N U, or an ENU "
                "baseline trajectory")
    return (f"{sol.path}: this is an absolute (ECEF/llh) solution but the truth is an ENU "
            "baseline; give an absolute truth (--truth X Y Z, --truth-llh or an ECEF/llh trajectory)")


def _fmt_span(t: np.ndarray) -> str:
    return f"{GPSTime.from_seconds(t[0]).iso()} .. {GPSTime.from_seconds(t[-1]).iso()} GPST"


def epoch_errors(sol: PosSolution, truth: Truth | None, baseline_length_m: float | None = None,
                 max_truth_distance_m: float = 10e3) -> tuple[pd.DataFrame, Truth]:
    """Per-epoch errors of ``sol`` against ``truth`` (None: mean of fixed epochs).

    Returns a DataFrame with one row per evaluated epoch - ``t_gpst_s`` (s since the GPS epoch),
    ``week``, ``tow_s``, ``time_gpst`` (timestamp, GPST, no leap seconds), ``status`` (1..6),
    ``status_name``, ``ns``, ``ratio``, ``age_s``,
    ``e_m n_m u_m`` (solution - truth in the truth's local ENU frame), ``h_m`` (horizontal),
    ``d3_m`` (3-D) and, where a baseline length is known, ``length_m`` and ``length_err_m`` - and
    the truth actually used. ValueError for frame mismatches, no overlapping epochs, or a truth
    farther than ``max_truth_distance_m`` from the solution (median 3-D error).
    """
    if truth is None:
        fixed = sol.q == 1
        src = sol.xyz[fixed] if fixed.any() else sol.xyz
        label = "mean of fixed epochs" if fixed.any() else "mean of all epochs (none fixed)"
        truth = Truth("mean", sol.kind, src.mean(axis=0), base_ecef=sol.ref_pos, label=label)
    if truth.frame != sol.kind:
        raise ValueError(_frame_error(sol, truth))
    sel = np.ones(len(sol), dtype=bool)
    if truth.mode == "trajectory":
        sel, tv = _interp_truth(sol.t, truth.trajectory, truth.max_gap_s)
        if not sel.any():
            raise ValueError(f"no overlapping epochs: solution {sol.path} spans {_fmt_span(sol.t)}, "
                             f"truth {truth.trajectory.path} spans {_fmt_span(truth.trajectory.t)}")
        tv = tv[sel]
    else:
        tv = np.broadcast_to(truth.point, (len(sol), 3))
    xyz = sol.xyz[sel]
    if sol.kind == "ecef":
        enu = (ecef_to_enu(xyz, truth.point) if truth.mode != "trajectory"
               else _enu_at(xyz - tv, tv))
    else:
        enu = xyz - tv
    d3 = np.linalg.norm(enu, axis=1)
    if truth.mode != "mean" and np.median(d3) > max_truth_distance_m:
        raise ValueError(f"{sol.path}: the truth is {np.median(d3) / 1e3:.1f} km from the solution "
                         f"(median 3-D error over {len(d3)} epochs); check the truth coordinates "
                         "(ECEF X Y Z in m, or --truth-llh LAT LON H in deg/m) and the solution's frame")
    t = sol.t[sel]
    week = np.floor(t / SECONDS_IN_WEEK).astype(int)
    df = pd.DataFrame({
        "t_gpst_s": t, "week": week, "tow_s": np.round(t - week * SECONDS_IN_WEEK, 6),
        "time_gpst": pd.Timestamp(GPS_EPOCH) + pd.to_timedelta(np.round(t * 1e3), unit="ms"),
        "status": sol.q[sel], "status_name": [STATUS_NAMES[q] for q in sol.q[sel]],
        "ns": sol.ns[sel], "ratio": sol.ratio[sel], "age_s": sol.age[sel],
        "e_m": enu[:, 0], "n_m": enu[:, 1], "u_m": enu[:, 2],
        "h_m": np.hypot(enu[:, 0], enu[:, 1]), "d3_m": d3})
    length, expected = _baseline_lengths(sol, truth, xyz, tv, baseline_length_m)
    if length is not None:
        df["length_m"] = length
        if expected is not None:
            df["length_err_m"] = length - expected
    return df, truth


def _baseline_lengths(sol, truth, xyz, tv, baseline_length_m):
    """(measured length per epoch, expected length) [m], either None when unknown."""
    if sol.kind == "enu":
        length = np.linalg.norm(xyz, axis=1)
        true_len = np.linalg.norm(tv, axis=1) if truth.mode != "mean" else None
    else:
        base = truth.base_ecef if truth.base_ecef is not None else sol.ref_pos
        if base is None:
            return None, None
        length = np.linalg.norm(xyz - base, axis=1)
        true_len = np.linalg.norm(tv - base, axis=1) if truth.mode != "mean" else None
    if baseline_length_m is not None:
        return length, float(baseline_length_m)
    return length, true_len
