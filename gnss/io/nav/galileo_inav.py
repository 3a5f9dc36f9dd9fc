"""Galileo I/NAV (E1-B and E5b-I) nominal page pairs -> ephemeris (Galileo OS SIS ICD 4.3, 5.1).

u-blox RXM-SFRBX delivers one page pair in 8 dwrds: dwrds 0-3 carry the 120-bit even part
(even/odd, page type, 112 data bits, 6 tail bits, then 8 pad bits), dwrds 4-7 the odd part
(even/odd, page type, 16 data bits, reserved/OSNMA 40, SAR 22, spare 2, CRC 24, reserved 8,
tail 6, pad 8). The CRC-24Q covers the 114 even bits and the first 82 odd bits (196 bits).
"""

from __future__ import annotations

from gnss.io.crc import crc24q
from gnss.io.nav.bits import SC2RAD, Bits
from gnss.io.nav.common import bump, galileo_sisa_m
from gnss.models.ephemeris import KeplerEphemeris
from gnss.time import GPSTime, resolve_tow, resolve_week

_P2 = [2.0 ** -k for k in range(70)]
# RINEX 3 Galileo data-source bits: I/NAV E1-B = 1, I/NAV E5b-I = 4, "af/toc/SISA for E5b,E1" = 512
SOURCE_E1B, SOURCE_E5B, SOURCE_INAV_CLOCK = 1, 4, 512


def inav_page_word(words: list[int], stats: dict[str, int]) -> Bits | None:
    """The 128-bit data word of one I/NAV page pair, or None (reason counted in ``stats``)."""
    if len(words) < 8:
        bump(stats, "galileo_short_page")
        return None
    b = Bits.from_words(words[:8], 32)
    even_odd_1, page_1, even_odd_2, page_2 = b.u(0, 1), b.u(1, 1), b.u(128, 1), b.u(129, 1)
    if even_odd_1 != 0 or even_odd_2 != 1:
        bump(stats, "galileo_even_odd_error")
        return None
    if page_1 or page_2:
        bump(stats, "galileo_alert_page")
        return None
    crc_in = Bits(b.u(0, 114), 114) + Bits(b.u(128, 82), 82)
    # 4 zero bits in front make 200 bits = 25 bytes; leading zeros do not change a CRC.
    if crc24q(crc_in.to_bytes(pad_front=4)) != b.u(128 + 82, 24):
        bump(stats, "galileo_crc_fail")
        return None
    return Bits(b.u(2, 112), 112) + Bits(b.u(130, 16), 16)


class InavDecoder:
    """Per-satellite assembly of word types 1-5 into a :class:`KeplerEphemeris`.

    Words 1-4 must carry the same IODnav; word 5 (BGD, health, GST week/TOW) is taken from the
    newest copy. One ephemeris is emitted per new (IODnav, toe). Counts in ``stats``:
    ``galileo_crc_fail``, ``galileo_alert_page``, ``galileo_page_not_used`` (word types 0, 6-10,
    16-20, 63 carry almanac/UTC/dummy data we do not need), ``galileo_svid_mismatch``,
    ``galileo_ephemeris``.
    """

    def __init__(self, stats: dict[str, int]) -> None:
        self.stats = stats
        self._words: dict[str, dict[int, Bits]] = {}
        self._sources: dict[str, int] = {}
        self._emitted: dict[str, tuple[int, float]] = {}
        self.last_time: GPSTime | None = None

    def held_satellites(self) -> list[str]:
        """Satellites with data held but no ephemeris emitted yet."""
        return [s for s, parts in self._words.items() if parts and s not in self._emitted]

    def feed(self, prn: int, sig_id: int, words: list[int], near: GPSTime | None) -> list:
        w = inav_page_word(words, self.stats)
        if w is None:
            return []
        wtype = w.u(0, 6)
        sat = f"E{prn:02d}"
        if wtype == 5:
            wn = resolve_week(w.u(73, 12), 4096, near or self.last_time, offset=1024)
            self.last_time = GPSTime(wn, float(w.u(85, 20)))
        if not 1 <= wtype <= 5:
            bump(self.stats, "galileo_page_not_used")
            return []
        self._words.setdefault(sat, {})[wtype] = w
        self._sources[sat] = self._sources.get(sat, 0) | (SOURCE_E5B if sig_id == 5 else SOURCE_E1B)
        eph = self._try_ephemeris(sat, prn, near)
        return [eph] if eph is not None else []

    def _try_ephemeris(self, sat: str, prn: int, near: GPSTime | None) -> KeplerEphemeris | None:
        ws = self._words[sat]
        if not all(i in ws for i in range(1, 6)):
            return None
        w1, w2, w3, w4, w5 = (ws[i] for i in range(1, 6))
        iods = {w1.u(6, 10), w2.u(6, 10), w3.u(6, 10), w4.u(6, 10)}
        if len(iods) != 1:
            return None        # a new issue is arriving word by word: wait for the rest
        iod = iods.pop()
        if w4.u(16, 6) != prn:
            bump(self.stats, "galileo_svid_mismatch")
            return None
        toe_s = w1.u(16, 14) * 60.0
        if self._emitted.get(sat) == (iod, toe_s):
            return None
        week = resolve_week(w5.u(73, 12), 4096, near or self.last_time, offset=1024)
        # week and TOW of word 5 date the transmission; toe/toc are the nearest such instants
        toe = resolve_tow(toe_s, GPSTime(week, float(w5.u(85, 20))))
        toc = resolve_tow(w4.u(54, 14) * 60.0, toe)
        health = (w5.u(72, 1) | (w5.u(69, 2) << 1) | (w5.u(71, 1) << 6) | (w5.u(67, 2) << 7))
        p = _P2
        eph = KeplerEphemeris(
            sat=sat, iode=iod, iodc=iod, toe=toe, toc=toc,
            toe_sys=toe_s,
            sqrt_a=w1.u(94, 32) * p[19], e=w1.u(62, 32) * p[33],
            i0=w2.s(48, 32) * p[31] * SC2RAD, omega0=w2.s(16, 32) * p[31] * SC2RAD,
            omega=w2.s(80, 32) * p[31] * SC2RAD, m0=w1.s(30, 32) * p[31] * SC2RAD,
            delta_n=w3.s(40, 16) * p[43] * SC2RAD, idot=w2.s(112, 14) * p[43] * SC2RAD,
            omega_dot=w3.s(16, 24) * p[43] * SC2RAD,
            cuc=w3.s(56, 16) * p[29], cus=w3.s(72, 16) * p[29],
            crc=w3.s(88, 16) * p[5], crs=w3.s(104, 16) * p[5],
            cic=w4.s(22, 16) * p[29], cis=w4.s(38, 16) * p[29],
            af0=w4.s(68, 31) * p[34], af1=w4.s(99, 21) * p[46], af2=w4.s(120, 6) * p[59],
            tgd=w5.s(47, 10) * p[32], tgd2=w5.s(57, 10) * p[32],
            health=health, ura_m=galileo_sisa_m(w3.u(120, 8)), fit_h=4.0, source="UBX SFRBX",
            data_source=self._sources[sat] | SOURCE_INAV_CLOCK,
        )
        self._emitted[sat] = (iod, toe_s)
        bump(self.stats, "galileo_ephemeris")
        return eph
