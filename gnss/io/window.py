"""Which epochs of a log to process: a time window and an interval (RTKLIB rnx2rtkp's
``-ts``, ``-te`` and ``-ti``), so that a user solves the flight and not the hour on the ground
before it, or a 1 Hz log at 30 s, without cutting the log first.

Times are GPST. The interval keeps epochs whose GPS time of week is a multiple of it, within
:data:`TOLERANCE_S` (as RTKLIB's ``screent``): the same instants in every log, whatever its
first epoch. A loss-of-lock flag of a left-out epoch is carried to the signal's next kept
epoch: the slip tests compare kept epochs only, and a receiver's LLI is often the only word
of a slip (RINEX without lock times, single frequency; RTKLIB's ``-ti`` drops it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from gnss.obs import LLI_SLIP, Epoch, SatObs
from gnss.time import SECONDS_IN_WEEK, GPSTime, parse_datetime

TOLERANCE_S = 0.005   # receiver clock steering keeps epoch tags this close to the second
FORMS = ("YYYY/MM/DD HH:MM:SS[.S]", "YYYY-MM-DDTHH:MM:SS[.S]", "YYYY/MM/DD (midnight)",
         "WEEK:TOW (GPS week, seconds of week)")


def parse_gpst(text: str, what: str = "time") -> GPSTime:
    """A GPST instant from ``text`` in one of :data:`FORMS`; ValueError naming ``what`` and the
    forms otherwise."""
    week, sep, tow = text.strip().partition(":")
    if sep and week.isdigit() and ":" not in tow:
        try:
            t = float(tow)
        except ValueError:
            t = math.nan
        if 0.0 <= t < SECONDS_IN_WEEK:
            return GPSTime(int(week), t)
        raise ValueError(f"{what} {text!r}: WEEK:TOW needs a week >= 0 and 0 <= TOW < 604800")
    t = parse_datetime(text)
    if t is not None:
        return t
    raise ValueError(f"{what} {text!r}: not a GPST time; use {', '.join(FORMS)}")


@dataclass(frozen=True)
class TimeWindow:
    """Epochs from ``start`` to ``end`` (GPST, both included; None: open) at multiples of
    ``interval_s`` seconds of GPS time (None: every epoch)."""

    start: GPSTime | None = None
    end: GPSTime | None = None
    interval_s: float | None = None

    def __post_init__(self) -> None:
        if self.interval_s is not None and not (math.isfinite(self.interval_s)
                                                and self.interval_s > 0):
            raise ValueError(f"interval {self.interval_s!r} s: must be > 0")
        if self.start is not None and self.end is not None and self.end < self.start:
            raise ValueError(f"end {self.end.iso()} is before start {self.start.iso()} (GPST)")

    @property
    def everything(self) -> bool:
        return self.start is None and self.end is None and self.interval_s is None

    def keeps(self, t: GPSTime) -> bool:
        if self.start is not None and t - self.start < -TOLERANCE_S:
            return False
        if self.end is not None and t - self.end > TOLERANCE_S:
            return False
        if self.interval_s is not None:
            r = math.fmod(t.tow + TOLERANCE_S, self.interval_s)
            return r <= 2 * TOLERANCE_S
        return True

    def apply(self, epochs: list[Epoch]) -> list[Epoch]:
        return self.select(epochs)[0]

    def select(self, epochs: list[Epoch]) -> tuple[list[Epoch], int]:
        """(the kept epochs, in order; how many loss-of-lock flags of left-out epochs after
        the first kept one were carried to their signal's next kept epoch). Kept epochs that
        get a flag are copies; ``epochs`` are left as they are."""
        if self.everything:
            return epochs, 0
        out: list[Epoch] = []
        pending: set[tuple[str, str]] = set()
        carried = 0
        for e in epochs:
            if self.keeps(e.time):
                if pending:
                    e, n = _with_slips(e, pending)
                    carried += n
                out.append(e)
            elif out:
                pending.update((sat, sig.code) for sat, sig in e.iter_signals()
                               if sig.lli & LLI_SLIP)
        return out, carried

    def describe(self) -> str:
        """The window as the .pos header gives it."""
        parts = []
        if self.start is not None or self.end is not None:
            parts.append(f"{_ymd(self.start) if self.start else 'the start'} .. "
                         f"{_ymd(self.end) if self.end else 'the end'} GPST")
        if self.interval_s is not None:
            parts.append(f"every {self.interval_s:g} s")
        return ", ".join(parts)


def _with_slips(e: Epoch, pending: set[tuple[str, str]]) -> tuple[Epoch, int]:
    """``e`` with LLI_SLIP set on its signals in ``pending`` (taken out of it), and how many."""
    hit = [k for k in pending if e.signal(*k) is not None]
    if not hit:
        return e, 0
    sats = dict(e.sats)
    for sat, code in hit:
        so = sats[sat]
        if so is e.sats[sat]:
            so = sats[sat] = SatObs(so.sat, dict(so.signals), so.glo_fcn)
        sig = so.signals[code]
        so.signals[code] = replace(sig, lli=sig.lli | LLI_SLIP)
        pending.discard((sat, code))
    return replace(e, sats=sats), len(hit)


def _ymd(t: GPSTime) -> str:
    return t.to_datetime().strftime("%Y/%m/%d %H:%M:%S.%f")[:-5]
