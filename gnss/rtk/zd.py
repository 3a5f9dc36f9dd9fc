"""Undifferenced (zero-difference) observations of one receiver epoch, as flat arrays.

One row per (satellite, frequency slot) with a pseudorange and a carrier phase: the signal
chosen by :data:`SIGNAL_PRIORITY`, its wavelength, the satellite state at the transmit time
(computed once per epoch: it depends on the pseudorange, not on the receiver position) and,
from :func:`model`, the range model at a receiver position. Everything per row is vectorized;
the RTK filter differences these arrays between the receivers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gnss.geodesy import ecef_to_geodetic, enu_rotation
from gnss.models.antex import ReceiverAntenna, row_corrections
from gnss.models.atmosphere import saastamoinen_delay_m
from gnss.models.ephemeris import MAX_AGE_S, EphemerisStore, GlonassEphemeris
from gnss.models.glonass_orbit import ecef_acceleration
from gnss.models.orbit import OMGE_WGS84, SatStates, satellite_states, select_ephemerides
from gnss.obs import CLIGHT, LLI_HALF_CYCLE, LLI_SLIP, Epoch, carrier_frequency

# Frequency slots (RTKLIB's L1/L2/L5 indices) -> signal codes by preference, per system.
# The same code is preferred on both receivers, so a system's DDs share one tracking mode
# wherever possible (mixed modes can differ by a quarter cycle; see ``group`` in dd.py).
SIGNAL_PRIORITY: dict[str, tuple[tuple[str, ...], ...]] = {
    "G": (("1C", "1W", "1P", "1X", "1L", "1S"), ("2W", "2P", "2X", "2L", "2S", "2C", "2D"),
          ("5X", "5Q", "5I")),
    "J": (("1C", "1X", "1L", "1S"), ("2X", "2L", "2S"), ("5X", "5Q", "5I")),
    "E": (("1C", "1X", "1B"), ("7Q", "7X", "7I"), ("5Q", "5X", "5I")),
    "C": (("2I", "2X", "2Q"), ("7I", "7X", "7Q"), ("6I", "6X", "6Q")),
    "R": (("1C", "1P"), ("2C", "2P"), ()),
}


_LAMBDA: dict[tuple[str, str, int | None], float] = {}  # wavelength [m] (0: unknown)
# The other receiver's satellite states are reused when its epoch is this close [s]: within
# SAME_INSTANT_S moved linearly (the acceleration term is below 0.3 micrometres), beyond it to
# second order (gravity with J2, Coriolis, centrifugal; the neglected terms, higher harmonics,
# luni-solar and the jerk, stay below 1e-8 m over 50 ms). Clock-steered receivers (the RTKLIB
# 0759/3040 pair) tag epochs a few ms apart, and a fresh orbit evaluation per epoch was most
# of the rover's zero-difference time there.
REUSE_DT_S = 0.05
SAME_INSTANT_S = 1e-3


@dataclass
class ZdObs:
    """Rows (satellite, slot) of one receiver epoch; arrays aligned with ``sat``/``slot``.

    pr [m], cp [cycles], dop [Hz], lam [m], lli (RINEX bits), lock_s [s], cn0 [dB-Hz];
    sat_pos (n,3) ECEF [m] at transmit time, sat_clk (n,) [s]; ``code`` the RINEX code used.
    """

    time: object
    sat: np.ndarray          # (n,) str
    slot: np.ndarray         # (n,) int 0..2
    code: np.ndarray         # (n,) str
    pr: np.ndarray
    cp: np.ndarray
    dop: np.ndarray
    lam: np.ndarray
    lli: np.ndarray
    lock_s: np.ndarray
    cn0: np.ndarray
    sat_pos: np.ndarray
    sat_clk: np.ndarray
    excluded: dict
    # sat -> (ephemeris, pos, vel, clk, drift, transmit time, epoch time - transmit time [s],
    # row of the _States arrays) of the satellites evaluated here (not moved from a ``ref``)
    states: dict | None = None
    # sat -> the ephemeris issue used, for every satellite with rows
    ephs: dict | None = None

    @property
    def n(self) -> int:
        return len(self.sat)

    def keys(self) -> list[tuple[str, int]]:
        """(sat, slot) per row; made once (the detector and the matching ask again): read
        only."""
        k = self.__dict__.get("_keys")
        if k is None:
            k = self._keys = list(zip(self.sat.tolist(), self.slot.tolist()))
        return k

    def index(self) -> dict[tuple[str, int], int]:
        """(sat, slot) -> row; made once (a base epoch is matched by every rover epoch it
        serves): read only."""
        d = self.__dict__.get("_index")
        if d is None:
            d = self._index = {k: i for i, k in enumerate(self.keys())}
        return d


_PLANS: dict[tuple, tuple] = {}


def _signal_plan(sat: str, signals: dict, nfreq: int, fcn: int | None) -> tuple:
    """Per slot, the tracked codes of :data:`SIGNAL_PRIORITY` in preference order with their
    wavelengths [m] (0: unknown frequency). Cached per (satellite, tracked code set): the
    signal set of a satellite rarely changes between epochs, and walking the priority
    lists with dictionary look-ups was a tenth of the RTK epoch time."""
    key = (sat, nfreq, fcn, tuple(signals))
    plan = _PLANS.get(key)
    if plan is not None:
        return plan
    if len(_PLANS) > 50000:
        _PLANS.clear()
    prio = SIGNAL_PRIORITY.get(sat[0], ())
    out = []
    for slot in range(min(nfreq, len(prio))):
        opts = []
        for code in prio[slot]:
            if code not in signals:
                continue
            lam = _LAMBDA.get((sat, code, fcn))
            if lam is None:
                f = carrier_frequency(sat, code, fcn)
                lam = _LAMBDA[(sat, code, fcn)] = CLIGHT / f if math.isfinite(f) else 0.0
            opts.append((code, lam))
        if opts:
            out.append((slot, tuple(opts)))
    plan = _PLANS[key] = tuple(out)
    return plan


_SEL_MARGIN_S = 1e-3
# sat -> (store, n candidates, ephemeris or None, t_lo, t_hi, reason when None)
_SELECTED: dict[str, tuple] = {}


def _select_ephemerides(nav: EphemerisStore, sats: list[str], t) -> tuple[list, dict]:
    """:func:`gnss.models.orbit.select_ephemerides`, remembering for each pick the open interval of
    times [GPST s] over which ``nav.select`` must give the same ephemeris (nearest toe of the
    healthy ones, within the age limit: bounded by the midpoints to the neighbouring toes and
    toe +- limit, shrunk by 1 ms against rounding), and for a satellite without one the
    interval over which it stays without (between the age windows of its healthy issues;
    no healthy issue: always). The scan over every stored issue of every satellite each
    epoch was a tenth of the RTK time, and most of it was spent on the satellites with no
    usable issue (unhealthy, too old, not broadcast); the store only grows, so a changed
    issue count invalidates the entry."""
    ts = t.seconds
    out: list = []
    reasons: list[str] = []
    todo: list[int] = []
    for i, s in enumerate(sats):
        c = _SELECTED.get(s)
        if c is not None and c[0] is nav and c[1] == len(nav.ephs.get(s, ())) and \
                c[3] < ts < c[4]:
            out.append(c[2])
            reasons.append(c[5])
        else:
            out.append(False)
            reasons.append("")
            todo.append(i)
    if todo:
        sel, why_new = select_ephemerides(nav, [sats[i] for i in todo], t)
        if len(_SELECTED) > 5000:
            _SELECTED.clear()
        for i, e in zip(todo, sel):
            s = sats[i]
            out[i], reasons[i] = e, why_new.get(s, "")
            lo, hi = _valid_interval(nav, s, e, ts)
            _SELECTED[s] = (nav, len(nav.ephs.get(s, ())), e, lo + _SEL_MARGIN_S,
                            hi - _SEL_MARGIN_S, reasons[i])
    # reasons in the order of ``sats``, as select_ephemerides gives them
    return out, {s: r for s, e, r in zip(sats, out, reasons) if e is None}


def _valid_interval(nav: EphemerisStore, sat: str, e, ts: float) -> tuple[float, float]:
    """Times [GPST s] around ``ts`` over which ``nav.select(sat, .)`` gives ``e`` (None: no
    usable issue), before the rounding margin."""
    cands = nav.ephs.get(sat, {})
    limit = MAX_AGE_S.get(sat[0], 7200.0)
    if e is None:
        lo, hi = -math.inf, math.inf
        for d in cands.values():
            if d.health:
                continue
            td = d.toe.seconds
            if td + limit < ts:
                lo = max(lo, td + limit)
            elif td - limit > ts:
                hi = min(hi, td - limit)
            else:   # within the window yet not selected: do not cache
                return ts, ts
        return lo, hi
    toe = e.toe.seconds
    lo, hi = toe - limit, toe + limit
    for d in cands.values():
        if d is e or d.health:
            continue
        td = d.toe.seconds
        if td > toe:
            hi = min(hi, 0.5 * (toe + td))
        elif td < toe:
            lo = max(lo, 0.5 * (toe + td))
    return lo, hi


def build_zd(epoch: Epoch, nav: EphemerisStore, systems: str, nfreq: int,
             ref: ZdObs | None = None, issues: dict | None = None,
             cn0_min: float = 0.0) -> ZdObs:
    """Flatten ``epoch`` into rows with satellite states; satellites without an ephemeris or
    without a pseudorange+phase on any slot are listed in ``excluded`` with the reason.

    ``ref``: the other receiver's rows (the rover's): its ephemeris issue is used for every
    satellite it has; within :data:`REUSE_DT_S` of this epoch the states it evaluated are
    moved to second order to this receiver's transmit time instead of evaluating the orbit
    again. ``issues`` (sat -> ephemeris, without ``ref``): the issues to use where given.
    ``cn0_min``: signals weaker [dB-Hz] are not used (a slot takes its next signal).
    """
    if ref is not None:
        issues = ref.ephs
    return _finish(epoch, *_flatten(epoch, nav, systems, nfreq, issues, cn0_min), ref)


def build_zd_many(epochs: list[Epoch], nav: EphemerisStore, systems: str, nfreq: int,
                  cn0_min: float = 0.0) -> list[ZdObs]:
    """``[build_zd(e, nav, systems, nfreq) for e in epochs]`` (no ``ref``) with one orbit
    evaluation for all epochs' satellites: per-epoch evaluation of ~40 satellites was a fifth
    of the RTK time, almost all of it numpy call overhead. The same bits: each row's time
    differences are formed from its own epoch's time, as :func:`build_zd` forms them."""
    if not epochs:
        return []
    flats = [_flatten(e, nav, systems, nfreq, None, cn0_min) for e in epochs]
    ephs, ts, dts = [], [], []
    for e, f in zip(epochs, flats):
        ephs.extend(f[3])
        ts.extend([e.time] * len(f[3]))
        dts.append(-np.array(f[4], float) / CLIGHT)
    st = satellite_states(ephs, ts, np.concatenate(dts)) if ephs else None
    out, k = [], 0
    for e, f in zip(epochs, flats):
        n = len(f[3])
        orbit = None if st is None else (st.pos[k:k + n], st.vel[k:k + n], st.clk[k:k + n],
                                         st.drift[k:k + n])
        k += n
        out.append(_finish(e, *f, None, orbit))
    return out


def _flatten(epoch: Epoch, nav: EphemerisStore, systems: str, nfreq: int,
             issues: dict | None, cn0_min: float = 0.0):
    """Rows of :func:`build_zd` before satellite states: (excluded, rows, sat names,
    ephemerides and first pseudoranges of the satellites with rows)."""
    excluded: dict[str, str] = {}
    cand = [s for s in sorted(epoch.sats) if s[0] in systems]
    for s in epoch.sats:
        if s[0] not in systems:
            excluded[s] = f"system {s[0]} not selected"
    # Both receivers must use the same issue of a satellite's ephemeris, or the clock
    # difference between issues (decimetres) would stay in the single difference.
    shared = issues or {}
    own = [s for s in cand if s not in shared]
    sel, why = _select_ephemerides(nav, own, epoch.time)
    excluded.update(why)
    chosen = dict(zip(own, sel))
    ephs = [shared[s] if s in shared else chosen[s] for s in cand]
    rows: list = []
    add, isfinite = rows.append, math.isfinite
    sat_eph, sat_pr, sat_names = [], [], []
    for sat, eph in zip(cand, ephs):
        if eph is None:
            continue
        so = epoch.sats[sat]
        fcn = so.glo_fcn
        if fcn is None and isinstance(eph, GlonassEphemeris):
            fcn = eph.fcn
        signals = so.signals
        first_pr = math.nan
        k = len(sat_eph)
        weak = False
        for slot, options in _signal_plan(sat, signals, nfreq, fcn):
            for code, lam in options:
                sig = signals[code]
                cp = sig.cp
                if not (sig.pr > 0 and isfinite(cp) and cp != 0):
                    continue
                if sig.cn0 < cn0_min:   # NaN (not given) is not below
                    weak = True
                    continue
                if lam == 0.0:
                    break
                add((sat, slot, code, sig.pr, cp, sig.dop, lam, sig.lli, sig.lock_s, sig.cn0, k))
                if not isfinite(first_pr):
                    first_pr = sig.pr
                break
        if isfinite(first_pr):
            sat_eph.append(eph)
            sat_pr.append(first_pr)
            sat_names.append(sat)
        elif weak:
            excluded[sat] = f"C/N0 below the {cn0_min:g} dB-Hz mask"
        else:
            excluded[sat] = "no pseudorange+phase on a used signal"
    return excluded, rows, sat_names, sat_eph, sat_pr


def _finish(epoch: Epoch, excluded: dict, rows: list, sat_names: list, sat_eph: list,
            sat_pr: list, ref: ZdObs | None, orbit: tuple | None = None) -> ZdObs:
    if not rows:
        e = np.zeros(0)
        return ZdObs(epoch.time, np.zeros(0, "U3"), np.zeros(0, int), np.zeros(0, "U2"), e, e, e,
                     e, np.zeros(0, int), e, e, np.zeros((0, 3)), e, excluded, {}, {})
    pos, clk, states = _states(epoch, sat_names, sat_eph, np.array(sat_pr), ref, orbit)
    cols = list(zip(*rows))
    isat = np.array(cols[10], int)
    zd = ZdObs(epoch.time, np.array(cols[0]), np.array(cols[1], int), np.array(cols[2]),
               np.array(cols[3], float), np.array(cols[4], float), np.array(cols[5], float),
               np.array(cols[6], float), np.array(cols[7], int), np.array(cols[8], float),
               np.array(cols[9], float), pos[isat], clk[isat], excluded, states,
               dict(zip(sat_names, sat_eph)))
    ok = np.all(np.isfinite(zd.sat_pos), axis=1) & np.isfinite(zd.sat_clk)
    if not ok.all():
        for s in set(zd.sat[~ok].tolist()):
            excluded[s] = "satellite position not computable"
        zd = subset(zd, ok)
    return zd


def _states(epoch, sats, ephs, pr, ref, orbit=None):
    """Satellite pos (n,3), clk (n,) at the transmit times of pseudoranges ``pr``, and the
    per-satellite cache for a later :func:`build_zd` ``ref``. ``orbit``: (pos, vel, clk,
    drift) of every satellite at t_rx - pr/c already evaluated (``ref`` must be None)."""
    n = len(sats)
    pos = np.full((n, 3), np.nan)
    clk = np.full(n, np.nan)
    t_rx = epoch.time.seconds
    reuse = np.zeros(n, bool)
    if ref is not None and ref.states and abs(epoch.time - ref.time) < REUSE_DT_S:
        rs = ref.states
        for i, (s, e) in enumerate(zip(sats, ephs)):
            hit = rs.get(s)
            if hit is not None and hit[0] is e:
                reuse[i] = True
        if reuse.any():
            idx = np.flatnonzero(reuse)
            hits = [rs[sats[i]] for i in idx]
            if isinstance(rs, _States):   # the same numbers, taken from the arrays
                j = [h[7] for h in hits]
                p0, v0, c0, d0, t0_all, lag0_all = (a[j] for a in rs.arrays)
            else:
                p0 = np.array([h[1] for h in hits])
                v0 = np.array([h[2] for h in hits])
                c0 = np.array([h[3] for h in hits])
                d0 = np.array([h[4] for h in hits])
                t0_all = np.array([h[5] for h in hits])
                lag0_all = np.array([h[6] for h in hits])
            if abs(ref.time.seconds - t_rx) < SAME_INSTANT_S:
                # Linear, from absolute transmit times, as the results pinned in the tests
                # were made (the GPST seconds round to 1e-7 s: up to 0.5 mm along the orbit,
                # which moves fixed STR solutions by 1e-4 m when formed exactly).
                t0 = t0_all
                dt = (t_rx - pr[idx] / CLIGHT - c0) - t0  # clock error left: drift x dt
                pos[idx] = p0 + v0 * dt[:, None]
            else:
                # Transmit time minus the other's from small numbers, and the move to second
                # order: the orbit evaluated at this receiver's transmit time to 1e-7 m.
                lag0 = lag0_all
                dt = (epoch.time - ref.time) - (pr[idx] / CLIGHT + c0) + lag0
                acc = ecef_acceleration(p0, v0)
                # v0 is the velocity at the orbit evaluation, the satellite clock (c0) before
                v0 = v0 - acc * c0[:, None]
                pos[idx] = p0 + v0 * dt[:, None] + 0.5 * acc * (dt * dt)[:, None]
            clk[idx] = c0 + d0 * dt
    vel = np.full((n, 3), np.nan)
    drift = np.full(n, np.nan)
    new = np.flatnonzero(~reuse)
    if len(new):
        # One orbit evaluation at t_rx - P/c, then the satellite clock (< 1 ms) applied
        # linearly: what a second evaluation would give to 0.3 micrometres (0.6 m/s^2 x
        # (1 ms)^2 / 2), at half the cost.
        if orbit is not None:
            st = SatStates(tuple(sats), *orbit)
        else:
            # With a ``ref``, what is left are the few satellites it lacks (post and live
            # alike): evaluated one by one, not through numpy's per-call overhead.
            st = satellite_states([ephs[i] for i in new], epoch.time, -pr[new] / CLIGHT,
                                  few=ref is not None)
        c = np.where(np.isfinite(st.clk), st.clk, 0.0)
        pos[new] = st.pos - st.vel * c[:, None]
        clk[new] = st.clk - st.drift * c
        vel[new], drift[new] = st.vel, st.drift
    c = np.where(np.isfinite(clk), clk, 0.0)
    t_tx_all = t_rx - pr / CLIGHT - c
    lag = pr / CLIGHT + c   # reception - transmit time
    # Plain lists: indexing the arrays per satellite was a fifth of this function.
    arrays = tuple(a[new] for a in (pos, vel, clk, drift, t_tx_all, lag))
    P, V, C, Dr, T, L = (a.tolist() for a in arrays)
    states = _States({sats[i]: (ephs[i], p, v, c, d, t, g, j)
                      for j, (i, p, v, c, d, t, g) in enumerate(zip(new.tolist(), P, V, C, Dr,
                                                                    T, L))})
    states.arrays = arrays
    return pos, clk, states


class _States(dict):
    """sat -> (ephemeris, pos, vel, clk, drift, transmit time, lag, row) of one receiver
    epoch, with ``arrays`` (pos, vel, clk, drift, transmit time, lag) by row: the other
    receiver takes its rows by fancy indexing instead of building arrays from the lists."""

    __slots__ = ("arrays",)


def subset(zd: ZdObs, mask) -> ZdObs:
    return ZdObs(zd.time, zd.sat[mask], zd.slot[mask], zd.code[mask], zd.pr[mask], zd.cp[mask],
                 zd.dop[mask], zd.lam[mask], zd.lli[mask], zd.lock_s[mask], zd.cn0[mask],
                 zd.sat_pos[mask], zd.sat_clk[mask], zd.excluded, zd.states, zd.ephs)


@dataclass
class ZdModel:
    """Range model of ZdObs rows at one receiver position: ``model`` = range (with Sagnac)
    - c dts + troposphere [m]; ``los`` (n,3) unit vectors receiver -> satellite; ``el``
    elevation [rad]; residuals ``res_p`` = pr - model, ``res_l`` = lam cp - model [m]."""

    model: np.ndarray
    los: np.ndarray
    el: np.ndarray
    res_p: np.ndarray
    res_l: np.ndarray


_FRAMES: dict[bytes, tuple] = {}


def _frame(rcv: np.ndarray) -> tuple:
    """(lat, lon, h, ENU rotation) of a receiver ECEF position, remembered for the few
    positions met again and again (a known base: once per base epoch otherwise)."""
    key = np.asarray(rcv, float).tobytes()
    hit = _FRAMES.get(key)
    if hit is None:
        if len(_FRAMES) > 64:
            _FRAMES.clear()
        lat, lon, h = ecef_to_geodetic(rcv)
        hit = _FRAMES[key] = (lat, lon, h, enu_rotation(lat, lon))
    return hit


def model(zd: ZdObs, rcv: np.ndarray, tropo: bool = True,
          antenna: ReceiverAntenna | None = None) -> ZdModel:
    """Evaluate the range model of every row at receiver ECEF ``rcv`` [m].

    ``antenna``: receiver antenna model (:mod:`gnss.models.antex`); its phase-centre offset and
    variation for each row's frequency are added to code and phase alike (RTKLIB), so
    ``rcv`` is the antenna reference point. None: no antenna model (``rcv`` is whatever
    point the phases refer to, results unchanged)."""
    d = zd.sat_pos - rcv
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    los = d / r[:, None]
    rng = r + OMGE_WGS84 * (zd.sat_pos[:, 0] * rcv[1] - zd.sat_pos[:, 1] * rcv[0]) / CLIGHT
    lat, lon, h, rot = _frame(rcv)
    up = rot[2]
    # minimum/maximum: np.clip's values at a third of its call overhead
    el = np.arcsin(np.minimum(np.maximum(los @ up, -1.0), 1.0))
    m = rng - CLIGHT * zd.sat_clk
    if tropo:
        m = m + saastamoinen_delay_m(lat, h, np.maximum(el, 0.01))
    if antenna is not None and zd.n:
        az = np.arctan2(los @ rot[0], los @ rot[1])
        m = m + row_corrections(antenna, zd.sat, zd.code, el, az)
    return ZdModel(m, los, el, zd.pr - m, zd.lam * zd.cp - m)


def slip_flags(zd: ZdObs) -> tuple[np.ndarray, np.ndarray]:
    """(loss-of-lock, half-cycle) flags per row from the RINEX LLI bits."""
    return (zd.lli & LLI_SLIP) != 0, (zd.lli & LLI_HALF_CYCLE) != 0
