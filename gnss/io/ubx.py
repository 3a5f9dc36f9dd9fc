"""Stateful u-blox UBX decoder: RXM-RAWX observations, RXM-SFRBX navigation subframes, NAV-PVT
and NAV-RELPOSNED receiver solutions.

MON-VER (the receiver's type and firmware) becomes a :class:`ReceiverInfo`.
RXM-RAWX and RXM-SFRBX are unpacked here from their fixed binary layout (u-blox F9 interface
description) because pyubx2 replaces gnssId/sigId by display names, and the numeric ids are what
the signal mapping and the subframe decoders need; the tests check our RAWX values against
pyubx2's. NAV-PVT and NAV-RELPOSNED are decoded with pyubx2.
"""

from __future__ import annotations

import datetime as _dt
import math
import struct
from collections import Counter
from functools import lru_cache

import numpy as np
from pyubx2 import UBXReader

from gnss.io.events import ReceiverInfo, ReceiverPvt, RelPosNed
from gnss.io.slips import LockTracker, slipped_in
from gnss.obs import LLI_HALF_CYCLE, LLI_SLIP, Epoch, SignalObs, sat_name
from gnss.time import GPSTime

# u-blox gnssId -> RINEX system letter
GNSS_ID = {0: "G", 1: "S", 2: "E", 3: "C", 5: "J", 6: "R", 7: "I"}
# (gnssId, sigId) -> RINEX 3 signal code (u-blox F9 HPG 1.32 interface description, 1.5.4)
SIGNAL_CODE = {
    (0, 0): "1C", (0, 3): "2L", (0, 4): "2S", (0, 6): "5I", (0, 7): "5Q",
    (1, 0): "1C",
    (2, 0): "1C", (2, 1): "1B", (2, 3): "5I", (2, 4): "5Q", (2, 5): "7I", (2, 6): "7Q",
    (2, 8): "6B", (2, 9): "6C", (2, 10): "6A",
    (3, 0): "2I", (3, 1): "2I", (3, 2): "7I", (3, 3): "7I", (3, 4): "6I", (3, 10): "6I",
    (3, 5): "1P", (3, 6): "1D", (3, 7): "5P", (3, 8): "5D",
    (5, 0): "1C", (5, 1): "1Z", (5, 4): "2S", (5, 5): "2L", (5, 8): "5I", (5, 9): "5Q",
    (6, 0): "1C", (6, 2): "2C",
    (7, 0): "5A",
}

_RAWX_HDR = struct.Struct("<dHbBBB2x")
_RAWX_MEAS = np.dtype([("pr", "<f8"), ("cp", "<f8"), ("do", "<f4"), ("gnss", "u1"), ("sv", "u1"),
                       ("sig", "u1"), ("freq", "u1"), ("lock", "<u2"), ("cno", "u1"),
                       ("prstd", "u1"), ("cpstd", "u1"), ("dostd", "u1"), ("trk", "u1"),
                       ("res", "u1")])
_RAWX_REC = struct.Struct("<ddfBBBBHBBBBBB")  # _RAWX_MEAS as a struct format
_LOCK_MAX_MS = 64500  # RAWX lock time saturates here
# Carrier-phase rules of RTKLIB demo5's u-blox decoder (rtklibexplorer's findings on M8 and
# F9 logs, adopted so that our UBX reading and RINEX made by its convbin agree):
# phases with cpStdev index above 5 (Gen8: M8T/M8P) or 14 (Gen9: F9P, recognised by a sigId
# above 1) are not usable; index 15 is a slip; a change of the "half cycle subtracted" bit
# is a slip; BeiDou GEO phases are half a cycle off the MEO/IGSO ones.
_CPSTD_VALID = {8: 5, 9: 14}
_CPSTD_SLIP = 15
_BDS_GEO = set(range(1, 6)) | set(range(59, 64))


@lru_cache(maxsize=2048, typed=True)  # per RAWX measurement; a few hundred (gnssId, svId)
def ubx_sat(gnss_id: int, sv_id: int) -> str | None:
    """u-blox (gnssId, svId) -> RINEX satellite name, or None if not representable."""
    sys = GNSS_ID.get(gnss_id)
    if sys is None:
        return None
    if sys == "S":
        return sat_name("S", sv_id - 100) if 120 <= sv_id <= 158 else None
    if sys == "J":
        sv_id = sv_id - 192 if sv_id >= 193 else sv_id
        return sat_name("J", sv_id) if 1 <= sv_id <= 10 else None
    if sys == "R" and not 1 <= sv_id <= 32:
        return None  # 255: slot unknown
    return sat_name(sys, sv_id) if 1 <= sv_id <= 63 else None


@lru_cache(maxsize=4096)  # per RAWX measurement; a few hundred (gnssId, svId, sigId)
def _ubx_signal(gnss_id: int, sv_id: int, sig_id: int) -> tuple[str, str, bool, bool] | None:
    """(satellite, RINEX code, GLONASS?, BeiDou GEO?) of a RAWX measurement, None if unmapped."""
    sat = ubx_sat(gnss_id, sv_id)
    code = SIGNAL_CODE.get((gnss_id, sig_id))
    if sat is None or code is None:
        return None
    return sat, code, sat[0] == "R", sat[0] == "C" and int(sat[1:]) in _BDS_GEO


# RAWX standard deviations by their 4-bit index: pseudorange [m], carrier phase [cycles], Doppler [Hz]
_PR_STD = [0.01 * 2 ** k for k in range(16)]
_CP_STD = [0.004 * k for k in range(16)]
_DOP_STD = [0.002 * 2 ** k for k in range(16)]


def decode_rawx(payload: bytes) -> tuple[GPSTime, int, int, np.ndarray]:
    """(receive time GPST, leap seconds, recStat, measurement records) of an RXM-RAWX payload."""
    if len(payload) < 16:
        raise ValueError(f"RXM-RAWX payload {len(payload)} bytes, shorter than its 16-byte header")
    tow, week, leap, nmeas, rec_stat, _version = _RAWX_HDR.unpack_from(payload, 0)
    if len(payload) != 16 + 32 * nmeas:
        raise ValueError(f"RXM-RAWX length {len(payload)} does not match numMeas={nmeas}")
    if not (0 <= tow < 604800.5) or week == 0:
        raise ValueError(f"RXM-RAWX time not valid (week {week}, rcvTow {tow})")
    meas = np.frombuffer(payload, dtype=_RAWX_MEAS, count=nmeas, offset=16)
    return GPSTime(week, tow), leap, rec_stat, meas


def decode_sfrbx(payload: bytes) -> tuple[int, int, int, int, list[int]]:
    """(gnssId, svId, sigId, freqId, dwrd list) of an RXM-SFRBX payload."""
    if len(payload) < 8:
        raise ValueError(f"RXM-SFRBX payload {len(payload)} bytes, shorter than its header")
    gnss, sv, sig, freq, nwords = payload[0], payload[1], payload[2], payload[3], payload[4]
    if len(payload) != 8 + 4 * nwords:
        raise ValueError(f"RXM-SFRBX length {len(payload)} does not match numWords={nwords}")
    return gnss, sv, sig, freq, list(struct.unpack_from(f"<{nwords}I", payload, 8))


def decode_mon_ver(payload: bytes) -> ReceiverInfo:
    """MON-VER payload (30-byte software, 10-byte hardware, 30-byte extension strings) as a
    :class:`ReceiverInfo`; the type string is "u-blox MOD FWVER" where the extensions name
    them (``MOD=NEO-M8P-2``, ``FWVER=HPG 1.40``)."""
    if len(payload) < 40 or (len(payload) - 40) % 30:
        raise ValueError(f"MON-VER payload {len(payload)} bytes: expected 40 + 30 n")

    def text(b: bytes) -> str:
        return b.split(b"\0", 1)[0].decode("ascii", "replace").strip()

    sw, hw = text(payload[:30]), text(payload[30:40])
    ext = tuple(t for t in (text(payload[k:k + 30]) for k in range(40, len(payload), 30)) if t)
    kv = dict(e.split("=", 1) for e in ext if "=" in e)
    parts = [kv[k].strip() for k in ("MOD", "FWVER") if kv.get(k, "").strip()]
    receiver = "u-blox " + (" ".join(parts) if parts else sw)
    return ReceiverInfo(receiver, sw, hw, ext, "UBX MON-VER")


_DECODED = {(0x02, 0x15): "RXM-RAWX", (0x02, 0x13): "RXM-SFRBX", (0x01, 0x07): "NAV-PVT",
            (0x01, 0x3C): "NAV-RELPOSNED", (0x0A, 0x04): "MON-VER"}
# Measurement messages of older receivers that are counted by name but not decoded: a log of
# them has no epochs, and the problems must say why rather than leave "no epochs" unexplained.
NOT_DECODED = {(0x02, 0x10): ("RXM-RAW", "raw measurements of u-blox 5/6 (LEA-6T, NEO-6P); "
                                         "only RXM-RAWX (M8/F9) is decoded"),
               (0x02, 0x11): ("RXM-SFRB", "navigation subframes of u-blox 5/6; only RXM-SFRBX "
                                          "is decoded"),
               (0x03, 0x10): ("TRK-MEAS", "undocumented tracking data; only RXM-RAWX is decoded"),
               (0x03, 0x0F): ("TRK-SFRBX", "undocumented subframe data; only RXM-SFRBX is "
                                           "decoded")}


class UbxDecoder:
    """Turns verified UBX frames into Epochs, ephemerides/iono/UTC, ReceiverPvt, RelPosNed."""

    def __init__(self) -> None:
        self.counts: Counter = Counter()
        self.problems: list[tuple[int, str]] = []
        self.clock: GPSTime | None = None
        self._locks = LockTracker()
        self.generation = 8                       # 9 once a Gen9 signal id was seen
        self._halfc: dict[tuple[str, str], int] = {}
        self._slip_next: set[tuple[str, str]] = set()   # phase dropped on a slip: flag next
        self._nav = None
        self.nav_stats: Counter = Counter()

    def decode(self, frame: bytes, offset: int = 0) -> list:
        cls_id = (frame[2], frame[3])
        payload = frame[6:-2]
        name = _DECODED.get(cls_id)
        other = NOT_DECODED.get(cls_id)
        self.counts[name or (other[0] if other else f"UBX-{cls_id[0]:02X}-{cls_id[1]:02X}")] += 1
        try:
            if name == "RXM-RAWX":
                return [self._rawx(payload)]
            if name == "RXM-SFRBX":
                return self._sfrbx(payload)
            if name == "NAV-PVT":
                return [self._pvt(frame)]
            if name == "NAV-RELPOSNED":
                return [self._relpos(frame)]
            if name == "MON-VER":
                return [decode_mon_ver(payload)]
        except (ValueError, struct.error, AttributeError, TypeError) as exc:
            self.problems.append((offset, f"{name}: {exc}"))
        return []

    # ------------------------------------------------------------------------------------
    def _rawx(self, payload: bytes) -> Epoch:
        # Hot loop of UBX reading (one pass per measurement): locals, tables and the lock-time
        # state of a satellite fetched once per satellite on purpose.
        t, _leap, rec_stat, meas = decode_rawx(payload)
        self.clock = t
        ep = Epoch(t, flag=1 if rec_stat & 0x02 else 0, source="UBX RXM-RAWX")
        ts = t.seconds
        if self.generation == 8 and len(meas) and int(meas["sig"].max()) > 1:
            self.generation = 9
        cp_valid = _CPSTD_VALID[self.generation]
        counts, halfcs, slip_next = self.counts, self._halfc, self._slip_next
        signals_of = self._locks.signals
        add = ep.add
        last_sat, locks = None, {}
        # the records as tuples by struct: the same Python values as meas.tolist(), in a third
        # of its time
        for pr, cp, do, gnss, sv, sig, freq, lock, cno, prstd, cpstd, dostd, trk, _ in \
                _RAWX_REC.iter_unpack(memoryview(payload)[16:]):
            mapped = _ubx_signal(gnss, sv, sig)
            if mapped is None:
                counts["rawx_unmapped_signal"] += 1
                continue
            sat, code, glo, bds_geo = mapped
            if sat != last_sat:
                last_sat, locks = sat, signals_of((sat,))
            key = (sat, code)
            cp_ok = trk & 2
            std_idx = cpstd & 0x0F
            lock_s = lock * 1e-3
            hi = math.inf if lock >= _LOCK_MAX_MS else lock_s + 1e-3
            lli = LLI_SLIP if slipped_in(locks, code, ts, lock_s, hi) else 0
            halfc = 1 if trk & 8 else 0
            if halfcs.get(key, halfc) != halfc:
                lli |= LLI_SLIP
                counts["rawx_half_cycle_subtract_changed"] += 1
            halfcs[key] = halfc
            if std_idx >= _CPSTD_SLIP:
                slip_next.add(key)
            if cp_ok and (cp == -0.5 or std_idx > cp_valid):
                cp_ok = 0
                counts["rawx_phase_std_too_large"] += 1
            if cp_ok:
                if key in slip_next:
                    lli |= LLI_SLIP
                    slip_next.discard(key)
                if bds_geo:
                    cp += 0.5
                if not trk & 4:
                    lli |= LLI_HALF_CYCLE
            add(sat, SignalObs(code, pr if trk & 1 else math.nan, cp if cp_ok else math.nan, do,
                               float(cno) if cno else math.nan, lock_s, lli,
                               _PR_STD[prstd & 0x0F],
                               _CP_STD[std_idx] if cp_ok else math.nan,
                               _DOP_STD[dostd & 0x0F]),
                freq - 7 if glo else None)
        return ep

    def _sfrbx(self, payload: bytes) -> list:
        gnss, sv, sig, freq, words = decode_sfrbx(payload)
        if self._nav is None:
            from gnss.io.nav import SubframeDecoder

            self._nav = SubframeDecoder()
        return list(self._nav.feed(gnss, sv, sig, freq, words, self.clock))

    def _pvt(self, frame: bytes) -> ReceiverPvt:
        m = UBXReader.parse(frame)
        t = None
        if m.validDate and m.validTime:
            utc = _dt.datetime(m.year, m.month, m.day, m.hour, m.min, m.second) + \
                _dt.timedelta(microseconds=m.nano / 1000.0)
            t = GPSTime.from_utc(utc)
        return ReceiverPvt(t, float(m.lat), float(m.lon), m.height * 1e-3,
                           (m.velN * 1e-3, m.velE * 1e-3, m.velD * 1e-3), int(m.fixType),
                           int(m.carrSoln), int(m.numSV), m.hAcc * 1e-3, m.vAcc * 1e-3)

    def _relpos(self, frame: bytes) -> RelPosNed:
        m = UBXReader.parse(frame)
        # pyubx2 folds the 0.1 mm high-precision parts into relPos* [cm]; acc* are in mm
        ned = tuple(getattr(m, f"relPos{a}") * 1e-2 for a in "NED")
        acc = tuple(getattr(m, f"acc{a}") * 1e-3 for a in "NED")
        length = m.relPosLength * 1e-2
        return RelPosNed(self.clock, ned, acc, length, float(m.relPosHeading),
                         bool(m.carrSoln == 2), bool(m.relPosValid), bool(m.isMoving),
                         int(m.refStationID))
