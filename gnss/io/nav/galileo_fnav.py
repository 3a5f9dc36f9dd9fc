"""Galileo F/NAV (E5a-I) pages -> ephemeris (Galileo OS SIS ICD 4.2, 5.1).

u-blox RXM-SFRBX delivers one 244-bit page left-aligned in 8 dwrds: page type (6 bits), 208
data bits, CRC-24Q (over the 214 bits before it), 6 tail bits. Field offsets below count from the
page-type bit. The F/NAV clock is referenced to the E1/E5a ionosphere-free combination, so the
ephemeris is kept apart from the I/NAV one of the same IODnav (``data_source`` 258).
"""

from __future__ import annotations

import math

from gnss.io.crc import crc24q
from gnss.io.nav.bits import SC2RAD, Bits
from gnss.io.nav.common import bump, galileo_sisa_m
from gnss.models.ephemeris import KeplerEphemeris
from gnss.time import GPSTime, resolve_tow, resolve_week

_P2 = [2.0 ** -k for k in range(70)]
DATA_SOURCE_FNAV = 258      # RINEX: F/NAV E5a-I (2) + af/toc/SISA for E5a,E1 (256)


class FnavDecoder:
    """Per-satellite assembly of page types 1-4. Counts in ``stats``: ``galileo_fnav_crc_fail``,
    ``galileo_fnav_page_not_used`` (types 5, 6 almanac and 63 dummy),
    ``galileo_fnav_svid_mismatch``, ``galileo_fnav_ephemeris``."""

    def __init__(self, stats: dict[str, int]) -> None:
        self.stats = stats
        self._pages: dict[str, dict[int, Bits]] = {}
        self._emitted: dict[str, tuple[int, float]] = {}
        self.last_time: GPSTime | None = None

    def held_satellites(self) -> list[str]:
        """Satellites with pages held but no ephemeris emitted yet."""
        return [s for s, parts in self._pages.items() if parts and s not in self._emitted]

    def feed(self, prn: int, words: list[int], near: GPSTime | None) -> list:
        if len(words) < 8:
            bump(self.stats, "galileo_fnav_short_page")
            return []
        b = Bits.from_words(words[:8], 32)
        # 2 zero bits in front make 216 bits = 27 bytes; leading zeros do not change a CRC.
        if crc24q(Bits(b.u(0, 214), 214).to_bytes(pad_front=2)) != b.u(214, 24):
            bump(self.stats, "galileo_fnav_crc_fail")
            return []
        ptype = b.u(0, 6)
        if not 1 <= ptype <= 4:
            bump(self.stats, "galileo_fnav_page_not_used")
            return []
        sat = f"E{prn:02d}"
        if ptype == 1:
            wn = resolve_week(b.u(155, 12), 4096, near or self.last_time, offset=1024)
            self.last_time = GPSTime(wn, float(b.u(167, 20)))
        self._pages.setdefault(sat, {})[ptype] = b
        eph = self._try_ephemeris(sat, prn, near)
        return [eph] if eph is not None else []

    def _try_ephemeris(self, sat: str, prn: int, near: GPSTime | None) -> KeplerEphemeris | None:
        pg = self._pages[sat]
        if not all(i in pg for i in (1, 2, 3, 4)):
            return None
        p1, p2, p3, p4 = (pg[i] for i in (1, 2, 3, 4))
        iods = {p1.u(12, 10), p2.u(6, 10), p3.u(6, 10), p4.u(6, 10)}
        if len(iods) != 1:
            return None        # a new issue is arriving page by page: wait for the rest
        iod = iods.pop()
        if p1.u(6, 6) != prn:
            bump(self.stats, "galileo_fnav_svid_mismatch")
            return None
        toe_s = p3.u(160, 14) * 60.0
        if self._emitted.get(sat) == (iod, toe_s):
            return None
        week = resolve_week(p1.u(155, 12), 4096, near or self.last_time, offset=1024)
        toe = resolve_tow(toe_s, GPSTime(week, float(p1.u(167, 20))))
        toc = resolve_tow(p1.u(22, 14) * 60.0, toe)
        p = _P2
        eph = KeplerEphemeris(
            sat=sat, iode=iod, iodc=iod, toe=toe, toc=toc, toe_sys=toe_s,
            sqrt_a=p2.u(104, 32) * p[19], e=p2.u(72, 32) * p[33],
            i0=p3.s(16, 32) * p[31] * SC2RAD, omega0=p2.s(136, 32) * p[31] * SC2RAD,
            omega=p3.s(48, 32) * p[31] * SC2RAD, m0=p2.s(16, 32) * p[31] * SC2RAD,
            delta_n=p3.s(80, 16) * p[43] * SC2RAD, idot=p2.s(168, 14) * p[43] * SC2RAD,
            omega_dot=p2.s(48, 24) * p[43] * SC2RAD,
            cuc=p3.s(96, 16) * p[29], cus=p3.s(112, 16) * p[29],
            crc=p3.s(128, 16) * p[5], crs=p3.s(144, 16) * p[5],
            cic=p4.s(16, 16) * p[29], cis=p4.s(32, 16) * p[29],
            af0=p1.s(36, 31) * p[34], af1=p1.s(67, 21) * p[46], af2=p1.s(88, 6) * p[59],
            tgd=p1.s(143, 10) * p[32], tgd2=math.nan,
            # RINEX health bits: 3 = E5a DVS, 4-5 = E5a HS
            health=(p1.u(187, 1) << 3) | (p1.u(153, 2) << 4),
            ura_m=galileo_sisa_m(p1.u(94, 8)), source="UBX SFRBX F/NAV",
            data_source=DATA_SOURCE_FNAV,
        )
        self._emitted[sat] = (iod, toe_s)
        bump(self.stats, "galileo_fnav_ephemeris")
        return eph
