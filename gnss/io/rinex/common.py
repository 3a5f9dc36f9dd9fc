"""Shared pieces of the RINEX readers and writers: file opening, sniffing, number fields, times.

RINEX is a fixed-column text format; every helper here works on column slices, because fields may
touch each other (``-1.2D-09-3.4D-12``) and whitespace splitting would merge them.
"""

from __future__ import annotations

import datetime as _dt
import os
import re
from dataclasses import dataclass
from pathlib import Path

from gnss.time import BDT_GPST_OFFSET_S, GPS_EPOCH as _GPS_EPOCH, GPSTime, leap_seconds


@dataclass(frozen=True, slots=True)
class Reject:
    """One skipped or malformed piece of a RINEX file: where (file, 1-based line) and why."""

    file: str
    line: int
    reason: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.reason}"


def read_lines(path: str | os.PathLike) -> list[str]:
    """All lines of a text file (newlines stripped). OSError names the file; bytes that are not
    ASCII are mapped through latin-1 so binary garbage is rejected by the parser, not the codec."""
    p = Path(path)
    if p.is_dir():
        raise IsADirectoryError(f"{p}: is a directory, not a RINEX file")
    try:
        with open(p, "r", encoding="latin-1", newline=None) as f:
            return f.read().splitlines()
    except OSError as e:
        raise OSError(f"{p}: cannot read RINEX file: {e.strerror or e}") from e


@dataclass(frozen=True, slots=True)
class RinexKind:
    """What the first header line says: version (2.11, 3.04 ...), type letter ('O', 'N', 'G' ...)
    and satellite system letter (' ' / 'M' mixed, 'G', 'R' ...)."""

    version: float
    file_type: str
    system: str


def sniff_line(first: str) -> RinexKind | None:
    """Parse a ``RINEX VERSION / TYPE`` line; None if the line is not one."""
    if "RINEX VERSION / TYPE" not in first[60:80]:
        return None
    try:
        version = float(first[0:9])
    except ValueError:
        return None
    ftype = first[20:21].upper()
    system = first[40:41].upper() or " "
    if not ftype.strip():
        return None
    return RinexKind(version, ftype, system)


def not_rinex(name: str, first: str) -> ValueError:
    """The error for a file whose first line is not a RINEX VERSION / TYPE line."""
    if "CRINEX VERS" in first[60:80]:
        why = "Hatanaka-compressed (CRINEX): decompress it with crx2rnx first"
    elif first.startswith("\x1f\x8b") or first.startswith("\x1f\x9d"):
        why = "gzip/compress-compressed: decompress it first"
    else:
        why = "line 1 has no 'RINEX VERSION / TYPE'"
    return ValueError(f"{name}: not a RINEX file ({why})")


# Blank lines before the first header line: RTKLIB reads such files (its header parser passes
# over lines without a label), so a file an editor or a transfer left them in is read too;
# the readers count them as a reject ("skipped"). Bounded so that sniffing binary data that
# happens to start with newlines stays cheap.
MAX_LEADING_BLANK_LINES = 100


def leading_blank_reject(name: str, blanks: int) -> Reject:
    """The reject that reports ``blanks`` blank lines skipped before the header."""
    return Reject(name, 1, f"{blanks} blank line{'s' if blanks != 1 else ''} before the "
                           "RINEX VERSION / TYPE line skipped")


def sniff(path: str | os.PathLike) -> RinexKind | None:
    """The RINEX kind of a file from its first line that is not blank (up to
    :data:`MAX_LEADING_BLANK_LINES` blank lines before it), or None (not RINEX, unreadable,
    a folder)."""
    try:
        with open(path, "r", encoding="latin-1") as f:
            for _ in range(MAX_LEADING_BLANK_LINES + 1):
                first = f.readline(200)
                if first.strip() or not first:
                    break
    except OSError:
        return None
    return sniff_line(first.rstrip("\r\n"))


def is_rinex(path: str | os.PathLike) -> bool:
    """True if ``path`` is a RINEX file (observation, navigation or other) by its first line."""
    return sniff(path) is not None


def label(line: str) -> str:
    """The header label (columns 61-80)."""
    return line[60:80].strip()


def fnum(text: str, blank: float = 0.0) -> float:
    """A FORTRAN number field: D/d exponents allowed, blank means ``blank`` (0 by the RINEX nav
    convention). ValueError if not a number."""
    s = text.strip()
    if not s:
        return blank
    try:
        return float(s.replace("D", "E").replace("d", "e"))
    except ValueError:
        # FORTRAN's Ew.d drops the exponent letter when the exponent needs three digits:
        # 0.499063314480-269 is 0.499063314480D-269 (IGS brdc3050.12n, in spare fields).
        m = _LETTERLESS.fullmatch(s)
        if m is None:
            raise
        return float(f"{m[1]}e{m[2]}")


_LETTERLESS = re.compile(r"([+-]?\d*\.\d+)([+-]\d{3})")


_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[DEde][+-]?\d+)?")


def numbers(text: str) -> list[float]:
    """All numbers of a free-layout field group (writers disagree on some header columns)."""
    return [float(m.replace("D", "E").replace("d", "e")) for m in _NUMBER.findall(text)]


# An observation field (F14.3): a plain decimal. float() alone would also take "nan", "inf",
# "1_000" and exponents, none of which a RINEX writer produces: such a field is damage.
_OBS_VALUE = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)")
DIGITS = "0123456789"  # str.isdigit() also accepts superscripts such as '²' (latin-1 0xB2)


def obs_value(text: str) -> float:
    """The number of an observation field (blank-stripped); ValueError if it is not one."""
    s = text.strip()
    if not _OBS_VALUE.fullmatch(s):
        raise ValueError(f"bad number {s!r}")
    return float(s)


def flag_digit(ch: str) -> int | None:
    """A one-column flag (LLI, signal strength, epoch flag): its value, 0 when blank, None when
    the column holds anything but an ASCII digit (damage)."""
    if not ch.strip():
        return 0
    return DIGITS.index(ch) if len(ch) == 1 and ch in DIGITS else None


def fint(text: str, default: int = 0) -> int:
    s = text.strip()
    return default if not s else int(float(s.replace("D", "E")))


def fields(line: str, start: int, width: int, n: int, blank: float = 0.0) -> list[float]:
    """``n`` number fields of ``width`` columns from ``start``; blank or missing ones are
    ``blank``."""
    return [fnum(line[start + i * width:start + (i + 1) * width], blank) for i in range(n)]


def parse_datetime(year: int, month: int, day: int, hour: int, minute: int,
                   sec: float) -> _dt.datetime:
    """A naive datetime; ValueError on impossible dates. Two-digit years: 80-99 -> 19xx."""
    if year < 100:
        year += 1900 if year >= 80 else 2000
    whole = int(sec // 1)
    micro = round((sec - whole) * 1e6)
    return _dt.datetime(year, month, day, hour, minute) + _dt.timedelta(seconds=whole,
                                                                         microseconds=micro)


def to_gpst(d: _dt.datetime, time_system: str) -> GPSTime:
    """A RINEX calendar time in ``time_system`` (GPS, GAL, QZS, IRN, BDT, GLO = UTC) to GPST."""
    ts = time_system.upper()
    # Week and tow straight from the calendar: going through seconds since 1980 (GPSTime's
    # from_datetime) would cost ~1e-7 s of float resolution and break exact round trips.
    delta = d - _GPS_EPOCH
    t = GPSTime(delta.days // 7, (delta.days % 7) * 86400.0 + delta.seconds
                + delta.microseconds * 1e-6)
    if ts in ("GLO", "UTC"):
        return t + leap_seconds(d)
    if ts == "BDT":
        return t + BDT_GPST_OFFSET_S
    return t


def from_gpst(t: GPSTime, time_system: str) -> _dt.datetime:
    """Inverse of :func:`to_gpst` (naive datetime in ``time_system``)."""
    ts = time_system.upper()
    if ts in ("GLO", "UTC"):
        return t.to_utc()
    if ts == "BDT":
        return (t - BDT_GPST_OFFSET_S).to_datetime()
    return t.to_datetime()


def header_line(content: str, lab: str) -> str:
    """A header line: content in columns 1-60, label in 61-80."""
    if len(content) > 60:
        raise ValueError(f"RINEX header content too long for {lab!r}: {content!r}")
    return f"{content:<60}{lab:<20}".rstrip() + "\n"


def sat_id(text: str, default_system: str = "G") -> str:
    """A RINEX satellite field ('G05', 'G 5', ' 5', 'R12') to the model's name 'G05'.
    ValueError if it is not a satellite."""
    t = text.rstrip()
    if len(t) < 2:
        raise ValueError(f"bad satellite id {text!r}")
    sys = t[0] if t[0] != " " else default_system
    num = t[1:].strip()
    prn = int(num) if num and all(c in DIGITS for c in num) else -1
    if sys not in "GREJCSI" or not 0 < prn < 100:
        raise ValueError(f"bad satellite id {text!r}")
    return f"{sys}{prn:02d}"
