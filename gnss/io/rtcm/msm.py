"""RTCM3 Multiple Signal Messages (MSM4/5/6/7 of GPS, GLONASS, Galileo, SBAS, QZSS, BeiDou).

Why not pyrtcm for MSM: it decodes every cell field through Python attribute machinery, which
makes it the bottleneck of reading a day of 1 Hz MSM7 (see benchmarks/ingest.py); the cell
fields are fixed-width bit columns that numpy extracts in a few vector operations. pyrtcm is
still used for the rarer message types, and the tests check our MSM values against it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from gnss.obs import CLIGHT

RANGE_MS = CLIGHT * 1e-3  # metres per millisecond of range

# message number -> (system, MSM type)
MSM_SYSTEMS = {107: "G", 108: "R", 109: "E", 110: "S", 111: "J", 112: "C", 113: "I"}


def msm_kind(msg_no: int) -> tuple[str, int] | None:
    sys = MSM_SYSTEMS.get(msg_no // 10)
    t = msg_no % 10
    if sys is None or not 1 <= t <= 7:
        return None
    return sys, t


# DF395 signal id (1..32) -> RINEX 3 signal code, per RTCM 10403.3 tables 3.5-91 ff.
def _sig(table: dict[int, str]) -> list[str]:
    return [table.get(i, "") for i in range(1, 33)]


SIGNAL_CODES = {
    "G": _sig({2: "1C", 3: "1P", 4: "1W", 8: "2C", 9: "2P", 10: "2W", 15: "2S", 16: "2L", 17: "2X",
               22: "5I", 23: "5Q", 24: "5X", 30: "1S", 31: "1L", 32: "1X"}),
    "R": _sig({2: "1C", 3: "1P", 8: "2C", 9: "2P"}),
    "E": _sig({2: "1C", 3: "1A", 4: "1B", 5: "1X", 6: "1Z", 8: "6C", 9: "6A", 10: "6B", 11: "6X",
               12: "6Z", 14: "7I", 15: "7Q", 16: "7X", 18: "8I", 19: "8Q", 20: "8X", 22: "5I",
               23: "5Q", 24: "5X"}),
    "S": _sig({2: "1C", 22: "5I", 23: "5Q", 24: "5X"}),
    "J": _sig({2: "1C", 9: "6S", 10: "6L", 11: "6X", 15: "2S", 16: "2L", 17: "2X", 22: "5I",
               23: "5Q", 24: "5X", 30: "1S", 31: "1L", 32: "1X"}),
    "C": _sig({2: "2I", 3: "2Q", 4: "2X", 8: "6I", 9: "6Q", 10: "6X", 14: "7I", 15: "7Q", 16: "7X",
               22: "5D", 23: "5P", 24: "5X", 25: "7D", 30: "1D", 31: "1P", 32: "1X"}),
    "I": _sig({22: "5A"}),
}

# MSM satellite id (1..64) -> RINEX PRN number
PRN_OFFSET = {"G": 0, "R": 0, "E": 0, "C": 0, "I": 0, "J": 0, "S": 19}  # S: 120 + i - 1 - 100


@dataclass(slots=True)
class MsmMessage:
    """One decoded MSM: header and per-cell observables in physical units.

    Per satellite arrays (length nsat): ``prn``, ``ext`` (extended info, GLONASS FCN + 7, or -1),
    ``rough_m`` rough range [m] (NaN invalid), ``rough_rate`` [m/s] (NaN if absent/invalid).
    Per cell arrays (length ncell, ordered satellite-major as in the message): ``cell_sat``
    (index into the satellite arrays), ``cell_code`` (RINEX code, "" if unknown), ``pr_m``,
    ``phase_m`` (phase range [m], to be divided by the wavelength), ``rate_mps`` phase-range
    rate [m/s], ``lock_ms`` minimum lock time [ms], ``lock_hi_ms`` the next indicator level
    (the lock time is below it; inf when saturated), ``half`` half-cycle ambiguity flag,
    ``cn0`` [dB-Hz] (NaN if not given). ``epoch_raw``: the 30-bit epoch time field as sent
    (GPS/GAL/QZS/SBAS/NavIC/BDS: ms of week in the system time; GLONASS: dow<<27 | tod_ms).
    """

    system: str
    msm: int
    station_id: int
    epoch_raw: int
    multiple: bool
    iods: int
    clock_steering: int
    external_clock: int
    prn: np.ndarray
    ext: np.ndarray
    rough_m: np.ndarray
    rough_rate: np.ndarray
    cell_sat: np.ndarray
    cell_code: list[str]
    pr_m: np.ndarray
    phase_m: np.ndarray
    rate_mps: np.ndarray
    lock_ms: np.ndarray
    lock_hi_ms: np.ndarray
    half: np.ndarray
    cn0: np.ndarray


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@lru_cache(maxsize=256)
def _bits_layout(fields: tuple[tuple[int, int, bool], ...]):
    """(per-bit weights, start of every value, sign bit of every value (0: unsigned), total
    bits) of consecutive MSB-first bit fields ``fields`` = ((width, count, signed), ...)."""
    widths = np.repeat(np.array([w for w, _, _ in fields], dtype=np.int64),
                       [n for _, n, _ in fields])
    starts = np.cumsum(widths) - widths
    total = int(widths.sum())
    left = np.repeat(starts + widths - 1, widths) - np.arange(total)  # bits after it in its value
    sign = np.repeat(np.array([1 << (w - 1) if s else 0 for w, _, s in fields], dtype=np.int64),
                     [n for _, n, _ in fields])
    return (_frozen(np.left_shift(1, left, dtype=np.int64)), _frozen(starts), _frozen(sign),
            total)


def _values(bits: np.ndarray, start: int, layout) -> np.ndarray:
    """Every value of a :func:`_bits_layout` from bit ``start`` of ``bits`` (one 0/1 uint8 per
    bit), in one multiply and one ``add.reduceat``; two's complement where signed (v - 2 (v &
    sign bit)). Why not the compiled bit loop used before: loading numba costs 0.5-1 s of CPU in
    every process that reads a log (issue 22, benchmarks/startup.py)."""
    weights, starts, sign, total = layout
    if not total:
        return np.zeros(0, dtype=np.int64)
    vals = np.add.reduceat(bits[start:start + total] * weights, starts)
    vals -= (vals & sign) << 1
    return vals


def _fields(bits: np.ndarray, start: int, fields: tuple[tuple[int, int, bool], ...]) -> list[np.ndarray]:
    """Consecutive MSB-first bit fields from bit ``start`` of ``bits`` (one 0/1 uint8 per bit):
    ``fields`` = ((width, count, signed), ...) -> one int64 array of ``count`` values per entry
    (two's complement where ``signed``)."""
    vals = _values(bits, start, _bits_layout(fields))
    out, k = [], 0
    for _, count, _ in fields:
        out.append(vals[k:k + count])
        k += count
    return out


class _Layout:
    """Everything of an MSM that follows from its message number and masks alone: the cells,
    their signal codes and the bit layout of the satellite and cell data. Few mask sets occur
    (they change as satellites rise and set and signals come and go) and each is met hundreds of
    times, so it is built once (``_msm_layout``). The arrays are shared by every message of the
    layout and read-only."""

    __slots__ = ("nsat", "ncell", "end", "prn", "cell_sat", "cell_code", "bits", "offsets",
                 "cell_sat2", "scale2", "bad2", "no_ext", "no_rate_sat", "no_rate_cell")


@lru_cache(maxsize=256)  # ~40 in STR17's or STR24's 19 minutes; a weights array is <= 40 kB
def _msm_layout(msg_no: int, sat_mask: int, sig_mask: int, cell_mask: int) -> _Layout:
    sys, mtype = msm_kind(msg_no)
    sats = [i + 1 for i in range(64) if sat_mask & (1 << (63 - i))]
    sigs = [i + 1 for i in range(32) if sig_mask & (1 << (31 - i))]
    nsat, nsig = len(sats), len(sigs)
    ncm = nsat * nsig
    cells = [i for i in range(ncm) if cell_mask & (1 << (ncm - 1 - i))]
    ncell = len(cells)
    full = mtype in (5, 7)  # MSM5/7: extended info, rough and fine phase-range rates
    wpr, wph, wlk, wcn = (15, 22, 4, 6) if mtype in (4, 5) else (20, 24, 10, 10)
    # (width, count, signed) of the consecutive fields after the cell mask
    fields = (((8, nsat, False),) + (((4, nsat, False),) if full else ()) + ((10, nsat, False),)
              + (((14, nsat, True),) if full else ())
              + ((wpr, ncell, True), (wph, ncell, True), (wlk, ncell, False), (1, ncell, False),
                 (wcn, ncell, False)) + (((15, ncell, True),) if full else ()))
    L = _Layout()
    L.nsat, L.ncell = nsat, ncell
    L.bits = _bits_layout(fields)
    L.end = 169 + ncm + L.bits[3]
    offsets, k = [], 0
    for _, n, _ in fields:
        offsets.append(k)
        k += n
    L.offsets = tuple(offsets)
    cell_sat = np.array([c // nsig for c in cells], dtype=np.intp)
    L.cell_sat = _frozen(cell_sat)
    codes = SIGNAL_CODES[sys]
    L.cell_code = tuple(codes[sigs[c % nsig] - 1] for c in cells)
    L.prn = _frozen(np.array(sats, dtype=np.int64) + PRN_OFFSET[sys])
    # fine pseudorange and fine phase range are adjacent: scaled in one pass
    pr_scale, ph_scale = (2.0 ** -24, 2.0 ** -29) if mtype in (4, 5) else (2.0 ** -29, 2.0 ** -31)
    L.cell_sat2 = _frozen(np.concatenate([cell_sat, cell_sat]))
    L.scale2 = _frozen(np.repeat([pr_scale, ph_scale], ncell))
    L.bad2 = _frozen(np.repeat(np.array([-(1 << (wpr - 1)), -(1 << (wph - 1))], dtype=np.int64),
                               ncell))
    L.no_ext = _frozen(np.full(nsat, -1, dtype=np.int64))
    L.no_rate_sat = _frozen(np.full(nsat, np.nan))
    L.no_rate_cell = _frozen(np.full(ncell, np.nan))
    return L


def _lock_ext_table() -> np.ndarray:
    """DF407 extended lock time indicator -> minimum lock time [ms] (RTCM 10403.3 table 3.5-76):
    0..63 -> i; band k (k = 1..20, indices 64+32(k-1) .. +31) -> 2^k i - off_k, with off_k chosen
    so the bands join; 704 and above (704 itself = 67108864 ms) saturate."""
    t = np.zeros(1024, dtype=np.int64)
    t[:64] = np.arange(64)
    off = 0
    for k in range(1, 21):
        lo = 64 + 32 * (k - 1)
        off = 2 ** (k - 1) * lo + off
        i = np.arange(lo, lo + 32)
        t[lo:lo + 32] = 2 ** k * i - off
    t[704:] = 67108864
    return t


_LOCK_EXT_MS = _lock_ext_table()
_LOCK_EXT_HI_MS = np.append(_LOCK_EXT_MS[1:], np.inf).astype(float)
_LOCK_EXT_HI_MS[704:] = np.inf
_LOCK_IND_MS = np.array([0, 32, 64, 128, 256, 512, 1024, 2048, 4096, 8192, 16384, 32768, 65536,
                         131072, 262144, 524288], dtype=np.int64)
_LOCK_IND_HI_MS = np.append(_LOCK_IND_MS[1:], np.inf).astype(float)
# C/N0 [dB-Hz] by indicator, 0 = not given: MSM4/5 DF403 (1 dB-Hz), MSM6/7 DF408 (1/16 dB-Hz)
_CN0_DB = np.append(np.nan, np.arange(1, 64, dtype=np.int64).astype(float))
_CN0_FINE_DB = np.append(np.nan, np.arange(1, 1024, dtype=np.int64) * 0.0625)


def decode_msm(payload: bytes) -> MsmMessage:
    """Decode an MSM payload (the bytes between the RTCM3 header and CRC).

    Raises ValueError naming the field if the message is shorter than its masks require.
    """
    msg_no = (payload[0] << 4) | (payload[1] >> 4)
    kind = msm_kind(msg_no)
    if kind is None:
        raise ValueError(f"message {msg_no} is not an MSM")
    sys, mtype = kind
    if mtype < 4:
        raise ValueError(f"MSM{mtype} (message {msg_no}) carries no full observables; unsupported")
    nbits = len(payload) * 8
    if nbits < 169:
        raise ValueError(f"message {msg_no}: {nbits} bits, shorter than the MSM header")
    v = int.from_bytes(payload, "big")

    def u(pos: int, w: int) -> int:
        return (v >> (nbits - pos - w)) & ((1 << w) - 1)

    sat_mask = u(73, 64)
    sig_mask = u(137, 32)
    ncm = sat_mask.bit_count() * sig_mask.bit_count()
    if ncm > 64:
        raise ValueError(f"message {msg_no}: {sat_mask.bit_count()} satellites x "
                         f"{sig_mask.bit_count()} signals exceeds 64 cells")
    if 169 + ncm > nbits:
        raise ValueError(f"message {msg_no}: truncated in the cell mask (DF396)")
    L = _msm_layout(msg_no, sat_mask, sig_mask, u(169, ncm))
    nsat, ncell = L.nsat, L.ncell
    if L.end > nbits:
        raise ValueError(f"message {msg_no}: {nbits} bits, {L.end} required "
                         f"by {nsat} satellites / {ncell} cells")

    bits = np.unpackbits(np.frombuffer(payload, dtype=np.uint8, count=(L.end + 7) >> 3))
    vals = _values(bits, 169 + ncm, L.bits)  # every field after the cell mask
    o = L.offsets
    full = mtype in (5, 7)  # MSM5/7: extended info, rough and fine phase-range rates
    rough_int = vals[o[0]:o[0] + nsat]
    if full:
        ext = vals[o[1]:o[1] + nsat]
        rough_mod = vals[o[2]:o[2] + nsat]
        rr = vals[o[3]:o[3] + nsat]
        rough_rate = np.where(rr == -8192, np.nan, rr.astype(float))
        o = o[4:]
    else:
        ext, rough_mod, rough_rate = L.no_ext, vals[o[1]:o[1] + nsat], L.no_rate_sat
        o = o[2:]
    rough_ms = np.where(rough_int == 255, np.nan, rough_int + rough_mod / 1024.0)
    fine = vals[o[0]:o[0] + 2 * ncell]  # fine pseudorange, fine phase range
    both = (rough_ms[L.cell_sat2] + fine * L.scale2) * RANGE_MS
    both[fine == L.bad2] = np.nan
    pr_m, phase_m = both[:ncell], both[ncell:]
    lock = vals[o[2]:o[2] + ncell]
    half = vals[o[3]:o[3] + ncell].astype(bool)
    cnr = vals[o[4]:o[4] + ncell]
    if mtype in (4, 5):
        lock_ms = _LOCK_IND_MS[lock]
        lock_hi = _LOCK_IND_HI_MS[lock]
        cn0 = _CN0_DB[cnr]
    else:
        lock_ms = _LOCK_EXT_MS[lock]
        lock_hi = _LOCK_EXT_HI_MS[lock]
        cn0 = _CN0_FINE_DB[cnr]
    if full:
        frr = vals[o[5]:o[5] + ncell]
        rate = np.where(frr == -16384, np.nan, rough_rate[L.cell_sat] + frr * 1e-4)
    else:
        rate = L.no_rate_cell

    return MsmMessage(sys, mtype, u(12, 12), u(24, 30), bool(u(54, 1)), u(55, 3), u(65, 2),
                      u(67, 2), L.prn, ext, rough_ms * RANGE_MS, rough_rate, L.cell_sat,
                      list(L.cell_code), pr_m, phase_m, rate, lock_ms, lock_hi, half, cn0)
