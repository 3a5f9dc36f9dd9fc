"""Bit-level helpers shared by the navigation-message decoders.

Navigation messages are bit streams with fields at arbitrary bit offsets. A :class:`Bits` holds the
stream as one Python integer (most significant bit = first transmitted bit), which keeps field
extraction a shift and a mask and needs no per-bit arrays.

Also here: the error-detecting codes of the broadcast messages (GPS LNAV (32,26) Hamming parity,
BeiDou BCH(15,11), GLONASS string Hamming code). CRC-24Q lives in :mod:`gnss.io.crc`.
"""

from __future__ import annotations

import math

SC2RAD = math.pi  # semicircles -> radians (IS-GPS-200 uses pi = 3.1415926535898)


class Bits:
    """An immutable bit string of ``n`` bits; bit 0 is the first (most significant)."""

    __slots__ = ("value", "n")

    def __init__(self, value: int = 0, n: int = 0) -> None:
        self.value = value
        self.n = n

    @classmethod
    def from_words(cls, words, bits_per_word: int, keep: int | None = None,
                   skip: int = 0) -> "Bits":
        """Concatenate ``keep`` bits of each word, starting ``skip`` bits below its top bit.

        ``bits_per_word`` is the word width the top bit refers to (e.g. 32 for UBX dwrds, 30 for
        the right-aligned GPS/BeiDou words).
        """
        keep = bits_per_word - skip if keep is None else keep
        v = 0
        shift = bits_per_word - skip - keep
        mask = (1 << keep) - 1
        for w in words:
            v = (v << keep) | ((int(w) >> shift) & mask)
        return cls(v, keep * len(words))

    def __add__(self, other: "Bits") -> "Bits":
        return Bits((self.value << other.n) | other.value, self.n + other.n)

    def u(self, pos: int, length: int) -> int:
        """Unsigned field of ``length`` bits at bit offset ``pos``."""
        if pos < 0 or pos + length > self.n:
            raise ValueError(f"bit field {pos}+{length} outside a {self.n}-bit message")
        return (self.value >> (self.n - pos - length)) & ((1 << length) - 1)

    def s(self, pos: int, length: int) -> int:
        """Two's-complement signed field."""
        v = self.u(pos, length)
        return v - (1 << length) if v >> (length - 1) else v

    def sm(self, pos: int, length: int) -> int:
        """Sign-magnitude field (GLONASS): top bit is the sign."""
        v = self.u(pos, length)
        mag = v & ((1 << (length - 1)) - 1)
        return -mag if v >> (length - 1) else mag

    def cat_u(self, *fields: tuple[int, int]) -> int:
        """Unsigned value of several (pos, length) pieces, most significant first."""
        v = 0
        for pos, length in fields:
            v = (v << length) | self.u(pos, length)
        return v

    def cat_s(self, *fields: tuple[int, int]) -> int:
        """Two's-complement value of several (pos, length) pieces, most significant first."""
        total = sum(length for _, length in fields)
        v = self.cat_u(*fields)
        return v - (1 << total) if v >> (total - 1) else v

    def to_bytes(self, pad_front: int = 0) -> bytes:
        """Big-endian bytes with ``pad_front`` zero bits prepended and zero bits appended to a
        byte boundary."""
        n = self.n + pad_front
        tail = (-n) % 8
        return (self.value << tail).to_bytes((n + tail) // 8, "big")


def gps_parity_ok(word: int, prev: int) -> bool:
    """IS-GPS-200 20.3.5.2 parity of one 30-bit LNAV word (``word`` right-aligned, bit 29 = d1).

    ``prev`` is the previous 30-bit word; its two last bits are D29*, D30*. The data bits in
    ``word`` are as transmitted, i.e. complemented when D30* = 1.
    """
    d29s = (prev >> 1) & 1
    d30s = prev & 1
    data = (word >> 6) & 0xFFFFFF
    if d30s:
        data ^= 0xFFFFFF
    return gps_parity(data, d29s, d30s) == word & 0x3F


# Bit masks over d1..d24 (d1 = bit 23) of the six parity equations, IS-GPS-200 Table 20-XIV.
_GPS_PARITY_MASKS = (
    (0, 0b111011000111110011010010),
    (1, 0b011101100011111001101001),
    (0, 0b101110110001111100110100),
    (1, 0b010111011000111110011010),
    (1, 0b101011101100011111001101),
    (0, 0b001011011110101000100111),
)


def gps_parity(data24: int, d29s: int, d30s: int) -> int:
    """The six parity bits D25..D30 of 24 source data bits ``data24`` (d1 = bit 23)."""
    p = 0
    for star, mask in _GPS_PARITY_MASKS:
        bit = (d30s if star else d29s) ^ (bin(data24 & mask).count("1") & 1)
        p = (p << 1) | bit
    return p


def _bch_syndrome(code15: int) -> int:
    """Remainder of a 15-bit BCH(15,11) codeword modulo g(x) = x^4 + x + 1."""
    r = code15
    for i in range(14, 3, -1):
        if r >> i & 1:
            r ^= 0b10011 << (i - 4)
    return r & 0xF


# Syndrome of a single error at each bit position -> the bit to flip (BCH(15,11) corrects one).
_BCH_FIX = {_bch_syndrome(1 << i): i for i in range(15)}


def bch15_decode(code15: int) -> tuple[int, bool]:
    """Check and correct one BeiDou BCH(15,11) codeword (11 info bits then 4 parity bits).

    Returns (11 info bits, corrected). A codeword with more than one error cannot be told from one
    with a single error: that is the code's limit, and the caller's consistency checks (subframe
    id, SOW sequence, toe = toc) are the second line of defence.
    """
    syn = _bch_syndrome(code15)
    corrected = False
    if syn:
        code15 ^= 1 << _BCH_FIX[syn]
        corrected = True
    return code15 >> 4, corrected


# GLONASS ICD 4.7: check bit k (k = 1..7) covers the data bits b9..b85 whose Hamming position has
# bit k-1 set; positions are assigned to b9..b85 skipping the powers of two.
def _glonass_hamming_groups() -> list[list[int]]:
    data_positions = []
    pos = 3
    for _ in range(77):
        while pos & (pos - 1) == 0:
            pos += 1
        data_positions.append(pos)
        pos += 1
    # data_positions[j] is the Hamming position of string bit b(9 + j)
    groups = []
    for k in range(7):
        groups.append([9 + j for j, hp in enumerate(data_positions) if hp >> k & 1])
    return groups


_GLO_GROUPS = _glonass_hamming_groups()


def glonass_string_ok(bits85: int) -> bool:
    """Hamming check of one 85-bit GLONASS string (``bits85`` right-aligned, b1 = bit 0).

    b1..b8 are the check bits beta1..beta8 (beta8 is the overall parity). Single errors are
    detected (the ICD corrects them; we reject instead: a string is repeated every 30 s).
    """
    def b(i: int) -> int:
        return (bits85 >> (i - 1)) & 1

    for k, group in enumerate(_GLO_GROUPS):
        c = b(k + 1)
        for i in group:
            c ^= b(i)
        if c:
            return False
    total = 0
    for i in range(1, 86):
        total ^= b(i)
    return total == 0
