"""The engine thread of :class:`tools.live.session.LiveSession`: its loop and its steps.

One thread decodes every input (:class:`~tools.live.streams.StreamInput`), applies navigation
data and station records as they arrive (:class:`~tools.live.solver_records.SolverRecords`),
holds each rover epoch until its base match is final (:mod:`tools.live.matching`) or the
base is late, solves it, writes the outputs, counts the result and hands the solution on
(:class:`~tools.live.feed.SolutionFeed`); :mod:`tools.live.session` says why it is one
thread. :class:`SessionEngine` is the part of ``LiveSession`` that runs in it: the session
makes the state below and starts the thread at :meth:`SessionEngine._engine_main`.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from gnss.io.events import ReceiverPvt
from gnss.models.ephemeris import EphemerisStore
from gnss.obs import Epoch
from gnss.rtk import RtkOptions
from gnss.solution.model import Q_NONE, Q_SINGLE, STATUS_NAMES, Solution, reason_group

from tools.live.feed import END, SolutionFeed
from tools.live.idle_gc import IdleCollector
from tools.live.matching import BaseLag, BaseMatcher
from tools.live.notices import tell_long_baseline, tell_nav, tell_systems, tell_time_gap
from tools.live.reader import Inbox, StreamReader
from tools.live.solver_records import SolverRecords
from tools.live.status import LiveSolution
from tools.live.streams import Item, StreamInput

if TYPE_CHECKING:   # the solvers load when the session starts (importing tools.live is light)
    from gnss.rtk import RtkSolver
    from gnss.spp.solver import SppSolver

log = logging.getLogger("coopland.live")


MAX_REASONS = 64      # distinct (status, reason) kept for the summary; further ones counted as "other"
TICK_S = 0.25
STALL_SILENCE_S = 2.0
# how long a rover epoch waits for a silent base: a base returning (or starting, 9 s after
# the rover as STR17 does) sends its first epoch with the rover's, and its reader thread may
# be scheduled a few ms after the rover's
SILENT_GRACE_S = 0.03


@dataclass
class _Pending:
    """A rover epoch waiting for its base epoch; monotonic [s] and wall-clock [s] times."""
    epoch: Epoch
    mono: float      # the rover epoch's last byte in
    wall: float
    decoded: float   # its decoding done


class SessionEngine:
    """The engine thread's methods of :class:`tools.live.session.LiveSession`, which makes
    the state they share with it (typed here)."""

    mode: str
    options: RtkOptions | None
    base_wait_s: float
    nav: EphemerisStore
    outputs: list
    inbox: Inbox
    error: str
    finished: bool
    _stop: threading.Event
    _readers: dict[str, StreamReader]
    _inputs: dict[str, StreamInput]
    _t_start: float                 # monotonic [s] of start()
    _gc: IdleCollector | None
    _matcher: BaseMatcher
    _lag: BaseLag
    _pending: _Pending | None
    _last_rover_t: float            # GPST [s] of the newest rover epoch taken
    _records: SolverRecords
    _rover_pvt: ReceiverPvt | None
    _solver: RtkSolver | None
    _spp: SppSolver | None
    _nav_files: list[str]
    _nav_given: EphemerisStore
    _far_told: bool
    _gap_told: bool
    _failed_outputs: set
    _counts: collections.Counter
    _reasons: collections.Counter
    _lat: collections.deque         # (monotonic [s] written, latency [s]) per solution
    _last: LiveSolution | None
    _feed: SolutionFeed

    def _engine_main(self) -> None:
        gcol = self._gc
        try:
            while True:
                act = self._next()
                if act is None:
                    break
                kind, payload = act
                if kind == "solve":
                    self._solve(*payload)
                    if gcol is not None:
                        gcol.collect()   # the solution is out: a pause costs no latency
                else:
                    self._apply(kind, payload)
        except Exception as e:
            self.error = self.error or f"{type(e).__name__}: {e}"
            log.exception("live engine failed")
        finally:
            if gcol is not None:
                gcol.stop()
            self.error = self.error or self._fatal()
            self.finished = True
            self._stop.set()
            for o in self.outputs:
                try:
                    o.flush()
                except OSError:
                    pass
            self._feed.emit(END)

    def _fatal(self) -> str:
        for r in self._readers.values():
            if r.fatal:
                return r.fatal
        for i in self._inputs.values():
            if i.fatal:
                return i.fatal
        return ""

    def _next(self):
        """The engine's next step: ("solve", (pending, late)), (role, Item), or None at the
        end. Decodes as far as the step needs; waits (bounded) while nothing can be done."""
        ib = self.inbox
        rover = self._inputs["rover"]
        base = self._inputs.get("base")
        while True:
            seen = ib.seq
            if self._stop.is_set():
                return None
            why = self._fatal()
            if why:
                self.error = why
                return None
            for i in self._inputs.values():
                i.poll()
            p = self._pending
            wait = TICK_S
            if p is not None:
                if base is None or self._matcher.final_for(p.epoch.time.seconds):
                    self._pending = None
                    return "solve", (p, False)
                item = base.next()
                if item is not None:
                    return "base", item
                if base.done:
                    self._pending = None
                    return "solve", (p, False)
                if base.realtime:
                    now = time.monotonic()
                    wait_s = self._lag.wait_s()
                    if self._base_silent(now):
                        wait_s = min(wait_s, SILENT_GRACE_S)
                    left = p.mono + wait_s - now
                    if left <= 0:
                        self._pending = None
                        return "solve", (p, True)
                    wait = min(left, TICK_S)
            else:
                item = rover.next()
                if item is not None:
                    return "rover", item
                if base is not None and (rover.realtime or rover.done):
                    item = base.next()
                    if item is not None:
                        return "base", item
                if rover.done:
                    return None
            if p is None and self._gc is not None:
                self._gc.idle()
            ib.wait_for_more(seen, wait)

    def _base_silent(self, now: float) -> bool:
        """A base that has sent no byte for STALL_SILENCE_S (at least 4 base_wait) is out:
        rover epochs wait for it only SILENT_GRACE_S (each would pay base_wait) until it speaks again.
        A base that is merely slower than the rover is waited for, as post would match."""
        r = self._readers.get("base")
        last = r.stats.last_data if r is not None and r.stats.last_data else self._t_start
        return now - last > max(STALL_SILENCE_S, 4.0 * self.base_wait_s)

    def _apply(self, role: str, item: Item) -> None:
        o = item.obj
        if isinstance(o, Epoch):
            if role == "base":
                if self._matcher.add(o):
                    self._matcher.prune(self._last_rover_t)
                    self._lag.base(o.time.seconds, item.mono)
                else:
                    self._counts["base_epochs_out_of_order"] += 1
                return
            t = o.time.seconds
            if t <= self._last_rover_t + 1e-9:
                self._counts["rover_epochs_out_of_order"] += 1
                return
            self._last_rover_t = t
            self._lag.rover(t, item.mono)
            self._pending = _Pending(o, item.mono, item.wall, item.decoded)
            self._records.prefetch(o)
        else:
            if role == "rover" and isinstance(o, ReceiverPvt) and o.fix_type in (2, 3, 4):
                self._rover_pvt = o
            self._records.apply(role, o)

    def _solve(self, p: _Pending, late: bool) -> None:
        ep = p.epoch
        start = time.monotonic()
        base_t = None
        if self._spp is not None:
            sol = self._spp.solve(ep)
        else:
            b, matched = self._matcher.select(ep.time.seconds)
            for skipped in self._matcher.skipped:
                self._solver.skip_base(skipped)
            base_t = matched.time if matched is not None else None
            missing = [w for w, a in self._solver.antennas.items() if a is None] \
                if self.options.antex_path is not None else []
            if missing:
                sol = Solution(time=ep.time, status=Q_NONE, reason="no antenna type yet for "
                               f"the {' and '.join(missing)} (RTCM 1008/1033) for antex_path")
            else:
                sol = self._solver.update(ep, b, self.nav, defer=True)
            late = late and (matched is None or ep.time.seconds - matched.time.seconds
                             > self._matcher.tol)
        self._counts["epochs"] += 1
        self._counts[STATUS_NAMES.get(sol.status, str(sol.status))] += 1
        if late:
            self._counts["base_late"] += 1
        if sol.status in (Q_NONE, Q_SINGLE) and sol.reason:
            key = (STATUS_NAMES[sol.status], reason_group(sol.reason))
            # bounded: a stream that runs for months must not grow it without end
            if key in self._reasons or len(self._reasons) < MAX_REASONS:
                self._reasons[key] += 1
            else:
                self._reasons[(key[0], "other reasons")] += 1
        ls = LiveSolution(solution=sol, index=self._counts["epochs"] - 1, mode=self.mode,
                          received_mono=p.mono, received_wall=p.wall,
                          solved_mono=time.monotonic(), base_time=base_t, base_late=late,
                          decoded_mono=p.decoded, solve_start_mono=start)
        for o in self.outputs:
            try:
                o.write(ls)
            except OSError as e:
                self._counts["output_errors"] += 1
                if o not in self._failed_outputs:  # once per output: at 10 Hz it would flood stderr
                    self._failed_outputs.add(o)
                    log.warning("output %s: %s (further errors of this output are counted in "
                                "output_errors, not shown)", o, e)
        done = time.monotonic()
        if self._counts["epochs"] == 1:
            tell_systems(ep, self._spp.opts.systems if self._spp is not None else self.options.systems)
            if self._nav_files:
                tell_nav(ep, self._nav_given, self._nav_files)
        if self._spp is None:
            self._solver.finish()   # the hold of the fix etc., now that the solution is out
            if not self._far_told and sol.status in (1, 2):
                self._far_told = tell_long_baseline(sol, self._solver.base_pos)
            if not self._gap_told and sol.status not in (1, 2):
                self._gap_told = tell_time_gap(ep, self._matcher, self.options.max_age_s,
                                                not self._base_silent(time.monotonic()))
        self._lat.append((done, done - p.mono))
        self._last = ls
        self._feed.emit(ls)
