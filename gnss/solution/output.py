"""Solution outputs shared by every mode: RTKLIB ``.pos`` (column layout of RTKLIB 2.4/demo5
``outsol``, so rtkplot and existing scripts read it), NMEA GGA/RMC, CSV, pandas DataFrame.

Position formats: "llh" (latitude/longitude deg, ellipsoidal height m; sd in ENU), "xyz" (ECEF
m, sd in ECEF), "enu" (baseline from the solution's ``base_pos`` or a given reference, ENU m).
Time formats: "tow" (GPS week + seconds of week, as RTKLIB's default), "ymd"
(``YYYY/MM/DD HH:MM:SS.SSS`` GPST) or "utc" (the same in UTC, the column titled UTC: RTKLIB
rnx2rtkp's ``-t -u``, for matching camera or flight-controller logs kept in UTC).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import IO, Iterable, Sequence

import numpy as np

from gnss.geodesy import covariance_ecef_to_enu, ecef_to_enu, ecef_to_geodetic, enu_rotation
from gnss.models.geoid import msl_height
from gnss.solution.model import Q_DGPS, Q_FIX, Q_FLOAT, Q_PPP, Q_SBAS, Q_SINGLE, STATUS_NAMES, Solution
from gnss.time import GPSTime, leap_seconds

POS_FORMATS = ("llh", "xyz", "enu")
TIME_FORMATS = ("tow", "ymd", "utc")
_QDESC = "Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp,ns=# of satellites"


def _sqvar(c: float) -> float:
    """RTKLIB's signed square root of a covariance term."""
    return math.copysign(math.sqrt(abs(c)), c)


def format_time(t: GPSTime, time_format: str = "tow") -> str:
    if time_format == "tow":
        week, tow = t.week_tow(3)
        return f"{week:4d} {tow:10.3f}"
    if time_format == "ymd":
        # Round to the millisecond first so 59.9996 s never prints as 60.000.
        ms = round(t.seconds * 1000.0)
        d = GPSTime.from_seconds(ms / 1000.0).to_datetime()
        return d.strftime("%Y/%m/%d %H:%M:%S") + f".{(ms % 1000):03d}"
    if time_format == "utc":
        return format_time(t - leap_seconds(t.to_datetime()), "ymd")
    raise ValueError(f"time format {time_format!r}: expected one of {TIME_FORMATS}")


def pos_header(pos_format: str = "llh", time_format: str = "tow", program: str = "coopland",
               inputs: Sequence[str] = (), start: GPSTime | None = None,
               end: GPSTime | None = None, ref_pos=None, extra: Sequence[str] = ()) -> str:
    """The ``%`` header block of a .pos file (ends with the column title line)."""
    lines = [f"% program   : {program}"]
    lines += [f"% inp file  : {p}" for p in inputs]
    for label, t in (("obs start", start), ("obs end  ", end)):
        if t is not None:
            week, tow = t.week_tow(1)
            lines.append(f"% {label} : {format_time(t, 'ymd')[:21]} GPST "
                         f"(week{week:04d} {tow:8.1f}s)")
    if ref_pos is not None:
        llh = ecef_to_geodetic(np.asarray(ref_pos, float))
        lines.append(f"% ref pos   :{math.degrees(llh[0]):14.9f}{math.degrees(llh[1]):15.9f}"
                     f"{llh[2]:11.4f}")
    lines += [f"% {x}" for x in extra]
    lines.append("%")
    tw = 12 if time_format == "tow" else 20
    if pos_format == "llh":
        lines.append(f"% (lat/lon/height=WGS84/ellipsoidal,{_QDESC})")
        cols = (f"{'latitude(deg)':>14s} {'longitude(deg)':>14s} {'height(m)':>10s}"
                f" {'Q':>3s} {'ns':>3s} {'sdn(m)':>8s} {'sde(m)':>8s} {'sdu(m)':>8s}"
                f" {'sdne(m)':>8s} {'sdeu(m)':>8s} {'sdun(m)':>8s}")
    elif pos_format == "xyz":
        lines.append(f"% (x/y/z-ecef=WGS84,{_QDESC})")
        cols = (f"{'x-ecef(m)':>14s} {'y-ecef(m)':>14s} {'z-ecef(m)':>14s}"
                f" {'Q':>3s} {'ns':>3s} {'sdx(m)':>8s} {'sdy(m)':>8s} {'sdz(m)':>8s}"
                f" {'sdxy(m)':>8s} {'sdyz(m)':>8s} {'sdzx(m)':>8s}")
    elif pos_format == "enu":
        lines.append(f"% (e/n/u-baseline=WGS84,{_QDESC})")
        cols = (f"{'e-baseline(m)':>14s} {'n-baseline(m)':>14s} {'u-baseline(m)':>14s}"
                f" {'Q':>3s} {'ns':>3s} {'sde(m)':>8s} {'sdn(m)':>8s} {'sdu(m)':>8s}"
                f" {'sden(m)':>8s} {'sdnu(m)':>8s} {'sdue(m)':>8s}")
    else:
        raise ValueError(f"position format {pos_format!r}: expected one of {POS_FORMATS}")
    label = "UTC" if time_format == "utc" else "GPST"
    lines.append(f"%  {label:<{tw}s} {cols} {'age(s)':>6s} {'ratio':>6s}")
    return "\n".join(lines) + "\n"


def pos_line(sol: Solution, pos_format: str = "llh", time_format: str = "tow",
             ref_pos=None) -> str | None:
    """One .pos data line, or None for an epoch without a solution (RTKLIB writes none)."""
    if not sol.ok or not np.all(np.isfinite(sol.pos)):
        return None
    ts = format_time(sol.time, time_format)
    cov = np.nan_to_num(np.asarray(sol.cov, float))
    tail = f" {sol.age_s:6.2f} {sol.ratio:6.1f}"
    if pos_format == "xyz":
        x, y, z = sol.pos
        sd = (math.sqrt(abs(cov[0, 0])), math.sqrt(abs(cov[1, 1])), math.sqrt(abs(cov[2, 2])),
              _sqvar(cov[0, 1]), _sqvar(cov[1, 2]), _sqvar(cov[2, 0]))
        return (f"{ts} {x:14.4f} {y:14.4f} {z:14.4f} {sol.status:3d} {sol.ns:3d}"
                + "".join(f" {v:8.4f}" for v in sd) + tail)
    if pos_format == "llh":
        lat, lon, h = ecef_to_geodetic(sol.pos)
        q = covariance_ecef_to_enu(cov, sol.pos)
        sd = (math.sqrt(abs(q[1, 1])), math.sqrt(abs(q[0, 0])), math.sqrt(abs(q[2, 2])),
              _sqvar(q[0, 1]), _sqvar(q[0, 2]), _sqvar(q[1, 2]))
        return (f"{ts} {math.degrees(lat):14.9f} {math.degrees(lon):14.9f} {h:10.4f}"
                f" {sol.status:3d} {sol.ns:3d}" + "".join(f" {v:8.4f}" for v in sd) + tail)
    if pos_format == "enu":
        ref = sol.base_pos if ref_pos is None else ref_pos
        if ref is None:
            raise ValueError("ENU baseline output needs a reference position (solution "
                             "base_pos or ref_pos)")
        ref = np.asarray(ref, float)
        e, n, u = ecef_to_enu(sol.pos, ref)
        q = covariance_ecef_to_enu(cov, ref)
        sd = (math.sqrt(abs(q[0, 0])), math.sqrt(abs(q[1, 1])), math.sqrt(abs(q[2, 2])),
              _sqvar(q[0, 1]), _sqvar(q[1, 2]), _sqvar(q[2, 0]))
        return (f"{ts} {e:14.4f} {n:14.4f} {u:14.4f} {sol.status:3d} {sol.ns:3d}"
                + "".join(f" {v:8.4f}" for v in sd) + tail)
    raise ValueError(f"position format {pos_format!r}: expected one of {POS_FORMATS}")


def reason_comment(sol: Solution, time_format: str = "tow") -> str:
    """The ``%`` comment line of a solution that is not fixed: ``% TIME STATUS: REASON``
    (STATUS float, dgps, single or "no solution"; REASON "category: detail", see
    :data:`gnss.rtk.fixing.REASONS`). RTKLIB tools skip ``%`` lines, so the data columns stay
    RTKLIB's."""
    status = "no solution" if not sol.ok else STATUS_NAMES.get(sol.status, str(sol.status))
    return f"% {format_time(sol.time, time_format)} {status}: {sol.reason or sol.quality}"


class PosWriter:
    """Incremental .pos writer: header on the first solution, one line per solved epoch.
    ``skipped`` counts epochs without a solution (written as ``%`` comments when
    ``comment_failures``, so nothing is lost silently); ``comment_reasons``: also a comment
    line (:func:`reason_comment`) after every solved epoch that is not fixed and has a
    reason."""

    def __init__(self, out: IO[str], pos_format: str = "llh", time_format: str = "tow",
                 ref_pos=None, comment_failures: bool = False, comment_reasons: bool = False,
                 **header_kw):
        if pos_format not in POS_FORMATS:
            raise ValueError(f"position format {pos_format!r}: expected one of {POS_FORMATS}")
        format_time(GPSTime(0, 0.0), time_format)  # validates the time format early
        self.out, self.pos_format, self.time_format = out, pos_format, time_format
        self.ref_pos = ref_pos
        self.comment_failures = comment_failures
        self.comment_reasons = comment_reasons
        self.header_kw = header_kw
        self.written = self.skipped = 0
        self._header_done = False

    def write_header(self, start: GPSTime | None = None, end: GPSTime | None = None) -> None:
        # "% ref pos" in every format: the base position lets a report compute the baseline
        self.out.write(pos_header(self.pos_format, self.time_format, start=start, end=end,
                                  ref_pos=self.ref_pos, **self.header_kw))
        self._header_done = True

    def write(self, sol: Solution) -> None:
        if not self._header_done:
            self.write_header()
        line = pos_line(sol, self.pos_format, self.time_format, self.ref_pos)
        if line is None:
            self.skipped += 1
            if self.comment_failures:
                self.out.write(reason_comment(sol, self.time_format) + "\n")
            return
        self.out.write(line + "\n")
        if self.comment_reasons and sol.status != Q_FIX and sol.reason:
            self.out.write(reason_comment(sol, self.time_format) + "\n")
        self.written += 1


def write_pos(path: str | Path, sols: Iterable[Solution], pos_format: str = "llh",
              time_format: str = "tow", ref_pos=None, **header_kw) -> int:
    """Write solutions to a .pos file; returns the number of data lines written."""
    sols = list(sols)
    good = [s for s in sols if s.ok]
    with open(path, "w") as f:
        w = PosWriter(f, pos_format, time_format, ref_pos, **header_kw)
        w.write_header(good[0].time if good else None, good[-1].time if good else None)
        for s in sols:
            w.write(s)
    return w.written


# --- NMEA --------------------------------------------------------------------------------
_GGA_QUALITY = {Q_FIX: 4, Q_FLOAT: 5, Q_SBAS: 2, Q_DGPS: 2, Q_SINGLE: 1, Q_PPP: 5}


def _nmea(body: str) -> str:
    cs = 0
    for ch in body.encode("ascii"):
        cs ^= ch
    return f"${body}*{cs:02X}"


def _deg_min(deg: float, width: int) -> tuple[str, float]:
    a = abs(deg)
    d = int(a)
    m = (a - d) * 60.0
    if round(m, 7) >= 60.0:
        d, m = d + 1, 0.0
    return f"{d:0{width}d}{m:010.7f}", a


def nmea_gga(sol: Solution, talker: str = "GP", geoid=None) -> str:
    """NMEA GGA for a solution: UTC time of day, altitude above mean sea level and geoid
    separation N from ``geoid`` (a :class:`gnss.models.geoid.GeoidGrid`), as a receiver
    reports them; without one the altitude is the ellipsoidal height with separation 0."""
    utc = sol.time.to_utc()
    tod = utc.strftime("%H%M%S") + f".{utc.microsecond // 10000:02d}"
    if not sol.ok:
        return _nmea(f"{talker}GGA,{tod},,,,,0,00,99.9,,M,,M,,")
    lat, lon, h = ecef_to_geodetic(sol.pos)
    alt, sep = msl_height(geoid, lat, lon, h)
    la, _ = _deg_min(math.degrees(lat), 2)
    lo, _ = _deg_min(math.degrees(lon), 3)
    hdop = sol.dops().hdop
    hdop = hdop if math.isfinite(hdop) else 99.9
    age = f"{sol.age_s:.1f}" if sol.status in (Q_FIX, Q_FLOAT, Q_DGPS) else ""
    return _nmea(f"{talker}GGA,{tod},{la},{'N' if lat >= 0 else 'S'},{lo},"
                 f"{'E' if lon >= 0 else 'W'},{_GGA_QUALITY.get(sol.status, 0)},{sol.ns:02d},"
                 f"{hdop:.1f},{alt:.3f},M,{sep:.3f},M,{age},")


def nmea_rmc(sol: Solution, talker: str = "GP") -> str:
    """NMEA RMC: UTC, status, position, speed over ground [knots], course [deg], date."""
    utc = sol.time.to_utc()
    tod = utc.strftime("%H%M%S") + f".{utc.microsecond // 10000:02d}"
    date = utc.strftime("%d%m%y")
    if not sol.ok:
        return _nmea(f"{talker}RMC,{tod},V,,,,,,,{date},,,N")
    lat, lon, _ = ecef_to_geodetic(sol.pos)
    la, _ = _deg_min(math.degrees(lat), 2)
    lo, _ = _deg_min(math.degrees(lon), 3)
    spd = crs = 0.0
    if sol.vel is not None and np.all(np.isfinite(sol.vel)):
        ve, vn, _ = enu_rotation(lat, lon) @ sol.vel
        spd = math.hypot(ve, vn) / 0.514444444
        crs = math.degrees(math.atan2(ve, vn)) % 360.0
    mode = {Q_FIX: "R", Q_FLOAT: "F", Q_DGPS: "D", Q_SBAS: "D"}.get(sol.status, "A")
    return _nmea(f"{talker}RMC,{tod},A,{la},{'N' if lat >= 0 else 'S'},{lo},"
                 f"{'E' if lon >= 0 else 'W'},{spd:.3f},{crs:.1f},{date},,,{mode}")


def nmea_hdt(heading_deg: float | None, talker: str = "GP") -> str:
    """NMEA HDT: true heading [deg]; an empty field when there is none."""
    h = "" if heading_deg is None or not math.isfinite(heading_deg) else f"{heading_deg % 360.0:.3f}"
    return _nmea(f"{talker}HDT,{h},T")


# --- tables ------------------------------------------------------------------------------
DATAFRAME_COLUMNS = ["time", "week", "tow", "status", "quality", "ns", "x", "y", "z", "lat_deg",
                     "lon_deg", "height_m", "sdn", "sde", "sdu", "vx", "vy", "vz", "clock_m",
                     "clock_drift_mps", "gdop", "pdop", "hdop", "vdop", "age_s", "ratio",
                     "reason"]


def solutions_to_dataframe(sols: Iterable[Solution]):
    """One row per epoch (also failed ones, status 0, with the reason). Times GPST."""
    import pandas as pd

    rows = []
    for s in sols:
        if s.ok:
            lat, lon, h = ecef_to_geodetic(s.pos)
            sd = s.sd_enu
        else:
            lat = lon = h = math.nan
            sd = (math.nan,) * 3
        v = s.vel if s.vel is not None else (math.nan,) * 3
        ref_clk = next(iter(s.clock_m.values()), math.nan)
        d = s.dops()
        rows.append((s.time.to_datetime(), s.time.week, s.time.tow, s.status, s.quality, s.ns,
                     *s.pos, math.degrees(lat), math.degrees(lon), h, sd[1], sd[0], sd[2], *v,
                     ref_clk, s.clock_drift_mps, d.gdop, d.pdop, d.hdop, d.vdop,
                     s.age_s, s.ratio, s.reason))
    return pd.DataFrame(rows, columns=DATAFRAME_COLUMNS)


def write_csv(path: str | Path, sols: Iterable[Solution]) -> int:
    """CSV of :func:`solutions_to_dataframe`; returns the number of rows."""
    df = solutions_to_dataframe(sols)
    df.to_csv(path, index=False, float_format="%.6f")
    return len(df)
