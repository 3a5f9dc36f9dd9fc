"""UBX frames written from the project's observation model: RXM-RAWX and MON-VER.

The inverse of :mod:`gnss.io.ubx` for what a u-blox receiver logs: the simulator makes u-blox logs
with it (a base log holding the receiver's RAWX next to its own RTCM output), and tests feed
them through the same reader as real files. Layouts as in the u-blox M8/F9 interface
descriptions; RAWX is packed with ``struct`` for the same reason the decoder unpacks it by
hand (numeric gnssId/sigId, which pyubx2 turns into names).
"""

from __future__ import annotations

import math
import struct

from gnss.io.crc import ubx_checksum
from gnss.io.ubx import GNSS_ID, SIGNAL_CODE, _LOCK_MAX_MS
from gnss.obs import LLI_HALF_CYCLE, Epoch

_SYS_GNSS = {v: k for k, v in GNSS_ID.items()}
# RINEX code -> sigId per gnssId: the first u-blox signal mapped to the code
_SIG_ID: dict[tuple[int, str], int] = {}
for (_g, _s), _c in sorted(SIGNAL_CODE.items()):
    _SIG_ID.setdefault((_g, _c), _s)


def ubx_frame(cls: int, msg_id: int, payload: bytes) -> bytes:
    """A complete UBX frame (sync, class, id, length, payload, Fletcher checksum)."""
    body = bytes([cls, msg_id]) + struct.pack("<H", len(payload)) + payload
    ck_a, ck_b = ubx_checksum(body, 0, len(body))
    return b"\xb5\x62" + body + bytes([ck_a, ck_b])


def _sv_id(sat: str) -> int:
    """u-blox svId of a RINEX satellite name (SBAS PRN 120.. is written as S20..)."""
    prn = int(sat[1:])
    return prn + 100 if sat[0] == "S" else prn


def _std_index(value: float, lsb: float, log2: bool, unknown: int) -> int:
    """The 4-bit RAWX standard-deviation index of ``value`` (0.01 * 2^n m for code, 0.004 n
    cycles for phase, 0.002 * 2^n Hz for Doppler); ``unknown`` when not given (a typical
    good-signal value: readers drop phases whose index is large)."""
    if not (math.isfinite(value) and value > 0):
        return unknown
    n = math.log2(value / lsb) if log2 else value / lsb
    return min(max(int(round(n)), 0), 15)


def encode_rawx(epoch: Epoch, leap_s: int = 18, version: int = 1) -> bytes:
    """RXM-RAWX of ``epoch``: pseudorange [m], phase [cycles], Doppler [Hz, positive
    approaching, as RINEX and u-blox], lock time (ms, saturating at 64.5 s), C/N0 and the
    tracking flags (half-cycle valid unless the signal carries LLI_HALF_CYCLE). Signals
    without a u-blox signal id are left out. ``version`` 0 (M8) writes sigId 0."""
    meas = []
    for sat, so in sorted(epoch.sats.items()):
        g = _SYS_GNSS.get(sat[0])
        if g is None:
            continue
        sv = _sv_id(sat)
        for code, sig in sorted(so.signals.items()):
            sid = _SIG_ID.get((g, code))
            if sid is None:
                continue
            pr_ok, cp_ok = math.isfinite(sig.pr), math.isfinite(sig.cp)
            if not (pr_ok or cp_ok):
                continue
            trk = (1 if pr_ok else 0) | (2 if cp_ok else 0)
            if cp_ok and not sig.lli & LLI_HALF_CYCLE:
                trk |= 4
            lock = sig.lock_s * 1000.0 if math.isfinite(sig.lock_s) else 0.0
            freq = (so.glo_fcn + 7) if sat[0] == "R" and so.glo_fcn is not None else 0
            cno = int(round(sig.cn0)) if math.isfinite(sig.cn0) else 0
            meas.append(struct.pack(
                "<ddfBBBBHBBBBBx", sig.pr if pr_ok else 0.0, sig.cp if cp_ok else 0.0,
                sig.dop if math.isfinite(sig.dop) else 0.0, g, sv, sid if version else 0, freq,
                min(int(lock), _LOCK_MAX_MS), min(max(cno, 0), 255),
                _std_index(sig.pr_std, 0.01, True, 5), _std_index(sig.cp_std, 0.004, False, 2),
                _std_index(sig.dop_std, 0.002, True, 4), trk))
    if len(meas) > 255:
        raise ValueError(f"RXM-RAWX of {epoch.time.iso()}: {len(meas)} measurements, more "
                         "than numMeas (255) can count")
    rec_stat = 0x01 | (0x02 if epoch.flag == 1 else 0)   # leap seconds known; clock reset
    head = struct.pack("<dHbBBB2x", epoch.time.tow, epoch.time.week, leap_s, len(meas),
                       rec_stat, version)
    return ubx_frame(0x02, 0x15, head + b"".join(meas))


def encode_mon_ver(sw_version: str, hw_version: str, extensions=()) -> bytes:
    """MON-VER: software version (30 chars), hardware version (10) and extension strings
    (30 each, e.g. ``"FWVER=HPG 1.13"``, ``"MOD=NEO-M8P-2"``)."""
    def field(s: str, n: int) -> bytes:
        b = s.encode("ascii")[:n - 1]
        return b + b"\0" * (n - len(b))

    payload = field(sw_version, 30) + field(hw_version, 10) + b"".join(
        field(e, 30) for e in extensions)
    return ubx_frame(0x0A, 0x04, payload)
