"""GPS and QZSS L1 C/A LNAV subframes (IS-GPS-200 20.3, IS-QZSS-PNT) -> ephemeris, iono, UTC.

Input is one subframe as u-blox RXM-SFRBX delivers it: ten 30-bit words right-aligned in the
dwrds (bits 31..30 unused), parity included. u-blox hands the 24 data bits of each word upright
(already complemented back where the previous word's D30* was 1); the six parity bits then read
complemented in that case. Parity is checked on that convention (verified on real F9P logs: 100 %
of words pass), with D29*/D30* taken from the previous word of the same subframe and zero for the
TLM word (word 10 of every subframe ends in two zero bits by design).
"""

from __future__ import annotations

from gnss.io.nav.bits import SC2RAD, Bits, gps_parity
from gnss.io.nav.common import bump, ura_m
from gnss.models.ephemeris import KeplerEphemeris, KlobucharParams, UtcParams
from gnss.time import GPSTime, SECONDS_IN_WEEK, resolve_tow, resolve_week

PREAMBLE = 0x8B
_P2 = [2.0 ** -k for k in range(70)]


def lnav_words_ok(words: list[int]) -> bool:
    """Parity of all ten words under the u-blox convention described in the module docstring."""
    prev = 0
    for w in words:
        w &= 0x3FFFFFFF
        data, par = (w >> 6) & 0xFFFFFF, w & 0x3F
        if prev & 1:
            par ^= 0x3F
        if gps_parity(data, (prev >> 1) & 1, prev & 1) != par:
            return False
        prev = w
    return True


def lnav_data_bits(words: list[int]) -> Bits:
    """The 240 data bits of a subframe (parity removed), bit 0 = first TLM data bit."""
    return Bits.from_words([(w & 0x3FFFFFFF) >> 6 for w in words], 24)


class LnavDecoder:
    """Per-satellite LNAV assembly for one system (``"G"`` GPS or ``"J"`` QZSS).

    ``feed`` returns the products completed by this subframe; ``stats`` (shared dict) counts
    ``<sys>_parity_fail``, ``<sys>_bad_preamble``, ``<sys>_iod_mismatch`` (subframes 1-3 from
    different issues, held until they agree), ``<sys>_page_not_used`` (almanac pages),
    ``<sys>_ephemeris`` / ``gps_iono_utc`` (products emitted).
    """

    def __init__(self, system: str, stats: dict[str, int]) -> None:
        self.system = system
        self.key = "gps" if system == "G" else "qzss"
        self.stats = stats
        self._sub: dict[str, dict[int, Bits]] = {}
        self._emitted: dict[str, tuple[int, float]] = {}
        self._seen_iono_utc: set = set()
        self._pending_page18: Bits | None = None
        self.last_time: GPSTime | None = None   # transmission time of the newest subframe

    def held_satellites(self) -> list[str]:
        """Satellites with data held but no ephemeris emitted yet."""
        return [s for s, parts in self._sub.items() if parts and s not in self._emitted]

    def feed(self, prn: int, words: list[int], near: GPSTime | None) -> list:
        k = self.key
        if len(words) < 10:
            bump(self.stats, f"{k}_short_subframe")
            return []
        words = words[:10]
        if not lnav_words_ok(words):
            bump(self.stats, f"{k}_parity_fail")
            return []
        b = lnav_data_bits(words)
        if b.u(0, 8) != PREAMBLE:
            bump(self.stats, f"{k}_bad_preamble")
            return []
        sf_id = b.u(43, 3)
        tow_next = b.u(24, 17) * 6.0
        sat = f"{self.system}{prn:02d}"
        out: list = []
        if sf_id in (1, 2, 3):
            self._sub.setdefault(sat, {})[sf_id] = b
            if sf_id == 1:
                wn = resolve_week(b.u(48, 10), 1024, near)
                self.last_time = GPSTime(wn, (tow_next - 6.0) % SECONDS_IN_WEEK)
            eph = self._try_ephemeris(sat, near)
            if eph is not None:
                out.append(eph)
        elif sf_id == 4 and self.system == "G" and b.u(50, 6) == 56:
            self._pending_page18 = b
        else:
            bump(self.stats, f"{k}_page_not_used")
        if self._pending_page18 is not None:
            out.extend(self._try_page18(near))
        return out

    # ------------------------------------------------------------------------------------
    def _try_ephemeris(self, sat: str, near: GPSTime | None) -> KeplerEphemeris | None:
        subs = self._sub.get(sat, {})
        if not all(i in subs for i in (1, 2, 3)):
            return None
        s1, s2, s3 = subs[1], subs[2], subs[3]
        iodc = (s1.u(70, 2) << 8) | s1.u(168, 8)
        iode2, iode3 = s2.u(48, 8), s3.u(216, 8)
        if not (iode2 == iode3 == iodc & 0xFF):
            bump(self.stats, f"{self.key}_iod_mismatch")
            return None
        toe_s = s2.u(216, 16) * 16.0
        tow1 = (s1.u(24, 17) * 6.0 - 6.0) % SECONDS_IN_WEEK
        if self._emitted.get(sat) == (iode2, toe_s):
            return None
        tgd_raw = s1.s(160, 8)
        fit_flag = s2.u(232, 1)
        if self.system == "G":
            fit_h = 6.0 if fit_flag else 4.0
        else:
            fit_h = 4.0 if fit_flag else 2.0
        # The week number dates the transmission; toe/toc are the nearest instants with their TOW.
        week = resolve_week(s1.u(48, 10), 1024, near)
        toe = resolve_tow(toe_s, GPSTime(week, tow1))
        toc = resolve_tow(s1.u(176, 16) * 16.0, toe)
        p = _P2
        eph = KeplerEphemeris(
            sat=sat, iode=iode2, iodc=iodc,
            toe=toe, toc=toc, toe_sys=toe_s,
            sqrt_a=s2.u(184, 32) * p[19], e=s2.u(136, 32) * p[33],
            i0=s3.s(112, 32) * p[31] * SC2RAD, omega0=s3.s(64, 32) * p[31] * SC2RAD,
            omega=s3.s(160, 32) * p[31] * SC2RAD, m0=s2.s(88, 32) * p[31] * SC2RAD,
            delta_n=s2.s(72, 16) * p[43] * SC2RAD, idot=s3.s(224, 14) * p[43] * SC2RAD,
            omega_dot=s3.s(192, 24) * p[43] * SC2RAD,
            cuc=s2.s(120, 16) * p[29], cus=s2.s(168, 16) * p[29],
            crc=s3.s(144, 16) * p[5], crs=s2.s(56, 16) * p[5],
            cic=s3.s(48, 16) * p[29], cis=s3.s(96, 16) * p[29],
            af0=s1.s(216, 22) * p[31], af1=s1.s(200, 16) * p[43], af2=s1.s(192, 8) * p[55],
            # -128 is "not available" for QZSS (IS-QZSS-PNT 4.1.2.3)
            tgd=0.0 if tgd_raw == -128 else tgd_raw * p[31],
            health=s1.u(64, 6), ura_m=ura_m(s1.u(60, 4)), fit_h=fit_h, source="UBX SFRBX",
        )
        self._emitted[sat] = (iode2, toe_s)
        bump(self.stats, f"{self.key}_ephemeris")
        return eph

    def _try_page18(self, near: GPSTime | None) -> list:
        ref = near or self.last_time
        if ref is None:
            return []          # held: the 8-bit UTC weeks need a full week to resolve against
        b = self._pending_page18
        self._pending_page18 = None
        alpha = (b.s(56, 8) * _P2[30], b.s(64, 8) * _P2[27], b.s(72, 8) * _P2[24],
                 b.s(80, 8) * _P2[24])
        beta = (b.s(88, 8) * 2.0 ** 11, b.s(96, 8) * 2.0 ** 14, b.s(104, 8) * 2.0 ** 16,
                b.s(112, 8) * 2.0 ** 16)
        utc = UtcParams(
            a0=b.s(144, 32) * _P2[30], a1=b.s(120, 24) * _P2[50], tot=b.u(176, 8) * 4096.0,
            wnt=resolve_week(b.u(184, 8), 256, ref), dt_ls=b.s(192, 8),
            wn_lsf=resolve_week(b.u(200, 8), 256, ref), dn=b.u(208, 8), dt_lsf=b.s(216, 8),
            source="UBX SFRBX",
        )
        iono = KlobucharParams(alpha=alpha, beta=beta, source="UBX SFRBX")
        # Satellites share one iono model but their UTC uploads differ (tot, A0): emit each
        # distinct set once.
        out = []
        for p in (iono, utc):
            if p not in self._seen_iono_utc:
                self._seen_iono_utc.add(p)
                out.append(p)
        if out:
            bump(self.stats, "gps_iono_utc", len(out))
        return out

