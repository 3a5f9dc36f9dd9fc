"""RINEX 2.10-2.12 (GPS ``.n``, GLONASS ``.g``, 2.12 Galileo ``.e``/``.l`` and QZSS), 3.0x (mixed
``.P``/``.rnx``) and 4.0x navigation reader.

RINEX 4 puts a line ``> TYPE SV MESSAGE`` before every record: ``EPH`` records of the legacy
messages (GPS/QZSS LNAV, Galileo INAV/FNAV, BeiDou D1/D2, GLONASS FDMA) have a RINEX 3 body
and are read as RINEX 3 records (GLONASS FDMA's fourth orbit line, status flags and group
delay, is not used); the GPS Klobuchar coefficients, in RINEX 3 a header line, come as ``ION``
records (``> ION G.. LNAV``: the latest one read is ``store.iono`` when the header has none).
Ephemerides of the modernized messages (CNAV, CNV1-3, L1OC ...) and the STO, EOP and other
ION records are counted in ``skipped`` by type: the models here use none of them.

Records become :class:`gnss.models.ephemeris.KeplerEphemeris` (G, E, J, C) or
:class:`gnss.models.ephemeris.GlonassEphemeris` (R), all times GPST:

* GPS/QZSS/Galileo toc are GPST/GST (= GPST). BeiDou toc is BDT and becomes GPST (+14 s); the BDT
  toe stays in ``toe_sys``. toe is dated from toc's week rather than the record's week field, so a
  file with 10-bit weeks is still dated right (toe within half a week of toc).
* GLONASS: the record epoch (= toe) and frame time are UTC -> GPST with the leap seconds in force.
  RINEX stores -TauN and +GammaN: ``taun`` is the negated first clock field, ``gamn`` the second.
  Positions/velocities/accelerations are km, km/s, km/s^2 in the file and m, m/s, m/s^2 here.
* Header ION ALPHA/BETA or IONOSPHERIC CORR GPSA/GPSB -> ``store.iono``; BDSA/BDSB ->
  ``store.iono_bds``; DELTA-UTC or TIME SYSTEM CORR GPUT (+ LEAP SECONDS) -> ``store.utc``.
  Galileo NeQuick (GAL) and QZSS (QZSA/B) coefficients are kept in ``header.iono`` only.

SBAS and NavIC records are skipped and counted (the model has no type for them).
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from collections import Counter
from dataclasses import dataclass, field
from typing import Iterable, Iterator

from gnss.io.rinex.common import (MAX_LEADING_BLANK_LINES, Reject, fields, fint, fnum, label,
                                  leading_blank_reject, not_rinex, numbers, parse_datetime,
                                  read_lines, sat_id, sniff_line, to_gpst)
from gnss.models.ephemeris import (Ephemeris, EphemerisStore, GlonassEphemeris, KeplerEphemeris,
                                   KlobucharParams, UtcParams)
from gnss.time import GPSTime, SECONDS_IN_WEEK, leap_seconds

SOURCE = "RINEX"
NAN = math.nan
_ORBIT_LINES = {"G": 7, "E": 7, "J": 7, "C": 7, "I": 7, "R": 3, "S": 3}
# RINEX 4 EPH message types whose body is a RINEX 3 record (SBAS and NavIC are then skipped
# as in RINEX 3: no model type)
_V4_LEGACY = {"G": ("LNAV",), "J": ("LNAV",), "E": ("INAV", "FNAV"), "C": ("D1", "D2"),
              "R": ("FDMA",), "S": ("SBAS",), "I": ("LNAV",)}
# RINEX 2 file type -> system; 2.12 (teqc, JAXA) adds E/L (Galileo) and J (QZSS), and JAXA's
# QZSS files are type N with system J in column 41 (the header's system letter then wins).
_V2_SYSTEM = {"N": "G", "G": "R", "H": "S", "E": "E", "L": "E", "J": "J"}


@dataclass
class RinexNavHeader:
    """Navigation header. ``iono``: label (GPSA, GPSB, GAL, BDSA, ...) -> coefficients as in the
    file (s, s/semicircle^n); ``time_corr``: label (GPUT, GAUT, ...) -> (a0 [s], a1 [s/s], T [s],
    W [week]); ``leap_seconds`` current GPST-UTC [s] if given."""

    version: float
    file_type: str
    system: str
    program: str = ""
    iono: dict[str, tuple[float, ...]] = field(default_factory=dict)
    time_corr: dict[str, tuple[float, float, int, int]] = field(default_factory=dict)
    leap_seconds: int | None = None
    leap_future: tuple[int, int, int] | None = None  # (dt_lsf, wn_lsf, dn) where RINEX 3 gives it
    comments: list[str] = field(default_factory=list)
    n_header_lines: int = 0


@dataclass
class RinexNavFile:
    """A whole navigation file: header, the store it filled, what was read and what was skipped.
    ``records``: parsed records per system; ``duplicates``: records already in the store;
    ``skipped``: reason -> count of well-formed records not converted; ``rejects``: malformed."""

    path: str
    header: RinexNavHeader
    store: EphemerisStore
    records: Counter = field(default_factory=Counter)
    duplicates: int = 0
    skipped: Counter = field(default_factory=Counter)
    rejects: list[Reject] = field(default_factory=list)


def _time_corr(line: str, start: int, ends: tuple[int, int, int, int]):
    """(a0, a1, T, W) by the standard columns, else by scanning numbers (layouts vary)."""
    a, b, c, d = ends
    try:
        return fnum(line[start:a]), fnum(line[a:b]), int(line[b:c]), int(line[c:d])
    except ValueError:
        v = numbers(line[start:60])
        if len(v) < 4:
            raise ValueError(f"expected a0 a1 T W, got {line[:60].strip()!r}") from None
        return v[0], v[1], int(v[2]), int(v[3])


def _parse_header(head: list[str], name: str, rejects: list[Reject],
                  first_line: int = 1) -> RinexNavHeader:
    """``first_line``: the file's line number of ``head[0]`` (1-based)."""
    if not head or not head[0].strip():
        raise ValueError(f"{name}: empty file, not a RINEX navigation file")
    kind = sniff_line(head[0])
    if kind is None:
        raise not_rinex(name, head[0])
    if kind.file_type not in _V2_SYSTEM or (kind.version >= 3 and kind.file_type != "N"):
        raise ValueError(f"{name}: RINEX type {kind.file_type!r} is not a navigation file")
    if not 2.0 <= kind.version < 5.0:
        raise ValueError(f"{name}: RINEX version {kind.version} not supported (2.xx, 3.xx, 4.xx)")
    system = _V2_SYSTEM[kind.file_type] if kind.version < 3 else (kind.system.strip() or "M")
    if kind.version < 3 and kind.file_type == "N" and kind.system in ("E", "J"):
        system = kind.system
    h = RinexNavHeader(kind.version, kind.file_type, system)
    for i, line in enumerate(head[1:], start=first_line + 1):
        lab = label(line)
        try:
            if lab == "END OF HEADER":
                h.n_header_lines = i
                return h
            if lab == "PGM / RUN BY / DATE":
                h.program = line[0:20].strip()
            elif lab == "COMMENT":
                h.comments.append(line[:60].rstrip())
            elif lab in ("ION ALPHA", "ION BETA"):
                h.iono["GPSA" if lab == "ION ALPHA" else "GPSB"] = tuple(fields(line, 2, 12, 4))
            elif lab == "IONOSPHERIC CORR":
                key = line[0:4].strip()
                h.iono[key] = tuple(fields(line, 5, 12, 4 if key != "GAL" else 3))
            elif lab == "DELTA-UTC: A0,A1,T,W":
                h.time_corr["GPUT"] = _time_corr(line, 3, (22, 41, 50, 59))
            elif lab == "TIME SYSTEM CORR":
                h.time_corr[line[0:4].strip()] = _time_corr(line, 5, (22, 38, 45, 50))
            elif lab == "LEAP SECONDS":
                h.leap_seconds = int(line[0:6])
                if line[6:24].strip():
                    h.leap_future = (fint(line[6:12]), fint(line[12:18]), fint(line[18:24]))
        except (ValueError, IndexError) as e:
            rejects.append(Reject(name, i, f"malformed header line {lab!r}: {e}"))
    raise ValueError(f"{name}: RINEX header has no END OF HEADER ({len(head)} lines)")


def _near(t: GPSTime, ref: GPSTime) -> GPSTime:
    """``t`` moved by whole weeks to within half a week of ``ref``."""
    dt = t - ref
    return t + SECONDS_IN_WEEK * -round(dt / SECONDS_IN_WEEK)


def _kepler(sat: str, toc_dt: _dt.datetime, d: list[float]) -> KeplerEphemeris:
    sys = sat[0]
    toc = to_gpst(toc_dt, "BDT" if sys == "C" else "GPS")
    toes = d[11]
    if sys == "C":
        toe = _near(GPSTime((toc - 14.0).week, toes) + 14.0, toc)
    else:
        toe = _near(GPSTime(toc.week, toes), toc)
    if sys == "J":
        fit = d[28] if d[28] > 1 else (2.0 if d[28] == 0 else 4.0)  # QZSS: 0/1 flag
    elif sys == "G":
        fit = d[28] if d[28] > 0 else 4.0
    else:
        fit = 4.0
    iode = int(d[3])
    iodc = iode if sys == "E" else int(d[28] if sys == "C" else d[26])
    return KeplerEphemeris(
        sat=sat, iode=iode, iodc=iodc, toe=toe, toc=toc, toe_sys=toes, sqrt_a=d[10], e=d[8],
        i0=d[15], omega0=d[13], omega=d[17], m0=d[6], delta_n=d[5], idot=d[19], omega_dot=d[18],
        cuc=d[7], cus=d[9], crc=d[16], crs=d[4], cic=d[12], cis=d[14], af0=d[0], af1=d[1],
        af2=d[2], tgd=d[25], tgd2=d[26] if sys in "EC" else math.nan, health=int(d[24]),
        ura_m=d[23], fit_h=fit, source=SOURCE, data_source=int(d[20]) if sys == "E" else 0)


def _glonass(sat: str, toc_utc: _dt.datetime, d: list[float], v3: bool) -> GlonassEphemeris:
    day0 = _dt.datetime(toc_utc.year, toc_utc.month, toc_utc.day)
    tod = math.fmod(d[2], 86400.0) if v3 else d[2]  # v3: s of UTC week; v2: s of UTC day
    tof_utc = day0 + _dt.timedelta(seconds=tod)
    off = (tof_utc - toc_utc).total_seconds()
    if off > 43200:
        tof_utc -= _dt.timedelta(days=1)
    elif off < -43200:
        tof_utc += _dt.timedelta(days=1)
    sod = (toc_utc - day0).total_seconds()
    tb = int(math.fmod(sod + 10800.0, 86400.0) / 900.0 + 0.5)  # tb index in Moscow time
    return GlonassEphemeris(
        sat=sat, iode=tb, fcn=int(d[10]), toe=GPSTime.from_utc(toc_utc),
        tof=GPSTime.from_utc(tof_utc), pos=(d[3] * 1e3, d[7] * 1e3, d[11] * 1e3),
        vel=(d[4] * 1e3, d[8] * 1e3, d[12] * 1e3), acc=(d[5] * 1e3, d[9] * 1e3, d[13] * 1e3),
        taun=-d[0], gamn=d[1], health=int(d[6]), age_d=int(d[14]), source=SOURCE)


class _OrbitLineError(ValueError):
    """A bad field on a record's orbit line ``offset`` (1 = the line after the first)."""

    def __init__(self, offset: int, message: str) -> None:
        super().__init__(message)
        self.offset = offset


def _orbit_fields(rec: list[str], first_col: int) -> list[float]:
    """The 4 x D19.12 fields of each orbit line of ``rec`` (blank: NaN), read from ``first_col``."""
    out: list[float] = []
    for k, ln in enumerate(rec[1:], 1):
        try:
            out += fields(ln, first_col, 19, 4, NAN)
        except ValueError as e:
            raise _OrbitLineError(k, str(e)) from None
    return out


class RinexNavReader:
    """Iterate the ephemerides of a RINEX navigation text stream; ``header`` parsed at once."""

    def __init__(self, lines: Iterable[str], name: str = "<stream>"):
        self.name = name
        self.rejects: list[Reject] = []
        self.records: Counter = Counter()
        self.skipped: Counter = Counter()
        self._it = iter(lines)
        self._no = 0
        head: list[str] = []
        blanks = 0
        for line in self._it:
            self._no += 1
            if not head and not line.strip() and blanks < MAX_LEADING_BLANK_LINES:
                blanks += 1
                continue
            head.append(line.rstrip("\r\n"))
            if len(head) == 1 and "RINEX VERSION / TYPE" not in head[0][60:80]:
                break
            if label(head[-1]) == "END OF HEADER":
                break
        if blanks and head:
            self.rejects.append(leading_blank_reject(name, blanks))
        self.header = _parse_header(head, name, self.rejects, first_line=blanks + 1)
        self._v3 = self.header.version >= 3.0
        self._v4 = self.header.version >= 4.0
        self._ion_gps: tuple[tuple[float, ...], tuple[float, ...]] | None = None  # RINEX 4 ION

    def _records(self) -> Iterator[tuple[int, list[str]]]:
        rec: list[str] = []
        start = 0
        for line in self._it:
            self._no += 1
            line = line.rstrip("\r\n")
            if not line.strip():
                continue
            # RINEX 4: a record runs from its '>' line to the next one; 2/3: from a line that
            # does not start with blanks (the orbit lines do)
            starts = line[:1] == ">" if self._v4 else line[:3] != "   "
            if not starts:
                if rec:
                    rec.append(line)
                else:
                    self.rejects.append(Reject(self.name, self._no, (
                        "line before the first '>' record line" if self._v4 else
                        "orbit line outside a record") + ": skipped"))
                continue
            if rec:
                yield start, rec
            rec, start = [line], self._no
        if rec:
            yield start, rec

    def __iter__(self) -> Iterator[Ephemeris]:
        for no, rec in self._records():
            try:
                eph = self._convert_v4(rec) if self._v4 else self._convert(rec)
            except (ValueError, IndexError) as e:
                # a damaged orbit field is named at its own line, the record's first line said
                # nothing of where among its 8 lines it was
                at = no + e.offset if isinstance(e, _OrbitLineError) else no
                where = f" (record of line {no})" if at != no else ""
                self.rejects.append(Reject(self.name, at, f"bad navigation record{where}: {e}"))
                continue
            if eph is not None:
                self.records[eph.sat[0]] += 1
                yield eph

    def _convert_v4(self, rec: list[str]) -> Ephemeris | None:
        head = rec[0][1:].split()
        if len(head) < 3:
            raise ValueError(f"record line {rec[0].strip()!r} is not '> TYPE SV MESSAGE'")
        rtype, sv, msg = head[0], head[1], head[2]
        if rtype == "EPH":
            if msg not in _V4_LEGACY.get(sv[:1], ()):
                self.skipped[f"{sv[:1]} {msg} ephemerides (message type not used)"] += 1
                return None
            if len(rec) < 2:
                raise ValueError(f"{sv} {msg}: no data lines")
            try:
                return self._convert(rec[1:])
            except _OrbitLineError as e:
                raise _OrbitLineError(e.offset + 1, str(e)) from None
        if rtype == "ION" and sv[:1] == "G" and msg == "LNAV":
            # 4X,I4,5(1X,I2.2) transmission time, then alpha0-2 | alpha3 beta0-2 | beta3
            if len(rec) < 4:
                raise ValueError(f"ION {sv} LNAV: {len(rec) - 1} of 3 data lines")
            v = fields(rec[1], 23, 19, 3) + fields(rec[2], 4, 19, 4) + fields(rec[3], 4, 19, 1)
            self._ion_gps = (tuple(v[:4]), tuple(v[4:]))
            return None
        self.skipped[f"{rtype} {msg} records (not used)"] += 1
        return None

    def _convert(self, rec: list[str]) -> Ephemeris | None:
        first = rec[0]
        if self._v3:
            sat = sat_id(first[0:3])
            toc = parse_datetime(int(first[4:8]), int(first[9:11]), int(first[12:14]),
                                 int(first[15:17]), int(first[18:20]), float(first[21:23]))
            d = fields(first, 23, 19, 3, NAN)
            d += _orbit_fields(rec, 4)
        else:
            # JAXA's RINEX 2.12 QZSS records name the satellite in 3 columns ('J 1'), moving
            # every field one column right (RTKLIB reads them so); others have a 2-digit PRN.
            c = 1 if first[:1].isalpha() else 0
            sat = sat_id(first[0:3] if c else self.header.system + first[0:2].replace(" ", "0"))
            if c and sat[0] != self.header.system:
                raise ValueError(f"{sat} in a {self.header.system} navigation file")
            toc = parse_datetime(int(first[3 + c:5 + c]), int(first[6 + c:8 + c]),
                                 int(first[9 + c:11 + c]), int(first[12 + c:14 + c]),
                                 int(first[15 + c:17 + c]), float(first[17 + c:22 + c]))
            d = fields(first, 22 + c, 19, 3, NAN)
            d += _orbit_fields(rec, 3 + c)
        sys = sat[0]
        need = _ORBIT_LINES[sys]
        if len(rec) - 1 < need:
            raise ValueError(f"{sat}: truncated record, {len(rec) - 1} of {need} orbit lines")
        if sys in "SI":
            self.skipped[f"{sat[0]} records (no model type)"] += 1
            return None
        d += [NAN] * max(0, 31 - len(d))
        # Blank means 0 in RINEX nav, except an unknown accuracy and a blank Galileo BGD E5b/E1
        # (F/NAV does not carry it): those stay NaN, as the model has them.
        keep = () if sys == "R" else (23, 26) if sys == "E" else (23,)
        d = [0.0 if (math.isnan(v) and k not in keep) else v for k, v in enumerate(d)]
        return _glonass(sat, toc, d, self._v3) if sys == "R" else _kepler(sat, toc, d)

    def iono_utc(self, first_week: int | None = None) -> tuple[KlobucharParams | None,
                                                                KlobucharParams | None,
                                                                UtcParams | None]:
        """GPS and BeiDou Klobuchar parameters and GPS UTC parameters from the header."""
        h = self.header
        gps = bds = utc = None
        if "GPSA" in h.iono and "GPSB" in h.iono:
            gps = KlobucharParams(h.iono["GPSA"], h.iono["GPSB"], SOURCE)
        elif self._ion_gps is not None:
            gps = KlobucharParams(*self._ion_gps, SOURCE)
        if "BDSA" in h.iono and "BDSB" in h.iono:
            bds = KlobucharParams(h.iono["BDSA"], h.iono["BDSB"], SOURCE)
        if "GPUT" in h.time_corr:
            a0, a1, tot, wnt = h.time_corr["GPUT"]
            if wnt < 1024 and first_week is not None:  # old writers' 10-bit week
                wnt += 1024 * round((first_week - wnt) / 1024)
            ls = h.leap_seconds
            if ls is None:
                ls = leap_seconds(GPSTime(wnt, tot).to_datetime())
            lsf, wn_lsf, dn = h.leap_future if h.leap_future else (ls, wnt, 0)
            utc = UtcParams(a0, a1, float(tot), wnt, ls, wn_lsf, dn, lsf, SOURCE)
        return gps, bds, utc


def iter_rinex_nav(lines: Iterable[str], name: str = "<stream>") -> Iterator[Ephemeris]:
    """Ephemerides of a RINEX navigation text stream, one record at a time."""
    yield from RinexNavReader(lines, name)


def read_rinex_nav(path: str | os.PathLike, store: EphemerisStore | None = None) -> RinexNavFile:
    """Read a RINEX navigation file into ``store`` (a new one if None).

    OSError if unreadable (names the file); ValueError if it is not a RINEX navigation file."""
    name = str(path)
    reader = RinexNavReader(read_lines(path), name)
    store = EphemerisStore() if store is None else store
    dup = 0
    for eph in reader:
        if not store.add(eph):
            dup += 1
    week = store.latest_week()
    gps, bds, utc = reader.iono_utc(week)
    store.iono = gps or store.iono
    store.iono_bds = bds or store.iono_bds
    store.utc = utc or store.utc
    return RinexNavFile(name, reader.header, store, reader.records, dup, reader.skipped,
                        reader.rejects)
