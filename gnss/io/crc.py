"""Checksums of the framed protocols: RTCM3 CRC-24Q and the UBX 8-bit Fletcher checksum."""

from __future__ import annotations

from functools import cache

import numpy as np

_POLY = 0x1864CFB
_MAXLEN = 1029  # longest RTCM3 frame checked: 3 header + 1023 payload + 3 CRC bytes


def _table() -> list[int]:
    t = []
    for i in range(256):
        c = i << 16
        for _ in range(8):
            c <<= 1
            if c & 0x1000000:
                c ^= _POLY
        t.append(c & 0xFFFFFF)
    return t


_T = _table()


@cache
def _position_table() -> tuple[np.ndarray, np.ndarray]:
    """(table, offsets): ``table[k * 256 + b]`` = CRC-24Q of byte ``b`` followed by ``k`` zero
    bytes; ``offsets[-L:]`` = the row offsets of an L-byte message, first byte first. 1 MB,
    built on first use in a few ms."""
    t8 = np.array(_T, dtype=np.uint32)
    rows = np.empty((_MAXLEN, 256), dtype=np.uint32)
    rows[0] = t8
    for k in range(1, _MAXLEN):  # feed one zero byte into every row-(k-1) register
        c = rows[k - 1]
        rows[k] = ((c << 8) & 0xFFFFFF) ^ t8[c >> 16]
    return rows.ravel(), np.arange(_MAXLEN - 1, -1, -1, dtype=np.intp) * 256


def crc24q(data, start: int = 0, end: int | None = None) -> int:
    """CRC-24Q (RTCM 10403, Qualcomm) of ``data[start:end]``.

    Zero initial value and no final XOR make the CRC linear in the message: it is the XOR of
    each byte's CRC shifted by the bytes after it, read from a position table in three numpy
    operations. Why not the compiled byte loop used before: loading numba costs 0.5-1 s of
    CPU in every process that reads a log (issue 22, benchmarks/startup.py), and this is
    fast enough -- 5.6 us per frame against 2.5 us compiled, 0.05 s against 0.02 s for the
    9384 frames (2.3 MB) of STR17, both timed in one process. Longer data (not an RTCM frame)
    takes the plain table loop."""
    end = len(data) if end is None else end
    buf = np.frombuffer(memoryview(data)[start:end], dtype=np.uint8)
    if buf.size > _MAXLEN:
        crc = 0
        for b in buf.tobytes():
            crc = ((crc << 8) & 0xFFFFFF) ^ _T[(crc >> 16) ^ b]
        return crc
    table, offsets = _position_table()
    return int(np.bitwise_xor.reduce(table[offsets[_MAXLEN - buf.size:] + buf], initial=0))


def crc24q_bits(bits: np.ndarray) -> int:
    """CRC-24Q over a bit sequence (uint8 array of 0/1) whose length need not be a byte multiple,
    as Galileo I/NAV pages need."""
    crc = 0
    for b in bits.tolist():
        crc ^= b << 23
        crc = ((crc << 1) ^ (_POLY & 0xFFFFFF)) & 0xFFFFFF if crc & 0x800000 else (crc << 1) & 0xFFFFFF
    return crc


def ubx_checksum(data, start: int, end: int) -> tuple[int, int]:
    """UBX Fletcher-8 checksum (CK_A, CK_B) over ``data[start:end]`` (class .. end of payload)."""
    a = np.frombuffer(memoryview(data)[start:end], dtype=np.uint8).astype(np.int64)
    n = a.size
    ck_a = int(a.sum()) & 0xFF
    # CK_B = sum_k CK_A after k bytes = sum_i (n - i) * a_i
    ck_b = int(np.dot(np.arange(n, 0, -1, dtype=np.int64), a)) & 0xFF
    return ck_a, ck_b
