"""GNSS time scales.

All times inside the package are GPS time (GPST). :class:`GPSTime` holds a full GPS week number
(no 10-bit rollover) and the time of week in seconds. Other systems' times are converted at the
decoder boundary:

* Galileo System Time: GST = GPST (week numbers differ by 1024, offset below nanoseconds ignored).
* BeiDou Time: BDT = GPST - 14 s, BDT week 0 = GPS week 1356.
* GLONASS time: UTC(SU) + 3 h, so GPST = GLONASST - 3 h + leap seconds.
* QZSS time = GPST.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass

SECONDS_IN_WEEK = 604800.0
GPS_EPOCH = _dt.datetime(1980, 1, 6)
BDT_WEEK_OFFSET = 1356
BDT_GPST_OFFSET_S = 14.0
GAL_WEEK_OFFSET = 1024

# (UTC date from which it applies, GPST - UTC in s). Source: IERS Bulletin C.
_LEAP_SECONDS = [
    (_dt.datetime(1981, 7, 1), 1), (_dt.datetime(1982, 7, 1), 2), (_dt.datetime(1983, 7, 1), 3),
    (_dt.datetime(1985, 7, 1), 4), (_dt.datetime(1988, 1, 1), 5), (_dt.datetime(1990, 1, 1), 6),
    (_dt.datetime(1991, 1, 1), 7), (_dt.datetime(1992, 7, 1), 8), (_dt.datetime(1993, 7, 1), 9),
    (_dt.datetime(1994, 7, 1), 10), (_dt.datetime(1996, 1, 1), 11), (_dt.datetime(1997, 7, 1), 12),
    (_dt.datetime(1999, 1, 1), 13), (_dt.datetime(2006, 1, 1), 14), (_dt.datetime(2009, 1, 1), 15),
    (_dt.datetime(2012, 7, 1), 16), (_dt.datetime(2015, 7, 1), 17), (_dt.datetime(2017, 1, 1), 18),
]


@dataclass(frozen=True, slots=True, order=True)
class GPSTime:
    """A GPS time: full week number and seconds of week [s, 0 <= tow < 604800]."""

    week: int
    tow: float

    def __post_init__(self) -> None:
        # Normalise so that equal instants compare equal whatever form they were built from.
        if not 0.0 <= self.tow < SECONDS_IN_WEEK:
            w, t = divmod(self.tow, SECONDS_IN_WEEK)
            object.__setattr__(self, "week", self.week + int(w))
            object.__setattr__(self, "tow", float(t))

    # --- conversions -------------------------------------------------------------------
    @property
    def seconds(self) -> float:
        """Seconds since the GPS epoch 1980-01-06 00:00:00 GPST."""
        return self.week * SECONDS_IN_WEEK + self.tow

    @classmethod
    def from_seconds(cls, s: float) -> "GPSTime":
        w, t = divmod(float(s), SECONDS_IN_WEEK)
        return cls(int(w), t)

    @classmethod
    def from_datetime(cls, d: _dt.datetime) -> "GPSTime":
        """From a naive datetime already in GPST (no leap-second change applied)."""
        if d.tzinfo is not None:
            d = d.astimezone(_dt.timezone.utc).replace(tzinfo=None)
        delta = d - GPS_EPOCH
        return cls.from_seconds(delta.days * 86400.0 + delta.seconds + delta.microseconds * 1e-6)

    def to_datetime(self) -> _dt.datetime:
        """Naive datetime in GPST (no leap seconds removed)."""
        whole = int(self.seconds // 1)
        frac = self.seconds - whole
        return GPS_EPOCH + _dt.timedelta(seconds=whole, microseconds=round(frac * 1e6))

    @classmethod
    def from_utc(cls, d: _dt.datetime) -> "GPSTime":
        return cls.from_datetime(d) + leap_seconds(d)

    def to_utc(self) -> _dt.datetime:
        approx = self.to_datetime()
        return (self - leap_seconds(approx)).to_datetime()

    def iso(self) -> str:
        """ISO 8601 string in GPST, millisecond resolution."""
        return self.to_datetime().isoformat(timespec="milliseconds")

    # --- arithmetic ----------------------------------------------------------------------
    def __add__(self, s: float) -> "GPSTime":
        return GPSTime(self.week, self.tow + float(s))

    def __sub__(self, other):
        """``t - u`` in seconds for two times; ``t - s`` shifts by ``s`` seconds."""
        if isinstance(other, GPSTime):
            return (self.week - other.week) * SECONDS_IN_WEEK + (self.tow - other.tow)
        return GPSTime(self.week, self.tow - float(other))

    def week_tow(self, decimals: int) -> tuple[int, float]:
        """(week, tow [s]) with the tow rounded to ``decimals`` places for printing; a tow that
        rounds up to 604800 is tow 0 of the next week (a solution time a few nanoseconds
        before the rollover prints as ``2010 0.000``, never ``2009 604800.000``; RTKLIB's
        outsol does the same)."""
        tow = round(self.tow, decimals)
        if tow >= SECONDS_IN_WEEK:
            return self.week + 1, 0.0
        return self.week, tow

    def __str__(self) -> str:
        week, tow = self.week_tow(3)
        return f"{self.iso()} GPST (week {week}, tow {tow:.3f})"


def leap_seconds(utc: _dt.datetime) -> int:
    """GPST - UTC [s] in force at a UTC (or GPST, to within the leap) date."""
    n = 0
    for date, ls in _LEAP_SECONDS:
        if utc >= date:
            n = ls
    return n


def resolve_tow(tow: float, near: GPSTime) -> GPSTime:
    """The GPS time with time-of-week ``tow`` [s] closest to ``near`` (week ambiguity of MSM)."""
    t = GPSTime(near.week, tow)
    dt = t - near
    if dt > SECONDS_IN_WEEK / 2:
        t = t - SECONDS_IN_WEEK
    elif dt < -SECONDS_IN_WEEK / 2:
        t = t + SECONDS_IN_WEEK
    return t


# A system clock before this is broken (a board without a real-time clock boots in 1970):
# take this date instead.
_CLOCK_FLOOR = _dt.datetime(2024, 1, 1)


def current_week() -> int:
    """The GPS week of the system clock (never before :data:`_CLOCK_FLOOR`'s)."""
    now = _dt.datetime.now(_dt.timezone.utc).replace(tzinfo=None)
    return GPSTime.from_datetime(max(now, _CLOCK_FLOOR)).week


def resolve_week(week_mod: int, modulus: int, near: GPSTime | None, offset: int = 0,
                 now_week: int | None = None) -> int:
    """Full GPS week from a truncated broadcast week (10-bit GPS, 12-bit Galileo, 13-bit BDS).

    ``offset`` converts the system's week to the GPS week (Galileo 1024, BeiDou 1356). With a
    reference time ``near``, the week closest to it. Without one, the latest week not after
    ``now_week`` + 1 (default: the system clock's week, :func:`current_week`), as RTKLIB's
    ``adjgpsweek`` does: a log was recorded in the past, so a 2009 log read in 2026 is dated
    2009, not one 10-bit rollover later in 2029 (the week nearest to a fixed epoch would
    be); the one week of slack covers a week number of transmission that names the next week.
    """
    w = week_mod + offset
    if near is None:
        latest = (current_week() if now_week is None else now_week) + 1
        return w + ((latest - w) // modulus) * modulus
    ref = near.week
    while w + modulus / 2 <= ref:
        w += modulus
    while w - modulus / 2 > ref:
        w -= modulus
    return w


def bdt_to_gpst(bdt_week: int, bdt_tow: float) -> GPSTime:
    return GPSTime(bdt_week + BDT_WEEK_OFFSET, bdt_tow + BDT_GPST_OFFSET_S)


def glonass_tod_to_gpst(day_of_week: int | None, tod_s: float, near: GPSTime) -> GPSTime:
    """GLONASS time of day [s, Moscow time] (and optional day of week, 0 = Sunday, 7 = unknown)
    to the GPST instant closest to ``near``."""
    ls = leap_seconds(near.to_datetime())
    if day_of_week is not None and 0 <= day_of_week < 7:
        tow = day_of_week * 86400.0 + tod_s - 10800.0 + ls
        return resolve_tow(tow % SECONDS_IN_WEEK, near)
    # Day unknown: pick the day that puts the time nearest the reference.
    near_tod_glo = (near.tow - ls + 10800.0) % 86400.0
    d = tod_s - near_tod_glo
    if d > 43200:
        d -= 86400
    elif d < -43200:
        d += 86400
    return near + d


# the calendar forms of a GPST instant the command line takes (--time-hint, --start, --end)
DATETIME_FORMATS = ("%Y/%m/%d %H:%M:%S.%f", "%Y/%m/%d %H:%M:%S", "%Y-%m-%dT%H:%M:%S.%f",
                    "%Y-%m-%dT%H:%M:%S", "%Y-%m-%d %H:%M:%S.%f", "%Y-%m-%d %H:%M:%S",
                    "%Y/%m/%d", "%Y-%m-%d")


def parse_datetime(text: str) -> GPSTime | None:
    """A calendar date and time (GPST) in one of :data:`DATETIME_FORMATS`, else None."""
    for fmt in DATETIME_FORMATS:
        try:
            return GPSTime.from_datetime(_dt.datetime.strptime(text.strip(), fmt))
        except ValueError:
            continue
    return None


def parse_time_hint(text: str) -> GPSTime:
    """``YYYY-MM-DD`` or ``YYYY/MM/DD[ HH:MM:SS]`` (GPST) to a GPSTime; ValueError names the input."""
    t = parse_datetime(text)
    if t is not None:
        return t
    raise ValueError(f"time hint {text!r} is not a date YYYY-MM-DD (optionally with HH:MM:SS)")
