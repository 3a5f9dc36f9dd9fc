"""``LiveSession``: rover (+ base) byte streams in, :class:`LiveSolution` s out, in real time.

Threads: one :class:`~tools.live.reader.StreamReader` per input (bytes -> raw log -> the
inbox) and one engine thread that decodes every input (:class:`~tools.live.streams.StreamInput`:
one observation source per stream), applies navigation data and station records as they
arrive, matches each rover epoch with a base epoch by post-processing's rule
(:mod:`tools.live.matching`), runs the project's incremental :class:`gnss.rtk.RtkSolver` (or
:class:`gnss.spp.SppSolver` without a base), writes the outputs and hands the solution to the
callback, the iterator and async iterators. Decoding and solving in one thread is what keeps
the latency down: a reader thread decoding beside the solve would take the interpreter from
it, and the engine decodes only as far as it needs (a rover epoch, then its base epoch), the
ephemerides that follow them after the solve. Nothing here prints: problems go to the
``coopland.live`` logger and into :meth:`status`.

Objects are taken from each stream in the order they were received. The engine holds a rover
epoch until its base match is final, and it takes no base object past that point, so a replay
at ``speed=max`` (never late, only ended) is deterministic and, given the same base position
and navigation data, equal to ``coopland post``. On live streams base objects are taken as
they arrive.
"""

from __future__ import annotations

import collections
import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Callable, Iterable, Iterator

from gnss.io.events import ReceiverPvt
from gnss.models.ephemeris import EphemerisStore
from gnss.obs import Epoch
from gnss.rtk import RtkOptions
from gnss.solution.model import Q_NONE, Q_SINGLE, STATUS_NAMES, Solution, reason_group
from gnss.time import GPSTime

from tools.live.feed import END, SolutionFeed
from tools.live.idle_gc import IdleCollector
from tools.live.matching import BaseLag, BaseMatcher
from tools.live.notices import tell_long_baseline, tell_nav, tell_systems, tell_time_gap
from tools.live.pacing import ReplayClock
from tools.live.rawlog import RawLog
from tools.live.solver_records import SolverRecords
from tools.live.reader import Inbox, StreamReader, StreamStats
from tools.live.streams import Item, StreamInput
from tools.live.spec import StreamSpec, parse_input
from tools.live.status import LiveStatus, LiveSolution, latency_stats
from tools.live.transports import Source, make_source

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
    epoch: Epoch
    mono: float      # the rover epoch's last byte in
    wall: float
    decoded: float   # its decoding done


class LiveSession:
    """Live relative (or single) positioning of ``rover`` against ``base``.

    ``rover``, ``base``: input SPECs (:mod:`tools.live.spec`), parsed specs or
    :class:`~tools.live.transports.Source` objects; ``base=None`` is single point
    positioning. ``options``: :class:`gnss.rtk.RtkOptions` (mode, max_age_s, base_pos ...;
    the ``coopland post`` options and TOML keys). ``outputs``: output SPECs or
    :class:`~tools.live.outputs.Output` objects. ``on_solution``: called in the engine thread
    with every :class:`LiveSolution` (keep it short). ``base_wait_s``: how long a rover epoch
    waits for its base epoch on a live base before it is solved with the newest base data
    it has (flagged ``base_late``). ``max_retries``: failed reconnection attempts in a row
    before a stream is given up (None: never). ``log_raw``: directory of the raw logs.
    ``time_hint``: date of MSM streams (:func:`gnss.time.parse_time_hint`); a stream whose
    own dates (RTCM 1013, ephemerides) contradict it ends the session. ``nav``: files
    with broadcast ephemerides loaded before the start (RINEX nav or any log).
    ``spp_options``: :class:`gnss.spp.SppOptions` of single mode. ``queue_size``: solutions
    kept for the iterator (the oldest are dropped, and counted, when nobody reads).
    ``idle_gc``: Python's cyclic garbage collection off the latency path while the session
    runs (process-wide; :mod:`tools.live.idle_gc`). ``geoid``: the altitude above mean sea level
    of the NMEA outputs and the GGA sent to casters (:func:`gnss.models.geoid.resolve_geoid`:
    a grid file, ``"auto"`` or ``"none"``; or a GeoidGrid); a given file that cannot be read
    raises ValueError here.

    Lifecycle: ``start()``, then iterate / wait, ``stop()`` (any thread), ``close()`` (joins
    and flushes); or ``with LiveSession(...) as s: for sol in s: ...``; or ``run()``.
    """

    def __init__(self, rover, base=None, options: RtkOptions | None = None,
                 outputs: Iterable = (), *, on_solution: Callable[[LiveSolution], None] | None
                 = None, base_wait_s: float = 0.1, max_retries: int | None = None,
                 log_raw: str | None = None, time_hint: GPSTime | None = None,
                 nav: Iterable[str] = (), spp_options=None, queue_size: int = 1000,
                 epoch_timeout_s: float = 1.0, enu: bool = False,
                 time_format: str = "tow", idle_gc: bool = False,
                 geoid="auto") -> None:
        if not base_wait_s >= 0 or math.isinf(base_wait_s):
            raise ValueError(f"base_wait_s {base_wait_s!r}: must be a finite number >= 0")
        if max_retries is not None and max_retries < 0:
            raise ValueError(f"max_retries {max_retries!r}: must be >= 0 or None")
        self.options = options if options is not None else (RtkOptions() if base else None)
        self.mode = "single" if base is None else self.options.mode
        self.base_wait_s = base_wait_s
        self._specs = {"rover": rover, "base": base}
        self._roles = ("rover",) if base is None else ("rover", "base")
        self._stop = threading.Event()
        self.inbox = Inbox(self._roles)
        self._sources = self._make_sources()
        self.max_retries = max_retries
        self.log_raw = log_raw
        self.time_hint = time_hint
        self.epoch_timeout_s = epoch_timeout_s
        self.nav = EphemerisStore()
        self._nav_files = list(nav)
        self._nav_given = EphemerisStore()   # the --nav files' alone (checked at the first epoch)
        from gnss.models.geoid import GeoidGrid, resolve_geoid
        from tools.live.outputs import OutputContext, make_output

        self.geoid = geoid if isinstance(geoid, GeoidGrid) or geoid is None else resolve_geoid(geoid)
        ctx = OutputContext(mode=self.mode, options=self.options, enu=enu,
                            time_format=time_format,
                            inputs=[str(s) for s in self._sources.values()],
                            spp_options=spp_options, geoid=self.geoid)
        self.outputs = [make_output(o, ctx) for o in outputs]
        self._readers: dict[str, StreamReader] = {}
        self._engine: threading.Thread | None = None
        self._raw: dict[str, RawLog] = {}
        self._solver = self._spp = None
        self._spp_options = spp_options
        self._matcher = BaseMatcher()
        self._lag = BaseLag(base_wait_s)
        self._inputs: dict[str, StreamInput] = {}
        self._pending: _Pending | None = None
        self._last_rover_t = -math.inf
        self._records = SolverRecords(self.options, self.nav)
        self._last: LiveSolution | None = None
        self._far_told = False   # the long-baseline note (gnss.rtk.limits) decided
        self._gap_told = False   # the rover/base time mismatch warned of
        self._failed_outputs: set = set()   # outputs whose write error was shown
        self._rover_pvt = None   # the rover receiver's newest own fix (UBX NAV-PVT), for _gga
        self._reasons: collections.Counter = collections.Counter()  # (status, reason group) -> epochs
        self._lat = collections.deque(maxlen=100000)
        self._counts: collections.Counter = collections.Counter()
        self._feed = SolutionFeed(on_solution, queue_size, self._counts)
        self.error = ""
        self.started = self.finished = False
        self._gc = IdleCollector() if idle_gc else None

    # ------------------------------------------------------------------------------------
    def _make_sources(self) -> dict[str, Source]:
        specs = {}
        for role in self._roles:
            s = self._specs[role]
            specs[role] = s if isinstance(s, (Source, StreamSpec)) else parse_input(str(s))
        files = [s for s in specs.values() if isinstance(s, StreamSpec) and s.kind == "file"]
        clocks: dict[float, ReplayClock] = {}
        for sp in files:  # replays at one speed share a clock: their epochs keep their offsets
            n = sum(1 for f in files if f.speed == sp.speed)
            clocks.setdefault(sp.speed, ReplayClock(sp.speed, n))
        out = {}
        for role, s in specs.items():
            if isinstance(s, Source):
                out[role] = s
            else:
                out[role] = make_source(s, clocks.get(s.speed) if s.kind == "file" else None,
                                        **({"gga": self._gga} if s.kind == "ntrip" else {}))
        return out

    def _gga(self) -> str | None:
        """:func:`tools.live.ntrip.upstream_gga` of the newest solution and the rover stream."""
        from tools.live.ntrip import upstream_gga

        rover = self._inputs.get("rover")
        return upstream_gga(self._last.solution if self._last is not None else None,
                            rover.dec.receiver_gga if rover is not None else None, self._rover_pvt,
                            self.geoid)

    # ------------------------------------------------------------------------------------
    def start(self) -> "LiveSession":
        """Open the outputs (errors raise here), load ``nav`` files, start the threads."""
        if self.started:
            return self
        from gnss.io.reader import read_log

        for path in self._nav_files:
            d = read_log(path, time_hint=self.time_hint)
            what, got = d.left_out(), d.nav
            if what:
                log.warning("--nav %s: %s; `coopland info` lists them", path, what)
            self._nav_given.merge(got)
            self.nav.merge(got)
        if self.mode == "single":
            from gnss.spp.solver import SppOptions, SppSolver

            self._spp = SppSolver(self.nav, self._spp_options or SppOptions())
        else:
            from gnss.rtk import RtkSolver

            self._solver = RtkSolver(self.options)
            self._records.attach(self._solver)
            # loaded lazily by the first integer search, the kernels cost the first RTK epoch
            # ~1 s (numba and the cached machine code), and the 10 rover epochs behind it queued
            from gnss.ambiguity import compile_kernels

            compile_kernels()
        opened = []
        try:
            for o in self.outputs:
                o.open()
                opened.append(o)
        except BaseException:
            for o in opened:
                o.close()
            raise
        for role, src in self._sources.items():
            raw = RawLog(self.log_raw, role) if self.log_raw else None
            if raw is not None:
                self._raw[role] = raw
            r = self._readers[role] = StreamReader(role, src, self.inbox, self._stop, raw,
                                                   self.max_retries)
            self._inputs[role] = StreamInput(role, self.inbox, r.stats, src.realtime,
                                             self.time_hint, self.epoch_timeout_s)
        self.started = True
        self._t_start = time.monotonic()
        if self._gc is not None:
            self._gc.start()   # before any byte: its first full collection takes a while
        self._engine = threading.Thread(target=self._engine_main, name="live-engine",
                                        daemon=True)
        self._engine.start()
        for r in self._readers.values():
            r.start()
        return self

    def stop(self) -> None:
        """Ask every thread to finish (returns at once; safe from any thread or a signal)."""
        self._stop.set()
        self.inbox.wake()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the session has finished (the rover stream ended, a stream failed
        fatally, or stop()); whether it has."""
        if self._engine is None:
            return True
        self._engine.join(timeout)
        return not self._engine.is_alive()

    def close(self, timeout: float = 10.0) -> None:
        """Stop, join the threads, flush and close every output and raw log."""
        self.stop()
        end = time.monotonic() + timeout
        for t in [*self._readers.values(), self._engine]:
            if t is not None and t.is_alive():
                t.join(max(0.0, end - time.monotonic()))
        for o in self.outputs:
            try:
                o.close()
            except OSError as e:
                log.warning("closing %s: %s", o, e)
        for raw in self._raw.values():
            raw.close()
            if raw.lost:
                log.error("raw log of the %s: %d of %d bytes received could not be logged",
                          raw.stream, raw.lost, raw.lost + raw.bytes)

    def run(self) -> LiveStatus:
        """start(), wait for the end, close(); the final status."""
        self.start()
        try:
            self.wait()
        finally:
            self.close()
        return self.status()

    def __enter__(self) -> "LiveSession":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------------------------
    def solutions(self, timeout: float | None = None) -> Iterator[LiveSolution]:
        """The solutions, as they come, until the session ends (``timeout``: longest wait
        for one [s], then the iterator ends)."""
        return self._feed.solutions(timeout)

    __iter__ = solutions

    def asolutions(self):
        """``async for sol in session.asolutions()``: the solutions in an asyncio loop."""
        return self._feed.asolutions()

    # ------------------------------------------------------------------------------------
    def stream_stats(self) -> tuple[StreamStats, ...]:
        return tuple(r.stats.snapshot() for r in self._readers.values())

    def status(self, window_s: float = 10.0) -> LiveStatus:
        """A snapshot for the status line: the last solution, latency over the last
        ``window_s`` seconds, per-stream bytes/rejects/reconnects, counters."""
        now = time.monotonic()
        recent = [lat for t, lat in list(self._lat) if now - t <= window_s]
        p50, pmax = latency_stats(recent)
        last = self._last
        return LiveStatus(mode=self.mode, epochs=self._counts["epochs"],
                          last=last, latency_ms_p50=p50, latency_ms_max=pmax,
                          streams=self.stream_stats(), counts=dict(self._counts),
                          reasons=self.reasons(),
                          running=self.started and not self.finished, error=self.error)

    def reasons(self) -> dict[str, dict[str, int]]:
        """Why epochs had no solution or only a single-point one: {"none"|"single": {reason
        group (gnss.solution.model.reason_group): epochs}}, most frequent first."""
        out: dict[str, dict[str, int]] = {}
        snap = dict(self._reasons)   # one C-level copy: the engine thread adds to it meanwhile
        for (status, why), n in sorted(snap.items(), key=lambda kv: -kv[1]):
            out.setdefault(status, {})[why] = n
        return out

    def latencies_s(self) -> list[float]:
        """Latency of every solution so far [s]: rover epoch's last byte in -> written."""
        return [lat for _, lat in list(self._lat)]

    # ------------------------------------------------------------------------------------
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

