"""The typed values a live session hands out: each solution and the session's status."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gnss.solution.model import STATUS_NAMES, Solution
from gnss.time import GPSTime

from tools.live.reader import StreamStats


@dataclass(frozen=True)
class LiveSolution:
    """One rover epoch's solution as the session produced it.

    ``solution``: the :class:`gnss.solution.Solution` (GPST time, ECEF ``pos`` [m], ``cov``,
    ``base_pos`` of the reference, status 1 fix / 2 float / 5 single / 0 none, ``age_s``,
    ``ratio``, ``reason``). ``received_mono`` / ``received_wall``: when the rover epoch's
    last byte arrived (time.monotonic; time.time, UTC epoch seconds); ``decoded_mono``: when
    the epoch was decoded; ``solve_start_mono``: when its solve began (its base data final
    or waited for long enough); ``solved_mono``: when the solution was ready (before the
    outputs). ``base_time``: the base epoch used (None:
    none); ``base_late``: solved without waiting for a base epoch of the same time (it was
    late or missing beyond ``base_wait_s``).
    """

    solution: Solution
    index: int
    mode: str
    received_mono: float
    received_wall: float
    solved_mono: float
    base_time: GPSTime | None = None
    base_late: bool = False
    decoded_mono: float = math.nan
    solve_start_mono: float = math.nan

    @property
    def time(self) -> GPSTime:
        return self.solution.time

    @property
    def status(self) -> int:
        return self.solution.status

    @property
    def status_name(self) -> str:
        return STATUS_NAMES.get(self.solution.status, str(self.solution.status))

    @property
    def pos(self) -> np.ndarray:
        return self.solution.pos

    @property
    def latency_s(self) -> float:
        """Rover epoch's last byte in -> solution ready [s]."""
        return self.solved_mono - self.received_mono

    @property
    def wait_s(self) -> float:
        """Rover epoch decoded -> its solve began [s]: the wait for the base data."""
        return self.solve_start_mono - self.decoded_mono

    @property
    def solve_s(self) -> float:
        """Duration of the solve [s]."""
        return self.solved_mono - self.solve_start_mono

    @property
    def baseline_enu(self) -> np.ndarray | None:
        """Rover - base in the base's ENU frame [m], or None without a reference."""
        s = self.solution
        if not s.ok or s.base_pos is None or not np.all(np.isfinite(s.pos)):
            return None
        from gnss.geodesy import ecef_to_enu

        return ecef_to_enu(s.pos, s.base_pos)

    @property
    def heading_deg(self) -> float | None:
        """Azimuth of the base -> rover vector [deg from true north, 0..360): the heading of
        a vehicle carrying the base antenna behind the rover antenna (moving base)."""
        enu = self.baseline_enu
        if enu is None or math.hypot(enu[0], enu[1]) < 1e-3:
            return None
        return math.degrees(math.atan2(enu[0], enu[1])) % 360.0


@dataclass(frozen=True)
class LiveStatus:
    """A snapshot of a session. ``last``: the newest solution; latency over a recent
    window [ms]; ``streams``: per-input counters; ``counts``: epochs per status name,
    ``base_late``, out-of-order epochs, output and callback errors; ``reasons``: why epochs
    had no solution or only a single one, {"none"|"single": {reason: epochs}}."""

    mode: str
    epochs: int
    last: LiveSolution | None
    latency_ms_p50: float
    latency_ms_max: float
    streams: tuple[StreamStats, ...] = ()
    counts: dict = field(default_factory=dict)
    reasons: dict = field(default_factory=dict)
    running: bool = False
    error: str = ""

    def to_dict(self) -> dict:
        """The status as one JSON-ready object (``coopland live --json``)."""
        last = self.last
        sol = None
        if last is not None:
            s = last.solution
            week, tow = s.time.week_tow(3)
            sol = {"time": s.time.iso(), "week": week, "tow": tow, "status": last.status_name,
                   "ns": s.ns, "age_s": _finite(s.age_s), "ratio": _finite(s.ratio),
                   "base_late": last.base_late}
        return {"mode": self.mode, "running": self.running, "epochs": self.epochs,
                "last": sol, "latency_ms_p50": _finite(self.latency_ms_p50),
                "latency_ms_max": _finite(self.latency_ms_max),
                "rejects_bytes": self.rejects, "reconnects": self.reconnects,
                "counts": dict(self.counts), "reasons": self.reasons, "streams": [st.to_dict() for st in self.streams],
                "error": self.error}

    @property
    def rejects(self) -> int:
        return sum(s.rejected_bytes for s in self.streams)

    @property
    def reconnects(self) -> int:
        return sum(s.reconnects for s in self.streams)

    def line(self) -> str:
        """One status line: mode, fix/float/single, satellites, age, ratio, latency p50/max,
        bytes in per stream, rejects, reconnects."""
        last = self.last
        if last is None:
            head = f"{self.mode}: waiting for the first rover epoch"
        else:
            s = last.solution
            head = (f"{self.mode} {last.time.iso()[11:19]} {last.status_name:6s} "
                    f"ns {s.ns:2d} age {s.age_s:4.1f}s ratio {s.ratio:5.1f}"
                    + (" base-late" if last.base_late else ""))
        lat = (f"lat {self.latency_ms_p50:.0f}/{self.latency_ms_max:.0f}ms"
               if math.isfinite(self.latency_ms_p50) else "lat -")
        streams = " ".join(f"{s.role} {_kb(s.bytes_in)}" + _source(s) +
                           ("" if s.state == "up" else f" ({s.state})") for s in self.streams)
        return (f"{head} | {lat} | {streams} | rejects {self.rejects} B | reconnects "
                f"{self.reconnects} | epochs {self.epochs}")


def _source(s: StreamStats) -> str:
    """' [RTCM MSM station 0]', with the sources left out: ' [UBX RXM-RAWX; not used: RTCM
    MSM station 0 230 epochs]'."""
    if not s.source:
        return ""
    other = ", ".join(f"{k} {n} epochs" for k, n in s.dropped.items())
    return f" [{s.source}" + (f"; not used: {other}]" if other else "]")


def _kb(n: int) -> str:
    return f"{n / 1024:.0f}kB" if n >= 10240 else f"{n}B"


def _finite(v: float, nd: int = 3):
    return round(float(v), nd) if math.isfinite(v) else None


def latency_stats(values_s: list[float]) -> tuple[float, float]:
    """Median and maximum [ms] of latencies [s]; NaN, NaN for none."""
    if not values_s:
        return math.nan, math.nan
    v = sorted(values_s)
    return 1e3 * v[len(v) // 2], 1e3 * v[-1]
