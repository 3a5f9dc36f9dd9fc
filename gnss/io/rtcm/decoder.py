"""Stateful RTCM3 decoder: verified frames in, observation epochs / ephemerides / stations out.

Epoch assembly: MSMs of one epoch (same station and time) are merged; an epoch is complete when
a message arrives with the multiple-message bit cleared, when a message of a later time arrives
(a dropped last message), or at ``flush()``.

Dating: MSM times carry no week. The decoder keeps a clock (GPST) from, in order of arrival, the
time hint, 1013 system parameters, or the week of decoded ephemerides; MSMs that arrive before
any of these are held (bounded) and dated once the clock is known. A time that falls out of the
field's range or far from the clock is rejected with a reason, and does not move the clock.
"""

from __future__ import annotations

import math
import time as _time
from collections import Counter, deque
from functools import lru_cache

from pyrtcm import RTCMReader

from gnss.io.events import Problem, StationInfo
from gnss.io.nav.rtcm_eph import ephemeris_from_rtcm
from gnss.io.rtcm import legacy
from gnss.io.rtcm.msm import MsmMessage, decode_msm, msm_kind
from gnss.io.slips import LockTracker, slipped_in
from gnss.obs import (CLIGHT, LLI_HALF_CYCLE, LLI_SLIP, Epoch, SatObs, SignalObs,
                      carrier_frequency, sat_name)
from gnss.time import (BDT_GPST_OFFSET_S, SECONDS_IN_WEEK, GPSTime, glonass_tod_to_gpst,
                       resolve_tow)

MAX_UNDATED = 7200         # MSMs held while no week is known (about 20 min of 5-system 1 Hz)
MAX_EPH_WAIT = 300         # messages held for an exact date before trusting an ephemeris week
MAX_BACKWARD_S = 600.0     # an epoch this far before the clock is out of order
MAX_FORWARD_S = 86400.0    # or this far after it: a corrupt time field, not a data gap
_STATION_MSGS = {1005, 1006, 1007, 1008, 1033}
_EPH_MSGS = {1019, 1020, 1041, 1042, 1044, 1045, 1046}
_LEGACY_OBS = {1001, 1002, 1003, 1004, 1009, 1010, 1011, 1012}


def _parse(frame: bytes):
    """pyrtcm's message of a frame whose CRC the framer has verified (not again: pyrtcm's
    pure-Python CRC is a third of its time for a 1019 ephemeris)."""
    return RTCMReader.parse(bytes(frame), validate=0)


def _wavelength(sat: str, code: str, fcn: int | None) -> float:
    f = carrier_frequency(sat, code, fcn)
    return CLIGHT / f if f == f else math.nan


@lru_cache(maxsize=64)
def _wavelengths(system: str, fcn: int | None) -> dict[str, float]:
    """Wavelength [m] by signal code of a system (and GLONASS channel), filled as signals are
    met: one string-keyed lookup per MSM cell."""
    return {}


class RtcmDecoder:
    """Turns RTCM3 frames (bytes incl. header and CRC) into model objects."""

    def __init__(self, time_hint: GPSTime | None = None, epoch_timeout_s: float | None = None,
                 wall_clock=None) -> None:
        self.clock: GPSTime | None = time_hint
        # A hint or an ephemeris toe dates the stream only to within hours: good enough for the
        # week of a time-of-week, not for the day of a GLONASS time-of-day.
        self.clock_exact = False
        self.glo_fcn: dict[str, int] = {}
        self.counts: Counter = Counter()
        self.problems: list[Problem] = []
        self.stations: dict[int, StationInfo] = {}
        # Open epochs by (station, "msm" | "legacy"): a station sending both MSM and legacy
        # observations is two sources (their phases need not share integers), never merged.
        self._pending: dict[tuple[int, str], Epoch] = {}
        # Live streams: an epoch whose last MSM (multiple-message bit set) was followed by
        # nothing for epoch_timeout_s of wall time is closed by expire().
        self.epoch_timeout_s = epoch_timeout_s
        self._wall = wall_clock or _time.monotonic
        self._last_wall: dict[tuple[int, str], float] = {}
        self._undated: deque = deque()
        self._locks = LockTracker()
        self._bds_gpst: set[int] = set()
        self._seen: set[bytes] = set()
        # An ephemeris toe dates the stream only loosely: at a week's end its week number may
        # name the week of transmission while toe is in the next one. It is used only if no
        # exact source (1013, hint, UBX RAWX) shows up within MAX_EPH_WAIT held messages.
        self._eph_clock: GPSTime | None = None
        self._eph_held: list[tuple[bytes, int]] = []
        self.first_1013: GPSTime | None = None  # the stream's own exact date (gnss.io.time_hint checks a hint by it)

    # ------------------------------------------------------------------------------------
    def decode(self, frame: bytes, offset: int = 0) -> list:
        """Decode one verified RTCM3 frame; returns completed Epochs, ephemerides, StationInfo."""
        payload = frame[3:-3]
        msg_no = (payload[0] << 4) | (payload[1] >> 4)
        self.counts[msg_no] += 1
        kind = msm_kind(msg_no)
        try:
            if kind is not None and kind[1] >= 4:
                return self._submit(decode_msm(payload), offset)
            if kind is not None:
                self._problem(offset, f"MSM{kind[1]} ({msg_no}) has no full observables: skipped")
                return []
            if msg_no in _LEGACY_OBS:
                return self._submit(_parse(frame), offset)
            if msg_no == 1013:
                return self._on_1013(payload)
            if msg_no in _STATION_MSGS or msg_no in _EPH_MSGS:
                # Stations and ephemerides repeat every few seconds: parse each content once.
                key = bytes(payload)
                if key in self._seen:
                    return []
                self._seen.add(key)
                if msg_no in _EPH_MSGS and self.clock is None:
                    return self._hold_ephemeris(frame, offset)
                return self._on_pyrtcm(msg_no, frame, offset)
        except (ValueError, KeyError, AttributeError, TypeError, IndexError) as exc:
            self._problem(offset, f"message {msg_no} not decodable: {exc}")
        return []

    def external_time(self, t: GPSTime) -> list:
        """An exact GPST from another source in the same stream (UBX RAWX or NAV-PVT in a
        mixed base log): dates the MSMs held so far. Returns what that completes."""
        if self.clock_exact:
            return []
        self.clock, self.clock_exact = t, True
        return self._drain()

    def expire(self) -> list:
        """Close pending epochs that have waited longer than ``epoch_timeout_s`` (wall time)."""
        if self.epoch_timeout_s is None:
            return []
        now = self._wall()
        out = []
        for sid in [s for s, w in self._last_wall.items()
                    if s in self._pending and now - w > self.epoch_timeout_s]:
            self.counts["epoch_closed_by_timeout"] += 1
            out.append(self._pending.pop(sid))
        return out

    def flush(self) -> list:
        """End of data: close open epochs; observations still undated are reported."""
        if self.clock is None and self._eph_clock is not None:
            self.clock = self._eph_clock
            self.counts["dated_by_ephemeris"] += 1
        out = self._drain()
        if self._undated:
            self._problem(self._undated[0][1], f"{len(self._undated)} observation messages could "
                          "not be dated (no week known: give a time hint YYYY-MM-DD)")
            self._undated.clear()
        for sid in list(self._pending):
            out.append(self._pending.pop(sid))
        return out

    # ------------------------------------------------------------------------------------
    def _problem(self, offset: int, reason: str) -> None:
        self.problems.append(Problem(offset, reason))

    # Observation messages go through a FIFO so that those that arrive before the stream can be
    # dated keep their order once it can.
    def _submit(self, msg, offset: int) -> list:
        if len(self._undated) >= MAX_UNDATED:
            self._problem(self._undated.popleft()[1], "undated message dropped (no date known)")
        self._undated.append((msg, offset))
        if self.clock is None and self._eph_clock is not None and \
                len(self._undated) > MAX_EPH_WAIT:
            self.clock = self._eph_clock
            self.counts["dated_by_ephemeris"] += 1
        return self._drain()

    @staticmethod
    def _needs_day(msg) -> bool:
        """GLONASS times without a day of week can only be dated by an exact clock."""
        if isinstance(msg, MsmMessage):
            return msg.system == "R" and (msg.epoch_raw >> 27) >= 7
        return int(msg.identity) >= 1009

    def _hold_ephemeris(self, frame: bytes, offset: int) -> list:
        """Without a clock an ephemeris near a week's end may be dated a week wrong (its week
        number can be the week of transmission while toe lies in the next): keep the frame and
        decode it once the stream is dated; meanwhile its toe is a fallback date."""
        self._eph_held.append((frame, offset))
        if self._eph_clock is None:
            eph = ephemeris_from_rtcm(_parse(frame), None)
            if eph is not None and eph.sat[0] != "R":
                self._eph_clock = eph.toe
        return []

    def _drain(self) -> list:
        out: list = []
        if self.clock is not None and self._eph_held:
            held, self._eph_held = self._eph_held, []
            for frame, off in held:
                try:
                    out.extend(self._on_ephemeris(_parse(frame), off))
                except (ValueError, KeyError, AttributeError, TypeError, IndexError) as exc:
                    self._problem(off, f"ephemeris not decodable: {exc}")
        while self._undated and self.clock is not None:
            msg, off = self._undated[0]
            if not self.clock_exact and self._needs_day(msg):
                t = self._first_exact_time()
                if t is None:
                    break
                self.clock, self.clock_exact = t, True
            self._undated.popleft()
            if isinstance(msg, MsmMessage):
                out.extend(self._on_msm(msg, off))
            else:
                out.extend(self._on_legacy(msg, int(msg.identity), off))
        return out

    def _first_exact_time(self) -> GPSTime | None:
        for msg, _ in self._undated:
            if isinstance(msg, MsmMessage) and not self._needs_day(msg):
                t = self._msm_time(msg, None)
                if t is not None:
                    return t
        return None

    def _advance(self, t: GPSTime) -> None:
        if self.clock is None or not self.clock_exact or t - self.clock > 0:
            self.clock = t
        self.clock_exact = True

    def _msm_time(self, m: MsmMessage, offset: int | None) -> GPSTime | None:
        """Epoch time (GPST) of an MSM, or None (with a problem logged if ``offset`` is given)."""
        raw = m.epoch_raw
        why = None
        if m.system == "R":
            dow, tod_ms = raw >> 27, raw & ((1 << 27) - 1)
            if tod_ms >= 86401000:
                why = f"GLONASS MSM epoch time {tod_ms} ms out of range: rejected"
            else:
                t = glonass_tod_to_gpst(dow if dow < 7 else None, tod_ms * 1e-3, self.clock)
        else:
            tow_ms = raw
            if tow_ms >= 604800000:
                # Seen in STR17: BeiDou time written as GPST-14 s without the week wrap, i.e. a
                # negative 30-bit value. Read it as signed; the clock check below guards the rest.
                signed = tow_ms - (1 << 30)
                if -604800000 < signed < 0:
                    if offset is not None:
                        self.counts["msm_time_wrapped"] += 1
                    tow_ms = signed + 604800000
                else:
                    why = f"{m.system} MSM epoch time {raw} ms out of range: rejected"
            if why is None:
                tow = tow_ms * 1e-3 + (BDT_GPST_OFFSET_S if m.system == "C" else 0.0)
                t = resolve_tow(tow % SECONDS_IN_WEEK, self.clock)
        if why is None:
            dt = t - self.clock
            if self.clock_exact and (dt < -MAX_BACKWARD_S or dt > MAX_FORWARD_S):
                why = (f"{m.system} MSM epoch {t.iso()} is {dt:+.0f} s from the stream clock: "
                       "rejected")
        if why is not None:
            if offset is not None:
                self._problem(offset, why)
            return None
        return t

    def _on_msm(self, m: MsmMessage, offset: int) -> list:
        out: list = []
        t = self._msm_time(m, offset)
        if t is None:
            return out
        key = (m.station_id, "msm")
        ep = self._pending.get(key)
        if m.system == "C":
            t = self._bds_time_scale(m.station_id, t, ep)
        if ep is not None and abs(ep.time - t) > 1e-4:
            out.append(self._pending.pop(key))
            ep = None
        if ep is None:
            ep = self._pending[key] = Epoch(t, station_id=m.station_id, source=f"RTCM MSM{m.msm}")
        self._add_cells(ep, m)
        self._last_wall[key] = self._wall()
        self._advance(t)
        if not m.multiple:
            out.append(self._pending.pop(key))
        return out

    def _bds_time_scale(self, sid: int, t: GPSTime, ep: Epoch | None) -> GPSTime:
        """Early BeiDou MSM encoders (e.g. GMSD7, 2012) stamped BeiDou MSMs in GPST, not BDT:
        such a message sits exactly 14 s after the other systems of its multiple-message chain.
        Once seen for a station, its BeiDou times are taken as GPST."""
        if sid not in self._bds_gpst and ep is not None and abs(t - BDT_GPST_OFFSET_S - ep.time) < 1e-4:
            self._bds_gpst.add(sid)
        if sid in self._bds_gpst:
            self.counts["bds_msm_time_in_gpst"] += 1
            return t - BDT_GPST_OFFSET_S
        return t

    def _add_cells(self, ep: Epoch, m: MsmMessage) -> None:
        # Hot loop of RTCM reading (one pass per cell): plain lists, one zip and locals on
        # purpose. Why not numpy per message: with ~30 cells per MSM its calls cost more than
        # this loop (each ~1 us), and the objects are made one by one anyway.
        sys = m.system
        ts = ep.time.seconds
        sats = [sat_name(sys, p) for p in m.prn.tolist()]
        fcns: list[int | None] = [None] * len(sats)
        if sys == "R":
            for i, (s, e) in enumerate(zip(sats, m.ext.tolist())):
                if 0 <= e <= 13:
                    self.glo_fcn[s] = e - 7
                fcns[i] = self.glo_fcn.get(s)
        signals_of = self._locks.signals
        sid = ep.station_id
        sats_of = ep.sats
        cur = None
        locks: dict = {}
        lams: dict = {}
        last = -1
        inv = unknown = 0
        for isat, code, p, f, r, lk, hi, h, cn in zip(
                m.cell_sat.tolist(), m.cell_code, m.pr_m.tolist(), m.phase_m.tolist(),
                m.rate_mps.tolist(), m.lock_ms.tolist(), m.lock_hi_ms.tolist(), m.half.tolist(),
                m.cn0.tolist()):
            if p != p and f != f or not code:
                if code:
                    inv += 1  # both sentinels: nothing observed
                else:
                    unknown += 1
                continue
            if isat != last:
                last, sat, fcn = isat, sats[isat], fcns[isat]
                cur = sats_of.get(sat)
                if cur is None:
                    cur = sats_of[sat] = SatObs(sat, glo_fcn=fcn)
                locks = signals_of((sid, sat))
                lams = _wavelengths(sys, fcn)
            lam = lams.get(code)
            if lam is None:
                lam = lams[code] = _wavelength(sys, code, fcn)
            lk *= 1e-3
            lli = LLI_SLIP if slipped_in(locks, code, ts, lk, hi * 1e-3) else 0
            if h:
                lli |= LLI_HALF_CYCLE
            cur.signals[code] = SignalObs(code, p, f / lam, -r / lam, cn, lk, lli)
        if unknown:
            self.counts["msm_unknown_signal"] += unknown
        if inv:
            self.counts["msm_cell_invalid"] += inv

    # ------------------------------------------------------------------------------------
    def _on_1013(self, payload: bytes) -> list:
        """1013 system parameters: MJD and UTC second of day date the stream exactly."""
        if self.clock_exact and self.first_1013 is not None:
            return []
        if len(payload) < 9:
            raise ValueError("1013 shorter than its header")
        v = int.from_bytes(payload[:9], "big")
        mjd, sod, leap = (v >> 32) & 0xFFFF, (v >> 15) & 0x1FFFF, (v >> 2) & 0xFF
        t = GPSTime.from_seconds(legacy.gpst_from_mjd(mjd, sod, leap))
        if self.first_1013 is None:
            self.first_1013 = t
        if self.clock_exact:
            return []
        self.clock, self.clock_exact = t, True
        return self._drain()

    def _on_pyrtcm(self, msg_no: int, frame: bytes, offset: int) -> list:
        msg = _parse(frame)
        out: list = []
        if msg_no in _STATION_MSGS:
            info = legacy.station_info(msg)
            old = self.stations.get(info.station_id)
            if old is not None:  # merge position and descriptors from different messages
                info = StationInfo(info.station_id, info.ecef or old.ecef,
                                   info.antenna_height_m if info.ecef else old.antenna_height_m,
                                   info.antenna or old.antenna, info.receiver or old.receiver,
                                   old.source if info.source in old.source else
                                   f"{old.source}+{info.source}")
            if info != old:
                self.stations[info.station_id] = info
                out.append(info)
            return out
        if msg_no in _EPH_MSGS:
            return self._on_ephemeris(msg, offset)
        return out

    def _on_ephemeris(self, msg, offset: int) -> list:
        out: list = []
        eph = ephemeris_from_rtcm(msg, self.clock)
        if eph is None:
            return out
        if eph.sat[0] == "R" and getattr(eph, "fcn", None) is not None:
            self.glo_fcn[eph.sat] = eph.fcn
        out.append(eph)
        return out

    def _on_legacy(self, msg, msg_no: int, offset: int) -> list:
        out: list = []
        if msg_no >= 1009:
            t = glonass_tod_to_gpst(None, int(msg.DF034) * 1e-3, self.clock)
        else:
            t = resolve_tow(int(msg.DF004) * 1e-3, self.clock)
        sid = int(msg.DF003)
        key = (sid, "legacy")
        ep = self._pending.get(key)
        if ep is not None and abs(ep.time - t) > 1e-4:
            out.append(self._pending.pop(key))
            ep = None
        if ep is None:
            ep = self._pending[key] = Epoch(t, station_id=sid, source=f"RTCM {msg_no}")
        for sat, fcn, sig, lock_s in legacy.legacy_observations(msg, _wavelength):
            if fcn is not None:
                self.glo_fcn[sat] = fcn
            elif sat[0] == "R":
                fcn = self.glo_fcn.get(sat)
            if self._locks.slipped((sid, sat, sig.code), t.seconds, lock_s):
                sig.lli |= LLI_SLIP
            ep.add(sat, sig, fcn)
        self._advance(t)
        if not int(msg.DF005):  # synchronous GNSS flag clear: no more messages for this epoch
            out.append(self._pending.pop(key))
        return out
