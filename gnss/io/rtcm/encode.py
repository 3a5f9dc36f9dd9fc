"""RTCM3 encoders (RTCM 10403.3): MSM4/MSM7 observations from an :class:`~gnss.obs.Epoch`,
1005/1006 station position, 1013 system parameters, and ephemerides 1019 (GPS), 1042 (BeiDou),
1045/1046 (Galileo F/NAV, I/NAV) from a :class:`~gnss.models.ephemeris.KeplerEphemeris`.

Why our own: pyrtcm (1.2.1) parses but does not build messages; the simulator needs real bytes
that go through the project's framer and decoder. Field layouts follow the standard; the tests
check every field against pyrtcm's independent parser and our decoder.

Frames: :mod:`gnss.io.rtcm.bitwriter`; ephemeris encoders: :mod:`gnss.io.rtcm.encode_eph` (re-exported).
Values that do not fit their field raise ValueError naming the message and field, except MSM
cell values out of their fine range, which are sent as the standard's "invalid" sentinel and
counted in :attr:`RtcmEncoder.counts` (as a receiver would do).
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Iterable, Sequence

from gnss.io.rtcm.bitwriter import BitWriter, frame
from gnss.io.rtcm.encode_eph import encode_ephemeris
from gnss.io.rtcm.msm import MSM_SYSTEMS, PRN_OFFSET, RANGE_MS, SIGNAL_CODES
from gnss.models.ephemeris import GlonassEphemeris, KeplerEphemeris
from gnss.obs import CLIGHT, LLI_HALF_CYCLE, LLI_SLIP, Epoch, SatObs, carrier_frequency
from gnss.time import BDT_GPST_OFFSET_S, GPSTime, leap_seconds

MAX_CELLS = 64
_MSM_BASE = {s: n for n, s in MSM_SYSTEMS.items()}  # "G" -> 107
SIGNAL_IDS = {s: {c: i + 1 for i, c in enumerate(codes) if c} for s, codes in SIGNAL_CODES.items()}


# --- lock time indicators ------------------------------------------------------------------
def lock_indicator_ext(lock_ms: float) -> int:
    """DF407 (MSM6/7, 10 bits) for a lock time [ms]: the largest indicator whose minimum lock
    time (RTCM 10403.3 table 3.5-76: i for i < 64, then 2^k i - off_k over bands of 32) does
    not exceed ``lock_ms``."""
    t = int(max(lock_ms, 0.0))
    if t < 64:
        return t
    if t >= 67108864:
        return 704
    k = t.bit_length() - 6                 # band k covers [32 * 2^k, 64 * 2^k)
    off = 0
    for j in range(1, k + 1):
        off += 2 ** (j - 1) * (64 + 32 * (j - 1))
    return (t + off) >> k


def lock_indicator(lock_ms: float) -> int:
    """DF402 (MSM4/5, 4 bits): 0 below 32 ms, else 1 + floor(log2(lock_ms / 32)), at most 15."""
    t = max(lock_ms, 0.0)
    if t < 32:
        return 0
    return min(15, int(math.floor(math.log2(t / 32.0))) + 1)


# --- time fields ---------------------------------------------------------------------------
def msm_epoch_field(system: str, t: GPSTime) -> int:
    """The 30-bit MSM epoch time of GPST ``t``: ms of week in the system's time (BDT for
    BeiDou), GLONASS day of week << 27 | ms of day in Moscow time."""
    if system == "R":
        s = t.tow - leap_seconds(t.to_datetime()) + 10800.0
        dow = int(s // 86400.0) % 7
        tod_ms = int(round((s % 86400.0) * 1000.0)) % 86400000
        return (dow << 27) | tod_ms
    tow = (t - BDT_GPST_OFFSET_S).tow if system == "C" else t.tow
    return int(round(tow * 1000.0)) % 604800000


# --- MSM -----------------------------------------------------------------------------------
def _wavelength(sat: str, code: str, so: SatObs) -> float:
    f = carrier_frequency(sat, code, so.glo_fcn)
    return CLIGHT / f if f == f else math.nan


def _fine(x: float, lsb: float, width: int) -> tuple[int, bool]:
    """Quantised fine value and whether it fits; NaN or overflow -> the invalid sentinel."""
    lim = 1 << (width - 1)
    if not math.isfinite(x):
        return -lim, False
    n = int(round(x / lsb))
    if not -lim < n < lim:
        return -lim, False
    return n, True


def encode_msm(epoch: Epoch, system: str, msm: int = 7, station_id: int = 0,
               multiple: bool = False, sats: Sequence[str] | None = None, iods: int = 0,
               lock_ms: dict | None = None, counts: Counter | None = None,
               rate_sign: int = 1) -> bytes:
    """One MSM4 or MSM7 frame of ``system`` for the satellites ``sats`` of ``epoch`` (all of
    the system by default; at most 64 cells). ``lock_ms`` maps (sat, code) to the lock time
    [ms] to send (default: the signal's ``lock_s``). ``counts`` collects invalidated cells.
    ``rate_sign`` -1 writes the phase-range rate with the Doppler's sign instead of RTCM's
    (positive receding): a non-conforming encoder, for testing that readers detect it."""
    if msm not in (4, 7):
        raise ValueError(f"MSM{msm}: only MSM4 and MSM7 are encoded")
    if system not in _MSM_BASE:
        raise ValueError(f"system {system!r} has no MSM")
    counts = counts if counts is not None else Counter()
    where = f"MSM{msm} {system}"
    ids = SIGNAL_IDS[system]
    names = [s for s in (sats if sats is not None else epoch.sats)
             if s[0] == system and s in epoch.sats]
    names.sort(key=lambda s: int(s[1:]))
    sat_ids = [int(s[1:]) - PRN_OFFSET[system] for s in names]
    for s, i in zip(names, sat_ids):
        if not 1 <= i <= 64:
            raise ValueError(f"{where}: satellite {s} has no MSM satellite id")
    # cells in satellite-major, signal-id order, as the standard lays them out
    cells = [(s, c) for s in names
             for c in sorted((c for c in epoch.sats[s].signals if c in ids), key=ids.get)]
    sig_ids = sorted({ids[c] for _, c in cells})
    unknown = sum(len(epoch.sats[s].signals) for s in names) - len(cells)
    if unknown:
        counts["signal_without_msm_id"] += unknown
    if len(names) * len(sig_ids) > MAX_CELLS:
        raise ValueError(f"{where}: {len(names)} satellites x {len(sig_ids)} signals exceeds "
                         f"{MAX_CELLS} cells; split the satellites")
    w = BitWriter(where)
    w.u(_MSM_BASE[system] * 10 + msm, 12, "DF002")
    w.u(station_id, 12, "DF003")
    w.u(msm_epoch_field(system, epoch.time), 30, "epoch time")
    w.u(int(multiple), 1, "DF393")
    w.u(iods, 3, "DF409")
    w.u(0, 7, "reserved")
    w.u(0, 2, "DF411")
    w.u(0, 2, "DF412")
    w.u(0, 1, "DF417")
    w.u(0, 3, "DF418")
    w.u(sum(1 << (64 - i) for i in sat_ids), 64, "DF394")
    w.u(sum(1 << (32 - i) for i in sig_ids), 32, "DF395")
    have = {(s, ids[c]) for s, c in cells}
    for s in names:
        for j in sig_ids:
            w.u(int((s, j) in have), 1, "DF396")

    rough, rough_rate = {}, {}
    for s in names:
        so = epoch.sats[s]
        r = rr = math.nan
        for c in sorted((c for c in so.signals if c in ids), key=ids.get):
            sig, lam = so.signals[c], _wavelength(s, c, so)
            if not math.isfinite(r):
                r = sig.pr if math.isfinite(sig.pr) else sig.cp * lam
            if not math.isfinite(rr) and math.isfinite(sig.dop) and math.isfinite(lam):
                rr = -sig.dop * lam * rate_sign
        r_ms = r / RANGE_MS
        rough[s] = round(r_ms * 1024.0) / 1024.0 if math.isfinite(r_ms) and 0 <= r_ms < 255 \
            else math.nan
        rough_rate[s] = round(rr) if math.isfinite(rr) and abs(rr) < 8191 else math.nan
    for s in names:
        rv = rough[s]
        w.u(255 if rv != rv else int(rv), 8, "DF397")
    if msm == 7:
        for s in names:
            fcn = epoch.sats[s].glo_fcn
            w.u(fcn + 7 if system == "R" and fcn is not None else (15 if system == "R" else 0),
                4, "extended satellite info")
    for s in names:
        rv = rough[s]
        w.u(0 if rv != rv else int(round((rv - int(rv)) * 1024.0)), 10, "DF398")
    if msm == 7:
        for s in names:
            rr = rough_rate[s]
            w.s(-8192 if rr != rr else int(rr), 14, "DF399")

    pr_lsb, ph_lsb, pr_w, ph_w = ((2.0 ** -29, 2.0 ** -31, 20, 24) if msm == 7
                                  else (2.0 ** -24, 2.0 ** -29, 15, 22))
    fpr, fph, lck, hlf, cnr, frr = [], [], [], [], [], []
    for s, c in cells:
        so = epoch.sats[s]
        sig, lam = so.signals[c], _wavelength(s, c, so)
        rv = rough[s]
        n, ok = _fine(sig.pr / RANGE_MS - rv, pr_lsb, pr_w)
        if not ok and math.isfinite(sig.pr):
            counts["pr_out_of_range"] += 1
        fpr.append(n)
        n, ok = _fine(sig.cp * lam / RANGE_MS - rv, ph_lsb, ph_w)
        if not ok and math.isfinite(sig.cp):
            counts["phase_out_of_range" if math.isfinite(lam) else "phase_without_wavelength"] += 1
        fph.append(n)
        lk = (lock_ms or {}).get((s, c))
        if lk is None:
            lk = sig.lock_s * 1000.0 if math.isfinite(sig.lock_s) else 0.0
        lck.append(lock_indicator_ext(lk) if msm == 7 else lock_indicator(lk))
        hlf.append(1 if sig.lli & LLI_HALF_CYCLE else 0)
        cn = sig.cn0
        if msm == 7:
            cnr.append(min(max(int(round(cn * 16.0)), 1), 1023) if math.isfinite(cn) else 0)
            n, ok = _fine(-sig.dop * lam * rate_sign - rough_rate[s], 1e-4, 15)
            frr.append(n)
        else:
            cnr.append(min(max(int(round(cn)), 1), 63) if math.isfinite(cn) else 0)
    for v in fpr:
        w.s(v, pr_w, "fine pseudorange")
    for v in fph:
        w.s(v, ph_w, "fine phaserange")
    for v in lck:
        w.u(v, 10 if msm == 7 else 4, "lock time indicator")
    for v in hlf:
        w.u(v, 1, "DF420")
    for v in cnr:
        w.u(v, 10 if msm == 7 else 6, "CNR")
    if msm == 7:
        for v in frr:
            w.s(v, 15, "DF404")
    return frame(w.to_bytes())


class RtcmEncoder:
    """Stateful encoder of one station's stream: MSMs per epoch (split at 64 cells, the
    multiple-message bit set on all but the last MSM of an epoch), with lock times that restart
    at every LLI slip flag even where the epoch's own lock time does not (RINEX input), so a
    decoder sees each slip. ``counts`` tallies invalidated cells and frames written."""

    def __init__(self, station_id: int = 0, msm: int = 7, systems: str = "GRECJ",
                 rate_sign: int = 1) -> None:
        self.station_id = station_id
        self.msm = msm
        self.rate_sign = rate_sign
        self.systems = systems
        self.counts: Counter = Counter()
        self._slip_at: dict[tuple[str, str], float] = {}
        self._start: dict[tuple[str, str], float] = {}
        self._seen_at: dict[tuple[str, str], float] = {}
        self._t_prev: float | None = None
        self._interval = math.inf

    def _lock_times(self, epoch: Epoch) -> dict[tuple[str, str], float]:
        """Lock time [ms] per (sat, code) to send: the epoch's own, cut at the last LLI slip;
        where the input has none (NaN), the time since the signal was first seen without a
        gap (unseen for more than 1.5 observation intervals = tracking restarted: the safe
        reading for a stream that gives no lock times)."""
        t = epoch.time.seconds
        if self._t_prev is not None and t > self._t_prev:
            self._interval = min(self._interval, t - self._t_prev)
        self._t_prev = t
        out = {}
        for sat, sig in epoch.iter_signals():
            key = (sat, sig.code)
            if sig.lli & LLI_SLIP:
                self._slip_at[key] = t
            last = self._seen_at.get(key)
            if last is None or t - last > 1.5 * self._interval:
                self._start[key] = t
            self._seen_at[key] = t
            lock = sig.lock_s if math.isfinite(sig.lock_s) else t - self._start[key]
            if key in self._slip_at:
                lock = min(lock, t - self._slip_at[key])
            out[key] = max(lock, 0.0) * 1000.0
        return out

    def epoch(self, epoch: Epoch) -> bytes:
        """All MSM frames of ``epoch`` for this encoder's systems, concatenated."""
        locks = self._lock_times(epoch)
        groups: list[tuple[str, list[str]]] = []
        for sys in self.systems:
            names = sorted(s for s in epoch.sats if s[0] == sys)
            if not names:
                continue
            ids = SIGNAL_IDS.get(sys, {})
            nsig = len({c for s in names for c in epoch.sats[s].signals if c in ids})
            per = max(1, MAX_CELLS // max(nsig, 1))
            for k in range(0, len(names), per):
                groups.append((sys, names[k:k + per]))
        out = []
        for g, (sys, names) in enumerate(groups):
            out.append(encode_msm(epoch, sys, self.msm, self.station_id,
                                  multiple=g < len(groups) - 1, sats=names, lock_ms=locks,
                                  counts=self.counts, rate_sign=self.rate_sign))
        self.counts["msm_frames"] += len(out)
        return b"".join(out)

    def ephemerides(self, ephs: Iterable[KeplerEphemeris | GlonassEphemeris],
                    galileo: str = "inav") -> bytes:
        return b"".join(encode_ephemeris(e, galileo) for e in ephs)


# --- station and system messages -----------------------------------------------------------
def encode_station(station_id: int, ecef, antenna_height_m: float | None = None,
                   systems: str = "GRE") -> bytes:
    """1005 (or 1006 when ``antenna_height_m`` is given): antenna reference point ECEF [m]."""
    msg = 1005 if antenna_height_m is None else 1006
    w = BitWriter(f"RTCM {msg}")
    w.u(msg, 12, "DF002")
    w.u(station_id, 12, "DF003")
    w.u(0, 6, "DF021")
    w.u(int("G" in systems), 1, "DF022")
    w.u(int("R" in systems), 1, "DF023")
    w.u(int("E" in systems), 1, "DF024")
    w.u(0, 1, "DF141")
    x, y, z = (float(v) for v in ecef)
    w.s(round(x * 1e4), 38, "DF025")
    w.u(1, 1, "DF142")
    w.u(0, 1, "reserved")
    w.s(round(y * 1e4), 38, "DF026")
    w.u(0, 2, "DF364")
    w.s(round(z * 1e4), 38, "DF027")
    if antenna_height_m is not None:
        w.u(round(antenna_height_m * 1e4), 16, "DF028")
    return frame(w.to_bytes())


def encode_1013(station_id: int, t: GPSTime) -> bytes:
    """1013 system parameters dating the stream: MJD, UTC second of day, GPS-UTC leap seconds
    (no message announcements)."""
    ls = leap_seconds(t.to_datetime())
    utc = t.seconds - ls
    mjd = int(utc // 86400) + 44244
    w = BitWriter("RTCM 1013")
    w.u(1013, 12, "DF002")
    w.u(station_id, 12, "DF003")
    w.u(mjd, 16, "DF051")
    w.u(int(utc % 86400), 17, "DF052")
    w.u(0, 5, "DF053")
    w.u(ls, 8, "DF054")
    return frame(w.to_bytes())


__all__ = ["BitWriter", "RtcmEncoder", "encode_1013", "encode_ephemeris", "encode_msm",
           "encode_station", "frame", "lock_indicator", "lock_indicator_ext", "msm_epoch_field"]
