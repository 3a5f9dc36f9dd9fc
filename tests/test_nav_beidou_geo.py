"""BeiDou D2 (GEO) page assembly. The logs hold no GEO SFRBX, so a real RTCM 1042 GEO ephemeris
is laid out as the ten D2 subframe-1 pages of BDS-SIS-ICD-B1I 3.0 section 5.3 (fields split over
pages, BCH(15,11) parity per codeword), decoded, and its orbit compared with the 1042's."""

from __future__ import annotations

import datetime as dt
import math

import numpy as np

from gnss.io.nav import SubframeDecoder, ephemeris_from_rtcm
from gnss.models.ephemeris import KeplerEphemeris
from gnss.models.orbit import satellite_states
from gnss.time import GPSTime
from nav_helpers import rtcm_messages

G = 0b10011


def _bch_parity(info11: int) -> int:
    r = info11 << 4
    for i in range(14, 3, -1):
        if r >> i & 1:
            r ^= G << (i - 4)
    return r


# (field, scale, signed, pieces (page, bit offset, length), most significant first)
LAYOUT = [
    ("health", 1, False, [(1, 46, 1)]), ("iodc", 1, False, [(1, 47, 5)]),
    ("ura", 1, False, [(1, 60, 4)]), ("wn", 1, False, [(1, 64, 13)]),
    ("toe8", 1, False, [(1, 77, 5), (1, 90, 12)]),
    ("tgd", 1e-10, True, [(1, 102, 10)]), ("tgd2", 1e-10, True, [(1, 120, 10)]),
    ("af0", 2.0 ** -33, True, [(3, 100, 12), (3, 120, 12)]),
    ("af1", 2.0 ** -50, True, [(3, 132, 4), (4, 46, 6), (4, 60, 12)]),
    ("af2", 2.0 ** -66, True, [(4, 72, 10), (4, 90, 1)]), ("iode", 1, False, [(4, 91, 5)]),
    ("delta_n", 2.0 ** -43 * math.pi, True, [(4, 96, 16)]),
    ("cuc", 2.0 ** -31, True, [(4, 120, 14), (5, 46, 4)]),
    ("m0", 2.0 ** -31 * math.pi, True, [(5, 50, 2), (5, 60, 22), (5, 90, 8)]),
    ("cus", 2.0 ** -31, True, [(5, 98, 14), (5, 120, 4)]),
    ("e", 2.0 ** -33, False, [(5, 124, 10), (6, 46, 6), (6, 60, 16)]),
    ("sqrt_a", 2.0 ** -19, False, [(6, 76, 6), (6, 90, 22), (6, 120, 4)]),
    ("cic", 2.0 ** -31, True, [(6, 124, 10), (7, 46, 6), (7, 60, 2)]),
    ("cis", 2.0 ** -31, True, [(7, 62, 18)]),
    ("toe8", 1, False, [(7, 80, 2), (7, 90, 15)]),
    ("i0", 2.0 ** -31 * math.pi, True, [(7, 105, 7), (7, 120, 14), (8, 46, 6), (8, 60, 5)]),
    ("crc", 2.0 ** -6, True, [(8, 65, 17), (8, 90, 1)]), ("crs", 2.0 ** -6, True, [(8, 91, 18)]),
    ("omega_dot", 2.0 ** -43 * math.pi, True, [(8, 109, 3), (8, 120, 16), (9, 46, 5)]),
    ("omega0", 2.0 ** -31 * math.pi, True, [(9, 51, 1), (9, 60, 22), (9, 90, 9)]),
    ("omega", 2.0 ** -31 * math.pi, True, [(9, 99, 13), (9, 120, 14), (10, 46, 5)]),
    ("idot", 2.0 ** -43 * math.pi, True, [(10, 51, 1), (10, 60, 13)]),
]


def _pages(values: dict, sow1: int) -> dict[int, list[int]]:
    bits = {k: [0] * 300 for k in range(1, 11)}

    def put(page, pos, n, v):
        for i in range(n):
            bits[page][pos + i] = (v >> (n - 1 - i)) & 1

    for k in range(1, 11):
        sow = sow1 + 3 * (k - 1)
        put(k, 0, 11, 0x712)
        put(k, 15, 3, 1)
        put(k, 18, 8, sow >> 12)
        put(k, 30, 12, sow & 0xFFF)
        put(k, 42, 4, k)
    for name, scale, signed, pieces in LAYOUT:
        total = sum(n for _, _, n in pieces)
        v = round(values[name] / scale)
        assert -(1 << total) < v < (1 << total), name
        v &= (1 << total) - 1
        shift = total
        for page, pos, n in pieces:
            shift -= n
            put(page, pos, n, v >> shift)
    pages = {}
    for k, b in bits.items():
        words = []
        for w in range(10):
            word = int("".join(map(str, b[30 * w:30 * w + 30])), 2)
            if w == 0:
                word = (word & ~0xF) | (_bch_parity((word >> 4) & 0x7FF) & 0xF)
            else:
                i1, i2 = (word >> 19) & 0x7FF, (word >> 8) & 0x7FF
                word = (word & ~0xFF) | (_bch_parity(i1) << 4) | _bch_parity(i2)
            words.append(word)
        pages[k] = words
    return pages


def test_geo_d2_pages_reproduce_the_rtcm_orbit(shared):
    msgs = rtcm_messages(str(shared("swift-gnss-converters/eph.rtcm")), {"1042"})
    near = GPSTime.from_datetime(dt.datetime(2018, 8, 3, 15))
    geo = next(m for m in msgs if m.DF488 <= 5)
    ref = ephemeris_from_rtcm(geo, near)
    assert ref.is_beidou_geo
    vals = {f: getattr(ref, f) for f in ("health", "iodc", "tgd", "tgd2", "af0", "af1", "af2",
                                         "iode", "delta_n", "cuc", "m0", "cus", "e", "sqrt_a",
                                         "cic", "cis", "i0", "crc", "crs", "omega_dot",
                                         "omega0", "omega", "idot")}
    vals.update(ura=int(geo.DF490), wn=int(geo.DF489), toe8=int(ref.toe_sys / 8))
    sow1 = int(ref.toe_sys) - 600
    pages = _pages(vals, sow1)
    dec = SubframeDecoder()
    out = []
    for k in (2, 1, 3, 4, 5, 6, 7, 8, 9, 10):            # page 2 (iono) is not needed
        out += dec.feed(3, geo.DF488, 1, 0, pages[k], near)
    assert len(out) == 1 and isinstance(out[0], KeplerEphemeris)
    e = out[0]
    assert dec.stats.get("beidou_bch_corrected", 0) == 0
    assert e.sat == ref.sat and e.toe == ref.toe and e.toc == ref.toc and e.iode == ref.iode
    for t in (ref.toe - 1800.0, ref.toe + 3600.0):
        d = satellite_states([e], t).pos - satellite_states([ref], t).pos
        assert float(np.linalg.norm(d)) < 1e-3
    assert abs(satellite_states([e], ref.toe).clk[0] - satellite_states([ref], ref.toe).clk[0]) \
        < 1e-12
    # one flipped bit per codeword is repaired by the BCH code, with the same result
    dec2 = SubframeDecoder()
    out2 = []
    for k in (1, 3, 4, 5, 6, 7, 8, 9, 10):
        words = [w ^ (1 << 25) ^ (1 << 10) if i else w ^ (1 << 5)
                 for i, w in enumerate(pages[k])]
        out2 += dec2.feed(3, geo.DF488, 1, 0, words, near)
    assert out2 == out
    assert dec2.stats["beidou_bch_corrected"] == 9 * 19
