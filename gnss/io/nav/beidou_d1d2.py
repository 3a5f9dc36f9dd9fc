"""BeiDou B1I/B2I/B3I D1 (MEO/IGSO) and D2 (GEO) subframes -> ephemeris (BDS-SIS-ICD-B1I 3.0).

u-blox RXM-SFRBX gives ten 30-bit words right-aligned, de-interleaved, parity not removed:
word 1 is 15 plain bits then one BCH(15,11) codeword; words 2-10 are 11 + 11 info bits followed by
the 4 + 4 parity bits of the two codewords. Every codeword is checked and a single bit error is
corrected; field offsets below are 0-based bit positions in the 300-bit subframe (parity bits
kept in place, as the ICD figures number them).

Times: BDT seconds of week are shifted +14 s to GPST; ``toe_sys`` keeps the broadcast BDT toe.
"""

from __future__ import annotations

from gnss.io.nav.bits import SC2RAD, Bits, bch15_decode
from gnss.io.nav.common import bump, ura_m
from gnss.models.ephemeris import KeplerEphemeris, KlobucharParams
from gnss.time import BDT_GPST_OFFSET_S, BDT_WEEK_OFFSET, GPSTime, resolve_tow, resolve_week

PREAMBLE = 0x712
_P2 = [2.0 ** -k for k in range(70)]


def is_geo(prn: int) -> bool:
    """D2 (GEO) satellites: C01-C05 and C59-C63."""
    return prn <= 5 or prn >= 59


def correct_words(words: list[int], stats: dict[str, int]) -> Bits:
    """BCH-check and correct the ten words; return the corrected 300-bit subframe."""
    out = []
    for i, w in enumerate(words[:10]):
        w &= 0x3FFFFFFF
        if i == 0:
            info, fixed = bch15_decode(w & 0x7FFF)
            n_fixed = int(fixed)
            w = (w & ~(0x7FF << 4)) | (info << 4)
        else:
            par1, par2 = (w >> 4) & 0xF, w & 0xF
            info1, f1 = bch15_decode((((w >> 19) & 0x7FF) << 4) | par1)
            info2, f2 = bch15_decode((((w >> 8) & 0x7FF) << 4) | par2)
            n_fixed = int(f1) + int(f2)
            w = (info1 << 19) | (info2 << 8) | (w & 0xFF)
        if n_fixed:
            bump(stats, "beidou_bch_corrected", n_fixed)
        out.append(w)
    return Bits.from_words(out, 30)


class BeidouDecoder:
    """Per-satellite D1/D2 assembly. Counts in ``stats``: ``beidou_bch_corrected`` (codewords
    with one bit fixed), ``beidou_bad_preamble``, ``beidou_bad_subframe_id``,
    ``beidou_page_not_used`` (almanac/integrity subframes and D2 pages we do not need),
    ``beidou_toe_toc_mismatch``, ``beidou_ephemeris``, ``beidou_iono`` (D1 Klobuchar sets
    emitted as :class:`KlobucharParams` with ``source`` "BDS D1 UBX SFRBX")."""

    def __init__(self, stats: dict[str, int]) -> None:
        self.stats = stats
        self._sub: dict[str, dict[int, Bits]] = {}
        self._emitted: dict[str, tuple[int, float]] = {}
        self.last_time: GPSTime | None = None
        self._seen_iono: set[KlobucharParams] = set()

    def held_satellites(self) -> list[str]:
        """Satellites with data held but no ephemeris emitted yet."""
        return [s for s, parts in self._sub.items() if parts and s not in self._emitted]

    def feed(self, prn: int, words: list[int], near: GPSTime | None) -> list:
        if len(words) < 10:
            bump(self.stats, "beidou_short_subframe")
            return []
        b = correct_words(words, self.stats)
        if b.u(0, 11) != PREAMBLE:
            bump(self.stats, "beidou_bad_preamble")
            return []
        fra_id = b.u(15, 3)
        if not 1 <= fra_id <= 5:
            bump(self.stats, "beidou_bad_subframe_id")
            return []
        sat = f"C{prn:02d}"
        subs = self._sub.setdefault(sat, {})
        if is_geo(prn):
            pnum = b.u(42, 4)
            if fra_id != 1 or pnum == 2 or not 1 <= pnum <= 10:
                bump(self.stats, "beidou_page_not_used")
                return []
            subs[pnum] = b
            if pnum == 1:
                self._note_time(b.u(64, 13), _sow(b), near)
            eph = self._try_d2(sat, near) if pnum == 10 else None
        else:
            if fra_id > 3:
                bump(self.stats, "beidou_page_not_used")
                return []
            subs[fra_id] = b
            out = []
            if fra_id == 1:
                self._note_time(b.u(60, 13), _sow(b), near)
                iono = _d1_klobuchar(b)
                if iono not in self._seen_iono:
                    self._seen_iono.add(iono)
                    bump(self.stats, "beidou_iono")
                    out.append(iono)
            eph = self._try_d1(sat, near) if fra_id == 3 else None
            return out + ([eph] if eph is not None else [])
        return [eph] if eph is not None else []

    def _note_time(self, wn: int, sow: int, near: GPSTime | None) -> None:
        week = resolve_week(wn, 8192, near or self.last_time, offset=BDT_WEEK_OFFSET)
        self.last_time = GPSTime(week, float(sow)) + BDT_GPST_OFFSET_S

    # ------------------------------------------------------------------------------------
    def _try_d1(self, sat: str, near: GPSTime | None) -> KeplerEphemeris | None:
        s = self._sub[sat]
        if not all(i in s for i in (1, 2, 3)):
            return None
        s1, s2, s3 = s[1], s[2], s[3]
        sow1 = _sow(s1)
        if _sow(s2) != sow1 + 6 or _sow(s3) != sow1 + 12:
            return None            # subframes of different frames: wait for a whole frame
        toe_s = ((s2.u(290, 2) << 15) | s3.cat_u((42, 10), (60, 5))) * 8.0
        toc_s = s1.cat_u((73, 9), (90, 8)) * 8.0
        if toe_s != toc_s:
            bump(self.stats, "beidou_toe_toc_mismatch")
            return None
        p = _P2
        f = dict(
            health=s1.u(42, 1), iodc=s1.u(43, 5), ura=s1.u(48, 4), wn=s1.u(60, 13),
            iode=s1.u(287, 5),
            tgd=s1.s(98, 10) * 1e-10, tgd2=s1.cat_s((108, 4), (120, 6)) * 1e-10,
            af2=s1.s(214, 11) * p[66], af0=s1.cat_s((225, 7), (240, 17)) * p[33],
            af1=s1.cat_s((257, 5), (270, 17)) * p[50],
            delta_n=s2.cat_s((42, 10), (60, 6)) * p[43] * SC2RAD,
            cuc=s2.cat_s((66, 16), (90, 2)) * p[31],
            m0=s2.cat_s((92, 20), (120, 12)) * p[31] * SC2RAD,
            e=s2.cat_u((132, 10), (150, 22)) * p[33], cus=s2.s(180, 18) * p[31],
            crc=s2.cat_s((198, 4), (210, 14)) * p[6], crs=s2.cat_s((224, 8), (240, 10)) * p[6],
            sqrt_a=s2.cat_u((250, 12), (270, 20)) * p[19],
            i0=s3.cat_s((65, 17), (90, 15)) * p[31] * SC2RAD,
            cic=s3.cat_s((105, 7), (120, 11)) * p[31],
            omega_dot=s3.cat_s((131, 11), (150, 13)) * p[43] * SC2RAD,
            cis=s3.cat_s((163, 9), (180, 9)) * p[31],
            idot=s3.cat_s((189, 13), (210, 1)) * p[43] * SC2RAD,
            omega0=s3.cat_s((211, 21), (240, 11)) * p[31] * SC2RAD,
            omega=s3.cat_s((251, 11), (270, 21)) * p[31] * SC2RAD,
        )
        return self._build(sat, f, toe_s, toc_s, sow1, near, "D1")

    def _try_d2(self, sat: str, near: GPSTime | None) -> KeplerEphemeris | None:
        s = self._sub[sat]
        need = (1, 3, 4, 5, 6, 7, 8, 9, 10)
        if not all(i in s for i in need):
            return None
        sow1 = _sow(s[1])
        if any(_sow(s[k]) != sow1 + 3 * (k - 1) for k in need):
            return None            # pages of different cycles: wait for one complete cycle
        p1, p3, p4, p5, p6, p7, p8, p9, p10 = (s[k] for k in need)
        toe_s = p7.cat_u((80, 2), (90, 15)) * 8.0
        toc_s = p1.cat_u((77, 5), (90, 12)) * 8.0
        if toe_s != toc_s:
            bump(self.stats, "beidou_toe_toc_mismatch")
            return None
        p = _P2
        # Fields split across pages: (page, pos, len) pieces, most significant first.
        def cs(*pieces):
            total = sum(n for _, _, n in pieces)
            v = 0
            for pg, pos, n in pieces:
                v = (v << n) | pg.u(pos, n)
            return v - (1 << total) if v >> (total - 1) else v

        f = dict(
            health=p1.u(46, 1), iodc=p1.u(47, 5), ura=p1.u(60, 4), wn=p1.u(64, 13),
            iode=p4.u(91, 5),
            tgd=p1.s(102, 10) * 1e-10, tgd2=p1.s(120, 10) * 1e-10,
            af0=p3.cat_s((100, 12), (120, 12)) * p[33],
            af1=cs((p3, 132, 4), (p4, 46, 6), (p4, 60, 12)) * p[50],
            af2=p4.cat_s((72, 10), (90, 1)) * p[66],
            delta_n=p4.s(96, 16) * p[43] * SC2RAD,
            cuc=cs((p4, 120, 14), (p5, 46, 4)) * p[31],
            m0=p5.cat_s((50, 2), (60, 22), (90, 8)) * p[31] * SC2RAD,
            cus=p5.cat_s((98, 14), (120, 4)) * p[31],
            e=(p5.u(124, 10) << 22 | p6.cat_u((46, 6), (60, 16))) * p[33],
            sqrt_a=p6.cat_u((76, 6), (90, 22), (120, 4)) * p[19],
            cic=cs((p6, 124, 10), (p7, 46, 6), (p7, 60, 2)) * p[31],
            cis=p7.s(62, 18) * p[31],
            i0=cs((p7, 105, 7), (p7, 120, 14), (p8, 46, 6), (p8, 60, 5)) * p[31] * SC2RAD,
            crc=p8.cat_s((65, 17), (90, 1)) * p[6], crs=p8.s(91, 18) * p[6],
            omega_dot=cs((p8, 109, 3), (p8, 120, 16), (p9, 46, 5)) * p[43] * SC2RAD,
            omega0=p9.cat_s((51, 1), (60, 22), (90, 9)) * p[31] * SC2RAD,
            omega=cs((p9, 99, 13), (p9, 120, 14), (p10, 46, 5)) * p[31] * SC2RAD,
            idot=p10.cat_s((51, 1), (60, 13)) * p[43] * SC2RAD,
        )
        return self._build(sat, f, toe_s, toc_s, sow1, near, "D2")

    def _build(self, sat, f, toe_s, toc_s, sow1, near, kind) -> KeplerEphemeris | None:
        if self._emitted.get(sat) == (f["iode"], toe_s):
            return None
        week = resolve_week(f["wn"], 8192, near or self.last_time, offset=BDT_WEEK_OFFSET)
        t_tx = GPSTime(week, float(sow1))          # BDT instant, GPS week numbering
        toe = resolve_tow(toe_s, t_tx) + BDT_GPST_OFFSET_S
        toc = resolve_tow(toc_s, t_tx) + BDT_GPST_OFFSET_S
        eph = KeplerEphemeris(
            sat=sat, iode=f["iode"], iodc=f["iodc"], toe=toe, toc=toc, toe_sys=toe_s,
            sqrt_a=f["sqrt_a"], e=f["e"], i0=f["i0"], omega0=f["omega0"], omega=f["omega"],
            m0=f["m0"], delta_n=f["delta_n"], idot=f["idot"], omega_dot=f["omega_dot"],
            cuc=f["cuc"], cus=f["cus"], crc=f["crc"], crs=f["crs"], cic=f["cic"], cis=f["cis"],
            af0=f["af0"], af1=f["af1"], af2=f["af2"], tgd=f["tgd"], tgd2=f["tgd2"],
            health=f["health"], ura_m=ura_m(f["ura"]),
            source=f"UBX SFRBX {kind}",
        )
        self._emitted[sat] = (f["iode"], toe_s)
        bump(self.stats, "beidou_ephemeris")
        return eph


def _d1_klobuchar(s1: Bits) -> KlobucharParams:
    """BeiDou Klobuchar coefficients of a D1 subframe 1 (same units as GPS: s, s/sc, ...).
    ``source`` starts with "BDS" so that stores keep it apart from the GPS model."""
    p = _P2
    alpha = (s1.s(126, 8) * p[30], s1.s(134, 8) * p[27], s1.s(150, 8) * p[24],
             s1.s(158, 8) * p[24])
    beta = (s1.cat_s((166, 6), (180, 2)) * 2.0 ** 11, s1.s(182, 8) * 2.0 ** 14,
            s1.s(190, 8) * 2.0 ** 16, s1.cat_s((198, 4), (210, 4)) * 2.0 ** 16)
    return KlobucharParams(alpha=alpha, beta=beta, source="BDS D1 UBX SFRBX")


def _sow(b: Bits) -> int:
    return b.cat_u((18, 8), (30, 12))
