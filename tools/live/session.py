"""``LiveSession``: rover (+ base) byte streams in, :class:`LiveSolution` s out, in real time.

Threads: one :class:`~tools.live.reader.StreamReader` per input (bytes -> raw log -> the
inbox) and one engine thread (:mod:`tools.live.engine`) that decodes every input
(:class:`~tools.live.streams.StreamInput`: one observation source per stream), applies
navigation data and station records as they arrive, matches each rover epoch with a base
epoch by post-processing's rule (:mod:`tools.live.matching`), runs the project's incremental
:class:`gnss.rtk.RtkSolver` (or :class:`gnss.spp.SppSolver` without a base), writes the
outputs and hands the solution to the callback, the iterator and async iterators. Decoding
and solving in one thread is what keeps the latency down: a reader thread decoding beside
the solve would take the interpreter from it, and the engine decodes only as far as it needs
(a rover epoch, then its base epoch), the ephemerides that follow them after the solve.
Nothing here prints: problems go to the ``coopland.live`` logger and into :meth:`status`.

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
from typing import Callable, Iterable, Iterator

from gnss.models.ephemeris import EphemerisStore
from gnss.rtk import RtkOptions
from gnss.time import GPSTime

from tools.live.engine import SessionEngine
from tools.live.feed import SolutionFeed
from tools.live.idle_gc import IdleCollector
from tools.live.matching import BaseLag, BaseMatcher
from tools.live.pacing import ReplayClock
from tools.live.rawlog import RawLog
from tools.live.solver_records import SolverRecords
from tools.live.reader import Inbox, StreamReader, StreamStats
from tools.live.streams import StreamInput
from tools.live.spec import StreamSpec, parse_input
from tools.live.status import LiveStatus, LiveSolution, latency_stats
from tools.live.transports import Source, make_source

log = logging.getLogger("coopland.live")


class LiveSession(SessionEngine):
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
        self._pending = None   # the rover epoch waiting for its base (SessionEngine)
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
