"""Post-processing a rover log against a base log: epoch time matching and the solver loop."""

from __future__ import annotations

import bisect
import gc
from typing import Callable

from gnss.io.logdata import LogData
from gnss.models.ephemeris import EphemerisStore
from gnss.obs import observed_systems, systems_gap
from gnss.rtk.combine import combine
from gnss.rtk.options import RtkOptions
from gnss.rtk.slip_record import SlipRecord
from gnss.rtk.solver import RtkSolver
from gnss.solution.model import Solution

SYNC_TOL_S = 0.005  # base epochs up to this much after the rover epoch count as simultaneous
PREFETCH_EPOCHS = 300  # rover epochs whose satellite states are evaluated in one batch


def merged_nav(*logs: LogData) -> EphemerisStore:
    """One ephemeris store with the broadcast data of every log (same satellites, same
    broadcast: the union covers gaps in either receiver's decoding)."""
    nav = EphemerisStore()
    for lg in logs:
        nav.merge(lg.nav)
    return nav


def log_antenna(log: LogData) -> str | None:
    """The antenna descriptor (type + radome) of a log's station record, or None."""
    for st in log.stations.values():
        if st.antenna and st.antenna.strip():
            return st.antenna
    return None


def log_receiver(log: LogData) -> str | None:
    """The receiver type of a log: its station record (RTCM 1033, RINEX REC # / TYPE), else
    the receiver's own description (UBX MON-VER), else None. Several named by its station
    records (a stream that switched stations) are joined by " / ", which matches no single
    type: GLONASS AR "auto" then calibrates."""
    if len(log.station_receivers) > 1:
        return " / ".join(log.station_receivers)
    for st in log.stations.values():
        if st.receiver and st.receiver.strip():
            return st.receiver
    if log.receiver is not None and log.receiver.receiver.strip():
        return log.receiver.receiver
    return None


def match_base(rover_times: list[float], base_times: list[float]) -> list[int]:
    """For each rover time [s], the index of the latest base epoch at or before it (within
    SYNC_TOL_S after), or -1. Both lists increasing (GPST seconds)."""
    out = []
    for t in rover_times:
        k = bisect.bisect_right(base_times, t + SYNC_TOL_S) - 1
        out.append(k)
    return out


def post_process(rover: LogData, base: LogData, options: RtkOptions = RtkOptions(),
                 progress: Callable[[int], None] | None = None,
                 solver: RtkSolver | None = None) -> list[Solution]:
    """RTK / moving-baseline solutions of every rover epoch of ``rover`` against ``base``.

    The base position is ``options.base_pos``, else the base log's 1005/1006 position (not
    needed in moving-base mode); ValueError when neither exists. Each rover epoch gets the
    latest base epoch not after it; the solver reuses a base epoch while its age is within
    ``options.max_age_s``. ``progress(n)`` is called per rover epoch. With
    ``options.antex_path``, antennas the options do not name are taken from the logs'
    station records (:func:`log_antenna`); with ``options.glonass_ar == "auto"`` their
    receiver types (``options.rover_receiver``/``base_receiver`` first, else
    :func:`log_receiver`) can put GLONASS into AR at once (:meth:`GlonassAr.set_receivers`).
    A log whose Doppler disagrees with its phase (:attr:`LogData.doppler_usable`) gets no
    Doppler slip test. ``options.solution`` "backward" / "combined": a second filter runs
    the epochs back in time (``progress`` is then called twice per epoch) and its solutions,
    or both runs' combined (:mod:`gnss.rtk.combine`), are returned; ``solver`` is the
    forward run's.
    """
    if not rover.epochs:
        raise ValueError(f"{rover.path}: no observation epochs")
    if not base.epochs:
        raise ValueError(f"{base.path}: no observation epochs")
    r_ep = sorted(rover.epochs, key=lambda e: e.time.seconds)
    b_ep = sorted(base.epochs, key=lambda e: e.time.seconds)
    r0, r1 = r_ep[0].time, r_ep[-1].time
    b0, b1 = b_ep[0].time, b_ep[-1].time
    if b0 - r1 > SYNC_TOL_S or r0 - b1 > options.max_age_s:
        raise ValueError("rover and base observations do not overlap in time within the "
                         f"{options.max_age_s:g} s age limit: {rover.path} {r0.iso()} .. "
                         f"{r1.iso()}, {base.path} {b0.iso()} .. {b1.iso()} (GPST)")
    solver = solver or RtkSolver(options)
    moves = _set_up(solver, rover, base, options)
    if moves and options.solution != "forward":
        raise ValueError(f"{base.path}: the base position changes in the log ({len(moves)} "
                         f"times: another station on the stream); solution "
                         f"{options.solution!r} needs one base position: solve it forward, "
                         "or give --base-pos")
    seen = {"rover": observed_systems(r_ep), "base": observed_systems(b_ep)}
    for lg, role in ((rover, "rover"), (base, "base")):
        why = systems_gap(options.systems, seen[role])
        if why:
            raise ValueError(f"{lg.path}: {why}")
    nav = merged_nav(rover, base)
    why = nav.coverage_gap(r0, r1, seen["rover"])
    if why:
        raise ValueError(f"{rover.path}, {base.path} and their navigation data: {why}")
    b_times = [e.time.seconds for e in b_ep]
    idx = match_base([e.time.seconds for e in r_ep], b_times)
    out: list[Solution] = []
    # The logs' objects (epochs, signals, ephemerides: 10^5-10^6) live through the run; frozen,
    # the collector's full passes over them (up to a twentieth of the loop) are skipped.
    freeze = gc.isenabled() and gc.get_freeze_count() == 0
    if freeze:
        gc.freeze()
    try:
        if options.solution != "forward":
            solver.slip_record = SlipRecord()
        _solve_all(solver, nav, r_ep, b_ep, idx, progress, out, moves)
        if options.solution != "forward":
            # the same epochs run back in time by a second filter, with the slips the first
            # found (gnss.rtk.slip_record); combined: both runs' solutions per epoch
            back = RtkSolver(options)
            _set_up(back, rover, base, options)
            back.use_slips(solver.slip_record.backward(r_ep))
            solver.slip_record = None
            bwd: list[Solution] = []
            _solve_all(back, nav, r_ep[::-1], b_ep, idx[::-1], progress, bwd)
            bwd.reverse()
            out = bwd if options.solution == "backward" else combine(out, bwd)
    finally:
        if freeze:
            gc.unfreeze()
    return out


def _set_up(solver: RtkSolver, rover: LogData, base: LogData, options: RtkOptions) -> list:
    """What a solver of the two logs is told before its first epoch: antennas, receiver
    types, whether each Doppler is usable, the base position. Returns the later base
    positions, (GPST [s] after which, station ID, ECEF [m])."""
    if options.antex_path is not None:
        # Antenna types from the logs (RTCM 1008/1033, RINEX ANT # / TYPE) where the options
        # name none; the solver raises before the first epoch if one is still unknown.
        solver.set_antennas(log_antenna(rover), log_antenna(base))
    solver.glonass.set_receivers(options.rover_receiver or log_receiver(rover),
                                 options.base_receiver or log_receiver(base))
    solver.set_doppler_usable(rover.doppler_usable, base.doppler_usable)
    if options.mode == "moving-base" or options.base_pos is not None:
        return []
    positions = base.base_positions()
    if not positions:
        raise ValueError(f"{base.path}: no base position (no RTCM 1005/1006 station "
                         "message, no RINEX APPROX POSITION); give --base-pos X Y Z")
    solver.set_base_position(positions[0][2], positions[0][1])
    return positions[1:]


def _solve_all(solver, nav, r_ep, b_ep, idx, progress, out, moves=()) -> None:
    """The solver loop of :func:`post_process`: each rover epoch with its matched base epoch
    (index into ``b_ep``, -1 none), rover epochs prefetched in batches; appends to ``out``.
    ``moves``: base positions sent later in the base log, (GPST [s] of the base epoch they
    followed, station ID, ECEF [m]), each given to the solver before the first rover epoch
    after that base epoch, as ``coopland live`` applies them when they arrive."""
    moves = list(moves)
    last = -1
    for i, (ep, k) in enumerate(zip(r_ep, idx)):
        while moves and ep.time.seconds > moves[0][0] + SYNC_TOL_S:
            _, sid, ecef = moves.pop(0)
            solver.set_base_position(ecef, sid)
        if i % PREFETCH_EPOCHS == 0:
            solver.prefetch_rover(r_ep[i:i + PREFETCH_EPOCHS], nav)
        b = None
        if k >= 0 and k != last:
            if last >= 0:   # after the first base epoch used, as coopland live (BaseMatcher)
                for j in range(last + 1, k):   # a backward run (k < last) is given its slips
                    solver.skip_base(b_ep[j])
            b = b_ep[k]
            last = k
        out.append(solver.update(ep, b, nav))
        if progress:
            progress(1)
