"""WGS84 geodesy: ECEF <-> geodetic, local ENU frames, azimuth/elevation, Haversine distance.

Written out here (a few lines each) rather than depending on pymap3d: the formulas are short,
vectorized with numpy, and this keeps the GNSS core free of an extra dependency.
Angles are radians unless a name ends in ``_deg``; distances metres; ECEF is WGS84 (ITRF-like).
"""

from __future__ import annotations

import math

import numpy as np

WGS84_A = 6378137.0                 # semi-major axis [m]
WGS84_F = 1.0 / 298.257223563       # flattening
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared
EARTH_MEAN_RADIUS_M = 6371008.8     # IUGG mean radius, for the Haversine distance


def ecef_to_geodetic(xyz) -> np.ndarray:
    """ECEF [m] (..., 3) -> geodetic (..., 3): latitude [rad], longitude [rad], ellipsoidal
    height [m]. Bowring's iteration to below 1e-12 rad (a few iterations suffice everywhere
    but the Earth's centre, which returns lat 0 / height -a)."""
    xyz = np.asarray(xyz, dtype=float)
    if xyz.shape == (3,):
        # as Python floats: numpy scalars make the same arithmetic twice as slow
        return np.array(_ecef_to_geodetic_scalar(*xyz.tolist()))
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    p2 = x * x + y * y
    p = np.sqrt(p2)
    lon = np.arctan2(y, x)
    zk = z.copy() if np.ndim(z) else np.array(z, dtype=float)
    v = np.full_like(p, WGS84_A)
    for _ in range(10):
        r = np.sqrt(p2 + zk * zk)
        sinlat = np.divide(zk, r, out=np.zeros_like(zk), where=r > 0)
        v = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sinlat * sinlat)
        zk_new = z + v * WGS84_E2 * sinlat
        if np.all(np.abs(zk_new - zk) < 1e-4):
            zk = zk_new
            break
        zk = zk_new
    lat = np.where(p2 > 1e-12, np.arctan(zk / np.maximum(p, 1e-300)),
                   np.where(z > 0, np.pi / 2, -np.pi / 2))
    h = np.sqrt(p2 + zk * zk) - v
    return np.stack([lat, lon, h], axis=-1)


def _ecef_to_geodetic_scalar(x: float, y: float, z: float) -> tuple[float, float, float]:
    # Same iteration as the array path, in plain floats: the solver converts one point per
    # iteration and numpy's per-call overhead dominated there.
    p2 = x * x + y * y
    zk, v = z, WGS84_A
    for _ in range(10):
        r = math.sqrt(p2 + zk * zk)
        sinlat = zk / r if r > 0 else 0.0
        v = WGS84_A / math.sqrt(1.0 - WGS84_E2 * sinlat * sinlat)
        zn = z + v * WGS84_E2 * sinlat
        done = abs(zn - zk) < 1e-4
        zk = zn
        if done:
            break
    if p2 > 1e-12:
        lat = math.atan(zk / math.sqrt(p2))
    else:
        lat = math.pi / 2 if z > 0 else -math.pi / 2
    return lat, math.atan2(y, x), math.sqrt(p2 + zk * zk) - v


def geodetic_to_ecef(llh) -> np.ndarray:
    """Geodetic (..., 3) latitude [rad], longitude [rad], height [m] -> ECEF [m] (..., 3)."""
    llh = np.asarray(llh, dtype=float)
    lat, lon, h = llh[..., 0], llh[..., 1], llh[..., 2]
    sl, cl = np.sin(lat), np.cos(lat)
    v = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sl * sl)
    return np.stack([(v + h) * cl * np.cos(lon), (v + h) * cl * np.sin(lon),
                     (v * (1.0 - WGS84_E2) + h) * sl], axis=-1)


def enu_rotation(lat: float, lon: float) -> np.ndarray:
    """3x3 matrix E with ENU = E @ dECEF at geodetic latitude/longitude [rad]."""
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array([[-so, co, 0.0],
                     [-sl * co, -sl * so, cl],
                     [cl * co, cl * so, sl]])


def ecef_to_enu(xyz, ref_ecef) -> np.ndarray:
    """ECEF points (..., 3) [m] -> ENU [m] relative to ``ref_ecef`` (3,)."""
    ref = np.asarray(ref_ecef, dtype=float)
    lat, lon, _ = ecef_to_geodetic(ref)
    return (np.asarray(xyz, dtype=float) - ref) @ enu_rotation(lat, lon).T


def enu_to_ecef(enu, ref_ecef) -> np.ndarray:
    """ENU (..., 3) [m] relative to ``ref_ecef`` -> ECEF [m]."""
    ref = np.asarray(ref_ecef, dtype=float)
    lat, lon, _ = ecef_to_geodetic(ref)
    return np.asarray(enu, dtype=float) @ enu_rotation(lat, lon) + ref


def covariance_ecef_to_enu(cov_ecef, ref_ecef) -> np.ndarray:
    """Rotate a 3x3 ECEF position covariance [m^2] into the ENU frame at ``ref_ecef``."""
    lat, lon, _ = ecef_to_geodetic(np.asarray(ref_ecef, dtype=float))
    e = enu_rotation(lat, lon)
    return e @ np.asarray(cov_ecef, dtype=float) @ e.T


def azel(sat_ecef, rcv_ecef) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth [rad, 0..2pi from north, clockwise] and elevation [rad] of satellites
    ``sat_ecef`` (n, 3) [m] seen from ``rcv_ecef`` (3,) [m]. A receiver at the Earth's centre
    (no position yet) sees everything at elevation pi/2."""
    rcv = np.asarray(rcv_ecef, dtype=float)
    sat = np.atleast_2d(np.asarray(sat_ecef, dtype=float))
    if np.dot(rcv, rcv) < 1.0:
        return np.zeros(len(sat)), np.full(len(sat), np.pi / 2)
    lat, lon, _ = ecef_to_geodetic(rcv)
    d = sat - rcv
    enu = d @ enu_rotation(lat, lon).T
    rng = np.linalg.norm(enu, axis=1)
    az = np.mod(np.arctan2(enu[:, 0], enu[:, 1]), 2 * np.pi)
    el = np.arcsin(np.clip(enu[:, 2] / np.maximum(rng, 1e-9), -1.0, 1.0))
    return az, el


def haversine_m(lat1, lon1, lat2, lon2, radius_m: float = EARTH_MEAN_RADIUS_M):
    """Great-circle distance [m] between geodetic points [rad] on a sphere of ``radius_m``
    (thesis 8.1.1): a = sin^2(dphi/2) + cos phi1 cos phi2 sin^2(dlambda/2),
    d = 2R atan2(sqrt a, sqrt(1-a))."""
    a = (np.sin((lat2 - lat1) / 2) ** 2
         + np.cos(lat1) * np.cos(lat2) * np.sin((lon2 - lon1) / 2) ** 2)
    return 2.0 * radius_m * np.arctan2(np.sqrt(a), np.sqrt(1.0 - a))
