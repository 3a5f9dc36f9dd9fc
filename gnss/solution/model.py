"""The position solution every mode produces (SPP now, DGPS/RTK later), RTKLIB-compatible.

Status codes are RTKLIB's SOLQ_*: 0 none, 1 fix, 2 float, 3 SBAS, 4 DGPS, 5 single, 6 PPP.
Times are GPST; positions ECEF WGS84 [m]; covariances [m^2] in ECEF.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from gnss.geodesy import covariance_ecef_to_enu, ecef_to_geodetic, enu_rotation
from gnss.time import GPSTime

Q_NONE, Q_FIX, Q_FLOAT, Q_SBAS, Q_DGPS, Q_SINGLE, Q_PPP = 0, 1, 2, 3, 4, 5, 6
STATUS_NAMES = {0: "none", 1: "fix", 2: "float", 3: "sbas", 4: "dgps", 5: "single", 6: "ppp"}


_AGE = re.compile(r"age of differential -?\d+(?:\.\d+)? s")


def reason_group(reason: str) -> str:
    """``reason`` without its per-epoch detail -- the text before " (" and the age figure of
    "age of differential 31.0 s > 30 s" -- so that a run's summary counts like epochs together
    (a base that stops for a minute gives one line, not sixty)."""
    return _AGE.sub("age of differential", reason.split(" (")[0])

@dataclass(frozen=True, slots=True)
class Dop:
    """Dilution of precision (unitless): geometric, position, horizontal, vertical, time."""

    gdop: float = math.nan
    pdop: float = math.nan
    hdop: float = math.nan
    vdop: float = math.nan
    tdop: float = math.nan

    @classmethod
    def from_los(cls, los: np.ndarray, pos: np.ndarray) -> "Dop":
        """DOP of the unit vectors receiver -> satellite ``los`` (n, 3, ECEF) at ``pos`` (ECEF
        m) with one receiver clock, as RTKLIB's dops() gives it for its NMEA GGA; all NaN
        with fewer than 4 satellites or a singular geometry."""
        if len(los) < 4:
            return cls()
        lat, lon, _ = ecef_to_geodetic(pos)
        h = np.empty((len(los), 4))
        h[:, :3] = -(los @ enu_rotation(lat, lon).T)
        h[:, 3] = 1.0
        try:
            q = np.linalg.inv(h.T @ h)
        except np.linalg.LinAlgError:
            return cls()
        d = np.diag(q)
        if not np.all(d > 0):
            return cls()
        return cls(gdop=float(np.sqrt(d.sum())), pdop=float(np.sqrt(d[:3].sum())),
                   hdop=float(np.sqrt(d[:2].sum())), vdop=float(np.sqrt(d[2])),
                   tdop=float(np.sqrt(d[3])))


@dataclass(frozen=True, slots=True)
class Geometry:
    """The satellites a solution used, seen from its receiver: ``los`` (n, 3) unit vectors
    receiver -> satellite (ECEF), ``sats`` (n,) their names, one row per signal used (a
    satellite may repeat)."""

    los: np.ndarray
    sats: np.ndarray

    def dop(self, pos: np.ndarray) -> Dop:
        """:meth:`Dop.from_los` of the satellites, each once, at ``pos`` (ECEF m)."""
        first: dict[str, int] = {}
        for i, s in enumerate(self.sats.tolist()):
            first.setdefault(s, i)
        return Dop.from_los(self.los[list(first.values())], pos)


@dataclass(slots=True)
class Solution:
    """One epoch's solution.

    ``time``: GPST of the solution (reception time corrected by the receiver clock).
    ``pos`` (3,) ECEF [m]; ``cov`` (3,3) ECEF [m^2]; ``vel`` (3,) ECEF [m/s] or None, ``vel_cov``.
    ``clock_m``: receiver clock per clock group in metres (c * dt_r of that system's signals;
    the first is the reference, the others include their inter-system bias; QZSS shares "G")
    and ``isb_m`` the differences to the reference. ``clock_drift_mps``: c * clock drift [m/s].
    ``status``: RTKLIB Q code (0 = no solution, then ``reason`` says why). ``quality``: a short
    flag ("ok", "raim-excluded", "raim-failed", "few-sats", "no-ephemeris", "diverged", ...).
    ``residuals``: post-fit pseudorange residuals [m] per used satellite; ``excluded``:
    satellite -> reason for every satellite observed but not used. ``azel_deg``: azimuth and
    elevation [deg] of the used satellites.
    ``base_pos``: ECEF [m] of the reference for relative (ENU baseline) output, else None.
    ``age_s``: differential age [s]; ``ratio``: ambiguity ratio test (0 for single).
    ``geometry``: the satellites used as seen from the receiver (RTK), for :meth:`dops`.
    """

    time: GPSTime
    status: int = Q_NONE
    pos: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    cov: np.ndarray = field(default_factory=lambda: np.full((3, 3), np.nan))
    vel: np.ndarray | None = None
    vel_cov: np.ndarray | None = None
    clock_m: dict[str, float] = field(default_factory=dict)
    isb_m: dict[str, float] = field(default_factory=dict)
    clock_drift_mps: float = math.nan
    ns: int = 0
    sats: tuple[str, ...] = ()
    residuals: dict[str, float] = field(default_factory=dict)
    azel_deg: dict[str, tuple[float, float]] = field(default_factory=dict)
    excluded: dict[str, str] = field(default_factory=dict)
    dop: Dop = field(default_factory=Dop)
    quality: str = ""
    reason: str = ""
    iterations: int = 0
    chi2: float = math.nan
    dof: int = 0
    age_s: float = 0.0
    ratio: float = 0.0
    base_pos: np.ndarray | None = None
    geometry: Geometry | None = None

    @property
    def ok(self) -> bool:
        return self.status != Q_NONE

    def dops(self) -> Dop:
        """:attr:`dop`, or when the solver did not compute it (RTK), that of :attr:`geometry`."""
        if math.isfinite(self.dop.hdop) or self.geometry is None or self.pos is None:
            return self.dop
        return self.geometry.dop(self.pos)

    @property
    def llh(self) -> np.ndarray:
        """Geodetic latitude [rad], longitude [rad], ellipsoidal height [m]."""
        return ecef_to_geodetic(self.pos)

    def cov_enu(self, at=None) -> np.ndarray:
        """Position covariance [m^2] rotated into ENU at ``at`` (default the solution)."""
        return covariance_ecef_to_enu(self.cov, self.pos if at is None else at)

    @property
    def sd_enu(self) -> np.ndarray:
        """Standard deviations east, north, up [m]."""
        return np.sqrt(np.abs(np.diag(self.cov_enu())))
