"""Error-detecting codes and bit fields of the navigation messages."""

from __future__ import annotations

import random

import pytest

from gnss.io.nav.bits import Bits, _GLO_GROUPS, bch15_decode, glonass_string_ok, gps_parity, gps_parity_ok
from gnss.io.nav.gps_lnav import lnav_words_ok
from nav_helpers import PYGNSS_LOG, sfrbx_records


def test_bits_fields():
    b = Bits.from_words([0xDEADBEEF, 0x01234567], 32)
    assert b.n == 64
    assert b.u(0, 8) == 0xDE and b.u(28, 8) == 0xF0 and b.u(60, 4) == 0x7
    assert b.s(0, 4) == 0xD - 16 and b.s(4, 4) == 0xE - 16 and b.s(8, 4) == 0x0A - 16
    assert Bits(0b10101, 5).sm(0, 5) == -5 and Bits(0b00101, 5).sm(0, 5) == 5
    assert b.cat_u((0, 4), (32, 4)) == 0xD0
    assert b.cat_s((0, 4), (32, 4)) == 0xD0 - 256
    assert Bits.from_words([0x3FFFFFFF], 30, keep=24, skip=0).value == 0xFFFFFF
    assert (Bits(0b1, 1) + Bits(0b01, 2)).value == 0b101
    assert Bits(0b101, 3).to_bytes(pad_front=5) == bytes([0b101])
    with pytest.raises(ValueError, match="outside"):
        b.u(60, 8)


def _polymul_gf2(a: int, b: int) -> int:
    r = 0
    while b:
        if b & 1:
            r ^= a
        a <<= 1
        b >>= 1
    return r


def test_bch15_corrects_every_single_error():
    rng = random.Random(1)
    g = 0b10011                              # x^4 + x + 1 (BDS-SIS-ICD 5.1.3)
    for _ in range(200):
        code = _polymul_gf2(rng.getrandbits(11), g)   # every multiple of g is a codeword
        info, fixed = bch15_decode(code)
        assert (info, fixed) == (code >> 4, False)
        for i in range(15):
            assert bch15_decode(code ^ (1 << i)) == (code >> 4, True)


def test_gps_parity_on_real_words_and_single_errors(shared):
    recs = [r for r in sfrbx_records(str(shared(PYGNSS_LOG))) if r[0] == 0 and r[2] == 0]
    assert len(recs) == 40
    for _g, _sv, _sig, _f, w in recs[:10]:
        assert lnav_words_ok(w)
        for word in range(10):
            for bit in range(30):
                bad = list(w)
                bad[word] ^= 1 << bit
                assert not lnav_words_ok(bad), (word, bit)


def test_gps_parity_inversion_rule():
    """IS-GPS-200 20.3.5.2: the transmitted data bits are complemented when D30* = 1 and the
    same parity equations then still hold."""
    rng = random.Random(2)
    for _ in range(100):
        d = rng.getrandbits(24)
        for d29s in (0, 1):
            for d30s in (0, 1):
                tx = ((d ^ (0xFFFFFF if d30s else 0)) << 6) | gps_parity(d, d29s, d30s)
                prev = (d29s << 1) | d30s
                assert gps_parity_ok(tx, prev)
                assert not gps_parity_ok(tx ^ (1 << rng.randrange(30)), prev)


def test_glonass_hamming_masks_follow_the_icd():
    # GLONASS ICD 5.1, 4.7: beta1 covers these data bits
    assert _GLO_GROUPS[0] == [9, 10, 12, 13, 15, 17, 19, 20, 22, 24, 26, 28, 30, 32, 34, 35, 37,
                              39, 41, 43, 45, 47, 49, 51, 53, 55, 57, 59, 61, 63, 65, 66, 68,
                              70, 72, 74, 76, 78, 80, 82, 84]
    assert _GLO_GROUPS[6] == list(range(66, 86))       # beta7: b66..b85


def test_glonass_strings_real_and_flipped(shared):
    recs = [r for r in sfrbx_records(str(shared(PYGNSS_LOG))) if r[0] == 6]
    assert len(recs) == 491
    for *_x, w in recs[:40]:
        s = Bits.from_words(w[:3], 32).u(0, 85)
        assert glonass_string_ok(s)
        for i in range(85):
            assert not glonass_string_ok(s ^ (1 << i)), i
