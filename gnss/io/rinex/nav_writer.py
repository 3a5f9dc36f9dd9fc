"""RINEX 3.04 mixed navigation writer from an :class:`gnss.models.ephemeris.EphemerisStore`.

Inverse of :mod:`gnss.io.rinex.nav_reader`: BeiDou toc is written in BDT and its week is the BDT
week; GLONASS epochs are UTC, the first clock field is -TauN and the frame time is seconds of the
UTC week; Galileo weeks are GPS-aligned (RINEX 3 convention).

The model keeps no transmission time, so the "transmission time of message" field carries the
toe (seconds of the system week); L2 codes / L2P flag (GPS) are written 0 (not kept either).
Header: IONOSPHERIC CORR GPSA/GPSB (store.iono), BDSA/BDSB (store.iono_bds), TIME SYSTEM CORR
GPUT and LEAP SECONDS (store.utc). Numbers are D19.12 (written with an 'E' exponent, which
RINEX 3 allows), 13 significant digits.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from pathlib import Path

from gnss.io.rinex.common import from_gpst, header_line
from gnss.models.ephemeris import Ephemeris, EphemerisStore, GlonassEphemeris, KeplerEphemeris
from gnss.time import BDT_WEEK_OFFSET, GPS_EPOCH, SECONDS_IN_WEEK

_SYS_ORDER = "GRECJSI"


def _d(v: float) -> str:
    return " " * 19 if math.isnan(v) else f"{v:19.12E}"


def _orbit(vals: list[float]) -> str:
    return ("    " + "".join(_d(v) for v in vals)).rstrip() + "\n"


def _epoch(sat: str, t: _dt.datetime) -> str:
    if t.microsecond >= 500000:  # nav epochs are whole seconds
        t += _dt.timedelta(seconds=1)
    return f"{sat} {t.year:4d} {t.month:02d} {t.day:02d} {t.hour:02d} {t.minute:02d} {t.second:02d}"


def format_kepler(e: KeplerEphemeris) -> list[str]:
    """The 8 lines of a GPS/Galileo/QZSS/BeiDou record."""
    sys = e.sat[0]
    if sys == "C":
        toc = from_gpst(e.toc, "BDT")
        week = (e.toe - 14.0).week - BDT_WEEK_OFFSET
    else:
        toc = from_gpst(e.toc, "GPS")
        week = e.toe.week
    if sys == "E":
        f20, f22, f26, last = float(e.data_source), 0.0, e.tgd2, [e.toe_sys]
    elif sys == "C":
        f20, f22, f26, last = 0.0, 0.0, e.tgd2, [e.toe_sys, float(e.iodc)]
    elif sys == "J":
        f20, f22, f26, last = 0.0, 0.0, float(e.iodc), [e.toe_sys, 0.0 if e.fit_h <= 2 else 1.0]
    else:
        f20, f22, f26, last = 0.0, 0.0, float(e.iodc), [e.toe_sys, e.fit_h]
    return [
        _epoch(e.sat, toc) + _d(e.af0) + _d(e.af1) + _d(e.af2) + "\n",
        _orbit([float(e.iode), e.crs, e.delta_n, e.m0]),
        _orbit([e.cuc, e.e, e.cus, e.sqrt_a]),
        _orbit([e.toe_sys, e.cic, e.omega0, e.cis]),
        _orbit([e.i0, e.crc, e.omega, e.omega_dot]),
        _orbit([e.idot, f20, float(week), f22]),
        _orbit([e.ura_m, float(e.health), e.tgd, f26]),  # NaN -> blank
        _orbit(last),
    ]


def format_glonass(g: GlonassEphemeris) -> list[str]:
    """The 4 lines of a GLONASS record (epoch and frame time in UTC)."""
    toc = g.toe.to_utc()
    tof = g.tof.to_utc()
    tof_week_s = ((tof - GPS_EPOCH).total_seconds()) % SECONDS_IN_WEEK
    x, y, z = (v / 1e3 for v in g.pos)
    vx, vy, vz = (v / 1e3 for v in g.vel)
    ax, ay, az = (v / 1e3 for v in g.acc)
    return [
        _epoch(g.sat, toc) + _d(-g.taun) + _d(g.gamn) + _d(tof_week_s) + "\n",
        _orbit([x, vx, ax, float(g.health)]),
        _orbit([y, vy, ay, float(g.fcn)]),
        _orbit([z, vz, az, float(g.age_d)]),
    ]


def format_nav_header(store: EphemerisStore) -> list[str]:
    out = [header_line(f"{3.04:9.2f}{'':11}{'N: GNSS NAV DATA':<20}{'M: Mixed':<20}",
                       "RINEX VERSION / TYPE")]
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%d %H%M%S UTC")
    out.append(header_line(f"{'coopland':<20}{'':<20}{now:<20}", "PGM / RUN BY / DATE"))
    for key, iono in (("GPS", store.iono), ("BDS", store.iono_bds)):
        if iono is not None:
            for suffix, vals in (("A", iono.alpha), ("B", iono.beta)):
                out.append(header_line(f"{key}{suffix} " + "".join(f"{v:12.4E}" for v in vals),
                                       "IONOSPHERIC CORR"))
    u = store.utc
    if u is not None:
        out.append(header_line(f"GPUT {u.a0:17.10E}{u.a1:16.9E} {int(u.tot):6d} {u.wnt:4d}",
                               "TIME SYSTEM CORR"))
        out.append(header_line(f"{u.dt_ls:6d}{u.dt_lsf:6d}{u.wn_lsf:6d}{u.dn:6d}", "LEAP SECONDS"))
    out.append(header_line("", "END OF HEADER"))
    return out


def _order(e: Ephemeris) -> tuple:
    return _SYS_ORDER.find(e.sat[0]), e.sat, e.toe.seconds, e.iode


def write_rinex_nav(path: str | os.PathLike, store: EphemerisStore) -> int:
    """Write every ephemeris of ``store`` as a RINEX 3.04 mixed navigation file (sorted by system,
    satellite, toe). Returns the number of records written."""
    ephs = sorted(store.all(), key=_order)
    p = Path(path)
    try:
        with open(p, "w", encoding="ascii", newline="\n") as f:
            f.writelines(format_nav_header(store))
            for e in ephs:
                f.writelines(format_glonass(e) if isinstance(e, GlonassEphemeris)
                             else format_kepler(e))
    except OSError as err:
        raise OSError(f"{p}: cannot write RINEX navigation file: {err.strerror or err}") from err
    return len(ephs)
