"""Frame conversions between MAVLink and the project.

MAVLink: positions/velocities NED (north, east, down), body axes FRD (forward, right, down),
yaw from north clockwise, latitude/longitude in degE7, altitude in mm (AMSL). The project
(estimation/, control/): ENU, body FLU, yaw from east counter-clockwise (thesis 2.4). FRD and
FLU differ by a half turn about the forward axis, so roll is the same angle, pitch and yaw
change sign (a positive FLU pitch is nose down: control.quadboat.model accelerates forward
with theta > 0), and yaw_enu = pi/2 - yaw_ned.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gnss.geodesy import enu_rotation, geodetic_to_ecef


def wrap_pi(a: float) -> float:
    """Angle (rad) in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def ned_to_enu(v) -> np.ndarray:
    """NED (..., 3) -> ENU (..., 3)."""
    v = np.asarray(v, float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def frd_to_flu(v) -> np.ndarray:
    """Body FRD (..., 3) -> body FLU (..., 3) (a half turn about x)."""
    v = np.asarray(v, float)
    return np.stack([v[..., 0], -v[..., 1], -v[..., 2]], axis=-1)


def yaw_ned_to_enu(yaw_ned: float) -> float:
    """Heading from north clockwise (rad) -> from east counter-clockwise (rad, wrapped)."""
    return wrap_pi(math.pi / 2.0 - yaw_ned)


def euler_frd_to_flu(roll: float, pitch: float, yaw_ned: float) -> tuple[float, float, float]:
    """MAVLink ATTITUDE (roll, pitch, yaw: FRD/NED, rad) -> the project's (phi, theta, psi)."""
    return roll, -pitch, yaw_ned_to_enu(yaw_ned)


@dataclass(frozen=True)
class LocalFrame:
    """A local ENU frame (m) at a geodetic origin: lat/lon in degrees, alt in m (the MAVLink
    altitude datum, AMSL, for every vehicle alike). Over a landing's few hundred metres the
    difference between AMSL and ellipsoidal height is a constant that cancels."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self):
        if not (-90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0 and math.isfinite(self.alt_m)):
            raise ValueError(f"LocalFrame origin out of range: lat {self.lat_deg}, lon {self.lon_deg}, alt {self.alt_m}")
        lat, lon = math.radians(self.lat_deg), math.radians(self.lon_deg)
        object.__setattr__(self, "_ecef0", geodetic_to_ecef([lat, lon, self.alt_m]))
        object.__setattr__(self, "_rot", enu_rotation(lat, lon))

    def enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
        """ENU (m) of a geodetic point (degrees, m)."""
        p = geodetic_to_ecef([math.radians(lat_deg), math.radians(lon_deg), alt_m])
        return self._rot @ (p - self._ecef0)

    def enu_many(self, llh) -> np.ndarray:
        """(n, 3) ENU m of (n, 3) geodetic points (lat, lon in degrees, alt m); NaN rows stay NaN."""
        llh = np.asarray(llh, float).reshape(-1, 3)
        p = geodetic_to_ecef(np.column_stack([np.radians(llh[:, 0]), np.radians(llh[:, 1]), llh[:, 2]]))
        return (p - self._ecef0) @ self._rot.T
