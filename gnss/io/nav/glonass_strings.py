"""GLONASS L1/L2 C/A navigation strings 1-5 -> ephemeris (GLONASS ICD 5.1, 4.4 and 4.7).

u-blox RXM-SFRBX gives one 85-bit string left-aligned in dwrds 0-2 (bit 85, the idle bit, first;
the 8 Hamming check bits last) and in dwrd 3 the receiver's superframe (high 16 bits) and frame
(low 16 bits) numbers, which tell strings of one frame from the next. Field offsets below are
0-based from string bit 85.

Dating: tb/tk are Moscow time of day. With string 5's four-year number N4 and string 4's day
number NT the date is exact; otherwise the day nearest the reference time is taken.
"""

from __future__ import annotations

import datetime as _dt

from gnss.io.nav.bits import Bits, glonass_string_ok
from gnss.io.nav.common import bump
from gnss.models.ephemeris import GlonassEphemeris
from gnss.time import GPSTime, glonass_tod_to_gpst

_P2 = [2.0 ** -k for k in range(45)]


def glonass_date_gpst(n4: int, nt: int, tod_s: float) -> GPSTime:
    """GPST of Moscow time of day ``tod_s`` [s] on day ``nt`` (1..1461) of four-year interval
    ``n4`` (1 = 1996-1999); intervals start on 1 January of a leap year."""
    moscow = _dt.datetime(1996 + 4 * (n4 - 1), 1, 1) + _dt.timedelta(days=nt - 1, seconds=tod_s)
    return GPSTime.from_utc(moscow - _dt.timedelta(hours=3))


def glonass_toe(n4: int | None, nt: int, tb: int, near: GPSTime | None) -> GPSTime | None:
    """GPST of tb [15 min] on day ``nt`` of four-year interval ``n4``, or None if undatable.

    A broadcast N4 that puts the date more than two days from ``near`` is not trusted (real
    streams carry a wrong N4 for single satellites); the interval is then taken from ``near``.
    Without N4/NT the day nearest ``near`` is used.
    """
    tod = tb * 900.0
    if not 1 <= nt <= 1461:
        return glonass_tod_to_gpst(None, tod, near) if near is not None else None
    if n4 and (near is None or abs(glonass_date_gpst(n4, nt, tod) - near) < 2 * 86400.0):
        return glonass_date_gpst(n4, nt, tod)
    if near is None:
        return None
    n4_near = (near.to_datetime().year - 1996) // 4 + 1
    cands = [glonass_date_gpst(n, nt, tod) for n in (n4_near - 1, n4_near, n4_near + 1) if n >= 1]
    best = min(cands, key=lambda t: abs(t - near))
    # NT is only trusted if it agrees with the hint; otherwise use the time of day alone
    return best if abs(best - near) < 2 * 86400.0 else glonass_tod_to_gpst(None, tod, near)


class GlonassDecoder:
    """Per-satellite frame assembly. Counts in ``stats``: ``glonass_hamming_fail``,
    ``glonass_bad_string_number``, ``glonass_page_not_used`` (almanac strings 6-15),
    ``glonass_waiting_date`` (strings 1-4 complete but no N4 and no reference time yet: held
    until string 5 or another system's time arrives),
    ``glonass_slot_mismatch``, ``glonass_ephemeris``."""

    def __init__(self, stats: dict[str, int]) -> None:
        self.stats = stats
        self._frames: dict[int, tuple[int, dict[int, Bits]]] = {}
        self._emitted: dict[str, tuple[int, float]] = {}
        self._n4: int | None = None
        self._waiting: dict[str, int] = {}     # sat -> freq_id of frames held for a date

    def held_satellites(self) -> list[str]:
        """Satellites with strings held but no ephemeris emitted yet."""
        return [f"R{slot:02d}" for slot, (_fid, strings) in self._frames.items()
                if strings and f"R{slot:02d}" not in self._emitted]

    def feed(self, slot: int, freq_id: int, words: list[int],
             ref: GPSTime | None) -> list:
        if len(words) < 4:
            bump(self.stats, "glonass_short_string")
            return []
        b = Bits.from_words(words[:3], 32)
        string = Bits(b.u(0, 85), 85)
        if not glonass_string_ok(string.value):
            bump(self.stats, "glonass_hamming_fail")
            return []
        m = string.u(1, 4)
        if not 1 <= m <= 15:
            bump(self.stats, "glonass_bad_string_number")
            return []
        out: list = []
        if m == 5:
            n4 = string.u(49, 5)
            if n4:
                self._n4 = n4
        if self._waiting and (self._n4 or ref is not None):
            out = self.retry(ref)
        if m > 5:
            bump(self.stats, "glonass_page_not_used")
            return out
        frame_id = int(words[3])
        fid, strings = self._frames.get(slot, (None, {}))
        if fid != frame_id:
            strings = {}
            self._frames[slot] = (frame_id, strings)
        strings[m] = string
        if m > 4 or not all(i in strings for i in (1, 2, 3, 4)):
            return out
        eph = self._build(slot, freq_id, strings, ref)
        return out + ([eph] if eph is not None else [])

    def retry(self, ref: GPSTime | None) -> list:
        """Build the held complete frames now that a date (N4 or ``ref``) may be known."""
        out = []
        for slot, (fid, strings) in list(self._frames.items()):
            if all(i in strings for i in (1, 2, 3, 4)):
                sat = f"R{(strings[4].u(70, 5) or slot):02d}"
                if sat in self._waiting:
                    eph = self._build(slot, self._waiting.pop(sat), strings, ref)
                    if eph is not None:
                        out.append(eph)
        return out

    def _build(self, slot: int, freq_id: int, s: dict[int, Bits],
               ref: GPSTime | None) -> GlonassEphemeris | None:
        s1, s2, s3, s4 = s[1], s[2], s[3], s[4]
        n = s4.u(70, 5)
        if 1 <= slot <= 32 and n and n != slot:
            bump(self.stats, "glonass_slot_mismatch")
            return None
        slot = n or slot
        tb = s2.u(9, 7)
        toe = glonass_toe(self._n4, s4.u(59, 11), tb, ref)
        if toe is None:
            bump(self.stats, "glonass_waiting_date")
            self._waiting[f"R{slot:02d}"] = freq_id
            return None
        sat = f"R{slot:02d}"
        self._waiting.pop(sat, None)
        if self._emitted.get(sat) == (tb, toe.seconds):
            return None
        tk = s1.u(9, 5) * 3600.0 + s1.u(14, 6) * 60.0 + s1.u(20, 1) * 30.0
        tof = glonass_tod_to_gpst(None, tk, toe)
        km = 1e3
        eph = GlonassEphemeris(
            sat=sat, iode=tb, fcn=freq_id - 7, toe=toe, tof=tof,
            pos=(s1.sm(50, 27) * _P2[11] * km, s2.sm(50, 27) * _P2[11] * km,
                 s3.sm(50, 27) * _P2[11] * km),
            vel=(s1.sm(21, 24) * _P2[20] * km, s2.sm(21, 24) * _P2[20] * km,
                 s3.sm(21, 24) * _P2[20] * km),
            acc=(s1.sm(45, 5) * _P2[30] * km, s2.sm(45, 5) * _P2[30] * km,
                 s3.sm(45, 5) * _P2[30] * km),
            taun=s4.sm(5, 22) * _P2[30], gamn=s3.sm(6, 11) * _P2[40],
            dtaun=s4.sm(27, 5) * _P2[30],
            # Bn's high bit flags the satellite unhealthy; ln (string 3) flags unusable data
            health=(s2.u(5, 1)) | (s3.u(20, 1) << 1),
            age_d=s4.u(32, 5), source="UBX SFRBX",
        )
        self._emitted[sat] = (tb, toe.seconds)
        bump(self.stats, "glonass_ephemeris")
        return eph
