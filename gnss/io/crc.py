"""Checksums of the framed protocols: RTCM3 CRC-24Q and the UBX 8-bit Fletcher checksum."""

from __future__ import annotations

import numpy as np
from numba import njit

_POLY = 0x1864CFB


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

_T_NP = np.array(_T, dtype=np.uint32)


@njit(cache=True, nogil=True)
def _crc24q_kernel(buf, table):  # pragma: no cover - compiled
    crc = 0
    for b in buf:
        crc = ((crc << 8) & 0xFFFFFF) ^ table[(crc >> 16) ^ b]
    return crc


def crc24q(data, start: int = 0, end: int | None = None) -> int:
    """CRC-24Q (RTCM 10403, Qualcomm) of ``data[start:end]``.

    Compiled because it touches every byte of an RTCM stream: the pure-Python table loop took
    0.33 s of the 2.2 s of reading STR17 (benchmarks/ingest.py); compiled it is ~1 % of that."""
    end = len(data) if end is None else end
    buf = np.frombuffer(memoryview(data)[start:end], dtype=np.uint8)
    return int(_crc24q_kernel(buf, _T_NP))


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
