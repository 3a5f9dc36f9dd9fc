"""Non-observation products of a log: station descriptions and the receiver's own solutions."""

from __future__ import annotations

import math
from dataclasses import dataclass

from gnss.time import GPSTime


@dataclass(frozen=True, slots=True)
class StationInfo:
    """Reference station (RTCM 1005/1006/1007/1008/1033): antenna reference point ECEF [m]."""

    station_id: int
    ecef: tuple[float, float, float] | None = None
    antenna_height_m: float = 0.0
    antenna: str = ""
    receiver: str = ""
    source: str = ""


@dataclass(frozen=True, slots=True)
class ReceiverInfo:
    """A receiver's description of itself (UBX MON-VER). ``receiver``: the type compared
    between two logs, made of the module and firmware extensions (``"u-blox NEO-M8P-2 HPG
    1.40"``), else the software version; ``software``/``hardware`` the raw version strings,
    ``extensions`` the extension strings."""

    receiver: str
    software: str = ""
    hardware: str = ""
    extensions: tuple[str, ...] = ()
    source: str = ""


@dataclass(frozen=True, slots=True)
class ReceiverPvt:
    """The receiver's own navigation solution (UBX NAV-PVT): geodetic WGS84 position
    [deg, deg, m ellipsoidal], NED velocity [m/s], fix type (0 none, 2 2-D, 3 3-D, 4 GNSS+DR,
    5 time only), carrier solution (0 none, 1 float, 2 fixed), number of satellites used."""

    time: GPSTime | None
    lat_deg: float
    lon_deg: float
    height_m: float
    vel_ned: tuple[float, float, float]
    fix_type: int
    carr_soln: int
    num_sv: int
    h_acc_m: float = math.nan
    v_acc_m: float = math.nan


@dataclass(frozen=True, slots=True)
class RelPosNed:
    """UBX NAV-RELPOSNED: rover relative to base, NED [m] with accuracies [m]."""

    time: GPSTime | None
    ned: tuple[float, float, float]
    acc_ned: tuple[float, float, float]
    length_m: float
    heading_deg: float
    fixed: bool
    valid: bool
    is_moving_base: bool
    ref_station_id: int


@dataclass(frozen=True, slots=True)
class Problem:
    """A verified frame (or record) whose content could not be used: byte offset, reason."""

    offset: int
    reason: str
