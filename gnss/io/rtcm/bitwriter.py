"""Bit packing and RTCM3 framing shared by the encoders (:mod:`gnss.io.rtcm.encode`,
:mod:`gnss.io.rtcm.encode_eph`).

Frames are 0xD3, 6 reserved bits, 10-bit length, payload, CRC-24Q (:func:`gnss.io.crc.crc24q`).
"""

from __future__ import annotations

from gnss.io.crc import crc24q


class BitWriter:
    """Big-endian bit packer; ``u``/``s`` append unsigned / two's-complement fields."""

    def __init__(self, where: str = "") -> None:
        self.value = 0
        self.nbits = 0
        self.where = where

    def u(self, v: int, width: int, name: str = "") -> None:
        v = int(v)
        if not 0 <= v < (1 << width):
            raise ValueError(f"{self.where}: {name or 'field'} = {v} does not fit {width} bits")
        self.value = (self.value << width) | v
        self.nbits += width

    def s(self, v: int, width: int, name: str = "") -> None:
        v = int(v)
        lim = 1 << (width - 1)
        if not -lim <= v < lim:
            raise ValueError(f"{self.where}: {name or 'field'} = {v} does not fit {width} "
                             "signed bits")
        self.u(v & ((1 << width) - 1), width, name)

    def to_bytes(self) -> bytes:
        pad = (-self.nbits) % 8
        return (self.value << pad).to_bytes((self.nbits + pad) // 8, "big")


def frame(payload: bytes) -> bytes:
    """An RTCM3 frame around ``payload`` (at most 1023 bytes)."""
    if len(payload) > 1023:
        raise ValueError(f"RTCM3 payload of {len(payload)} bytes exceeds 1023")
    head = bytes([0xD3, len(payload) >> 8, len(payload) & 0xFF])
    body = head + payload
    return body + crc24q(body).to_bytes(3, "big")
