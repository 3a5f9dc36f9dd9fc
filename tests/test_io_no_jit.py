"""The readers' numpy CRC-24Q and MSM bit fields (issue 22: no numba in gnss.io) against
independent bit-by-bit references."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st

from gnss.io.crc import crc24q, crc24q_bits
from gnss.io.rtcm.msm import _fields


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=0, max_size=1100), st.data())
def test_crc24q_equals_the_bit_serial_crc(data, draw):
    start = draw.draw(st.integers(0, len(data)))
    end = draw.draw(st.integers(start, len(data)))
    bits = np.unpackbits(np.frombuffer(data[start:end], dtype=np.uint8))
    assert crc24q(data, start, end) == crc24q_bits(bits)


def test_crc24q_of_a_frame_with_its_crc_is_zero():
    body = bytes(range(256)) * 4 + b"\xd3\x00"  # 1026 bytes: the longest RTCM3 frame body
    framed = body + crc24q(body).to_bytes(3, "big")
    assert crc24q(framed) == 0 and crc24q(framed + b"x", 0, len(framed)) == 0


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 30), st.integers(0, 12), st.booleans()), min_size=1,
                max_size=8), st.integers(0, 40), st.data())
def test_fields_equal_integer_slicing(layout, start, draw):
    total = sum(w * n for w, n, _ in layout)
    payload = draw.draw(st.binary(min_size=(start + total + 7) // 8, max_size=(start + total + 7) // 8 + 3))
    bits = np.unpackbits(np.frombuffer(payload, dtype=np.uint8))
    v, nbits = int.from_bytes(payload, "big"), len(payload) * 8
    got = _fields(bits, start, tuple(layout))
    pos = start
    for (w, n, signed), col in zip(layout, got):
        want = []
        for _ in range(n):
            x = (v >> (nbits - pos - w)) & ((1 << w) - 1)
            want.append(x - (1 << w) if signed and x >> (w - 1) else x)
            pos += w
        assert col.dtype == np.int64 and col.tolist() == want
