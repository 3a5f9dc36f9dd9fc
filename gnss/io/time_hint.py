"""A time hint (the date that dates RTCM MSM observations, which carry no week) checked against
the dates the log carries itself: RTCM 1013 system parameters (exact), else the broadcast
ephemerides' reference times (Galileo and BeiDou weeks are absolute; GPS/QZSS weeks are
resolved near the hint). A hint more than HINT_TOLERANCE_S away from them would date the
observations in another week: 1134 STR24 epochs read as 3401 under a hint of 2001-01-01, and
2018-07-01 dated them all two weeks early."""

from __future__ import annotations

import statistics

from gnss.time import GPSTime

# MSM times of week resolve to the week nearest the hint: right while the hint is within half a
# week of the data; 3 days leaves room for a date hint (midnight) and a day-long log.
HINT_TOLERANCE_S = 3 * 86400.0


def log_date(nav, first_1013: GPSTime | None) -> tuple[GPSTime, str] | None:
    """(a GPST inside the log, what says so) from the log's own data, or None."""
    if first_1013 is not None:
        return first_1013, "its RTCM 1013 system parameters"
    for systems, what in (("EC", "its Galileo/BeiDou ephemerides"), ("GJ", "its GPS/QZSS ephemerides")):
        toes = [e.toe.seconds for e in nav.all() if e.sat[0] in systems and hasattr(e, "toe_sys")]
        if toes:
            return GPSTime.from_seconds(statistics.median(toes)), what
    return None


def hint_conflict(hint: GPSTime, nav, first_1013: GPSTime | None) -> tuple[GPSTime, str] | None:
    """(the log's own date, its source) when ``hint`` disagrees with it by more than
    HINT_TOLERANCE_S, else None (also when the log carries no date of its own)."""
    own = log_date(nav, first_1013)
    if own is None or abs(own[0] - hint) <= HINT_TOLERANCE_S:
        return None
    return own


def conflict_message(subject: str, hint: GPSTime, own: GPSTime, what: str,
                     kind: str = "log") -> str:
    """The error for a time hint given by the user that ``subject`` (a log, or a stream:
    ``kind``) contradicts: its own date ``own`` (from ``what``, see :func:`log_date`) and
    the hint to give instead."""
    days = (own - hint) / 86400.0
    day = lambda t: t.to_datetime().strftime("%Y-%m-%d")  # noqa: E731
    return (f"{subject}: the time hint {day(hint)} contradicts the {kind}: {what} date it "
            f"{own.iso()} GPST ({days:+.1f} days); give the hint {day(own)} or none (the "
            f"{kind} dates itself)")
