"""RTCM3 Multiple Signal Messages (MSM4/5/6/7 of GPS, GLONASS, Galileo, SBAS, QZSS, BeiDou).

Why not pyrtcm for MSM: it decodes every cell field through Python attribute machinery, which
makes it the bottleneck of reading a day of 1 Hz MSM7 (see benchmarks/ingest.py); the cell
fields are fixed-width bit columns that numpy extracts in a few vector operations. pyrtcm is
still used for the rarer message types, and the tests check our MSM values against it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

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
_LOCK_EXT_MS_F = _LOCK_EXT_MS.astype(float)
_LOCK_IND_MS_F = _LOCK_IND_MS.astype(float)


@njit(cache=True, nogil=True)
def _field(buf, pos, width):  # pragma: no cover - compiled
    """Unsigned ``width``-bit field (width <= 32) at bit ``pos`` of ``buf``, MSB first."""
    end = (pos + width + 7) >> 3
    v = 0
    for k in range(pos >> 3, end):
        v = (v << 8) | buf[k]
    return (v >> (end * 8 - pos - width)) & ((1 << width) - 1)


@njit(cache=True, nogil=True)
def _signed(v, width):  # pragma: no cover - compiled
    return v - (1 << width) if v >= (1 << (width - 1)) else v


@njit(cache=True, nogil=True)
def _msm_body(buf, mtype, lock_ms_t, lock_hi_t):  # pragma: no cover - compiled
    """Masks and every satellite and cell field of an MSM4-7 payload (uint8) in physical
    units, packed into few arrays (each array handed back to Python costs ~0.6 us):
    ``info`` = [error, nsat, nsig, ncell, bits required] (error 0 ok, 1 more than 64 cells,
    2 truncated in the cell mask, 3 truncated in the data fields); ``ints`` = satellite ids,
    signal ids, extended info per satellite (-1 without), cell satellite index, cell signal
    index; ``satf`` rows rough range [m], rough rate [m/s]; ``cellf`` rows pseudorange [m],
    phase range [m], phase-range rate [m/s], lock [ms], next lock level [ms], half-cycle
    flag, C/N0 [dB-Hz] (NaN: not valid / not given)."""
    nbits = buf.size * 8
    info = np.zeros(5, np.int64)
    ints = np.empty(64 + 32 + 64 + 64 + 64, np.int64)
    nsat = 0
    for i in range(64):
        if _field(buf, 73 + i, 1):
            ints[nsat] = i + 1
            nsat += 1
    nsig = 0
    for i in range(32):
        if _field(buf, 137 + i, 1):
            ints[nsat + nsig] = i + 1
            nsig += 1
    info[1] = nsat
    info[2] = nsig
    if nsat * nsig > 64:
        info[0] = 1
        return info, ints[:0], np.zeros((2, 0)), np.zeros((7, 0))
    pos = 169
    if pos + nsat * nsig > nbits:
        info[0] = 2
        return info, ints[:0], np.zeros((2, 0)), np.zeros((7, 0))
    o_ext = nsat + nsig
    o_cs = o_ext + nsat
    ncell = 0
    for i in range(nsat):
        for j in range(nsig):
            if _field(buf, pos, 1):
                ints[o_cs + ncell] = i
                ints[o_cs + nsat * nsig + ncell] = j
                ncell += 1
            pos += 1
    info[3] = ncell
    o_cg = o_cs + ncell
    ints[o_cg:o_cg + ncell] = ints[o_cs + nsat * nsig:o_cs + nsat * nsig + ncell]
    full = mtype == 5 or mtype == 7       # extended info, rough and fine range rates
    hi_res = mtype >= 6
    sat_bits = nsat * (8 + (4 if full else 0) + 10 + (14 if full else 0))
    if hi_res:
        wpr, wph, wlk, wcn = 20, 24, 10, 10
    else:
        wpr, wph, wlk, wcn = 15, 22, 4, 6
    cell_bits = ncell * (wpr + wph + wlk + 1 + wcn + (15 if full else 0))
    if pos + sat_bits + cell_bits > nbits:
        info[0] = 3
        info[4] = pos + sat_bits + cell_bits
        return info, ints[:0], np.zeros((2, 0)), np.zeros((7, 0))
    satf = np.full((2, nsat), np.nan)
    for i in range(nsat):
        v = _field(buf, pos + 8 * i, 8)
        satf[0, i] = np.nan if v == 255 else v
        ints[o_ext + i] = -1
    pos += 8 * nsat
    if full:
        for i in range(nsat):
            ints[o_ext + i] = _field(buf, pos + 4 * i, 4)
        pos += 4 * nsat
    for i in range(nsat):
        satf[0, i] = satf[0, i] + _field(buf, pos + 10 * i, 10) / 1024.0  # [ms]
    pos += 10 * nsat
    if full:
        for i in range(nsat):
            v = _signed(_field(buf, pos + 14 * i, 14), 14)
            satf[1, i] = np.nan if v == -8192 else float(v)
        pos += 14 * nsat
    pr_scale = 2.0 ** -29 if hi_res else 2.0 ** -24
    ph_scale = 2.0 ** -31 if hi_res else 2.0 ** -29
    cellf = np.full((7, ncell), np.nan)
    p_pr = pos
    p_ph = p_pr + wpr * ncell
    p_lk = p_ph + wph * ncell
    p_hf = p_lk + wlk * ncell
    p_cn = p_hf + ncell
    p_rr = p_cn + wcn * ncell
    for c in range(ncell):
        isat = ints[o_cs + c]
        r = satf[0, isat]
        v = _signed(_field(buf, p_pr + wpr * c, wpr), wpr)
        if v != -(1 << (wpr - 1)):
            cellf[0, c] = (r + v * pr_scale) * RANGE_MS
        v = _signed(_field(buf, p_ph + wph * c, wph), wph)
        if v != -(1 << (wph - 1)):
            cellf[1, c] = (r + v * ph_scale) * RANGE_MS
        if full:
            v = _signed(_field(buf, p_rr + 15 * c, 15), 15)
            if v != -16384:
                cellf[2, c] = satf[1, isat] + v * 1e-4
        v = _field(buf, p_lk + wlk * c, wlk)
        cellf[3, c] = lock_ms_t[v]
        cellf[4, c] = lock_hi_t[v]
        cellf[5, c] = _field(buf, p_hf + c, 1)
        v = _field(buf, p_cn + wcn * c, wcn)
        if v != 0:
            cellf[6, c] = v * 0.0625 if hi_res else float(v)
    for i in range(nsat):
        satf[0, i] *= RANGE_MS
    return info, ints[:o_cg + ncell], satf, cellf


def decode_msm(payload: bytes) -> MsmMessage:
    """Decode an MSM payload (the bytes between the RTCM3 header and CRC).

    Raises ValueError naming the field if the message is shorter than its masks require.
    Why one compiled pass over the bits: the masks and ten cell columns extracted column by
    column (numpy, then one compiled call each) left the per-call overhead as most of the
    cost of reading a live epoch; one pass is ~6x faster."""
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
    head = int.from_bytes(payload[:9], "big")  # the 72 bits up to the satellite mask
    station = (head >> 48) & 0xFFF
    epoch_raw = (head >> 18) & 0x3FFFFFFF
    multiple = bool((head >> 17) & 1)
    iods = (head >> 14) & 7
    clk_steer = (head >> 5) & 3
    ext_clk = (head >> 3) & 3
    tables = (_LOCK_EXT_MS_F, _LOCK_EXT_HI_MS) if mtype >= 6 else (_LOCK_IND_MS_F, _LOCK_IND_HI_MS)
    info, ints, satf, cellf = _msm_body(np.frombuffer(payload, dtype=np.uint8), mtype, *tables)
    err, nsat, nsig, ncell, need = info.tolist()
    if err == 1:
        raise ValueError(f"message {msg_no}: {nsat} satellites x {nsig} signals exceeds 64 cells")
    if err == 2:
        raise ValueError(f"message {msg_no}: truncated in the cell mask (DF396)")
    if err == 3:
        raise ValueError(f"message {msg_no}: {nbits} bits, {need} required by "
                         f"{nsat} satellites / {ncell} cells")
    o = nsat + nsig
    sats, sigs, ext = ints[:nsat], ints[nsat:o], ints[o:o + nsat]
    cell_sat, cell_sig = ints[o + nsat:o + nsat + ncell], ints[o + nsat + ncell:]
    codes = SIGNAL_CODES[sys]
    sig_codes = [codes[j - 1] for j in sigs.tolist()]
    cell_code = [sig_codes[j] for j in cell_sig.tolist()]
    prn = sats + PRN_OFFSET[sys]
    return MsmMessage(sys, mtype, station, epoch_raw, multiple, iods, clk_steer, ext_clk, prn, ext,
                      satf[0], satf[1], cell_sat, cell_code, cellf[0], cellf[1], cellf[2],
                      cellf[3], cellf[4], cellf[5] != 0.0, cellf[6])
