"""The runtime's clock and the alignment of each MAVLink system's time stamps to it.

Two clocks, one interface (``now()`` in runtime seconds, ``wall(dt)`` for how many wall seconds a
runtime interval lasts, ``observe(t_src, mono)`` fed with the vehicle's own time stamps):

* ``WallClock``: ``time.monotonic()``. For real flights: the autopilot runs in real time.
* ``AutopilotClock``: the vehicle's ``time_boot_ms``, extrapolated between its messages at the
  measured autopilot/wall rate. For SITL with ``--speedup`` > 1 every ArduPilot timeout
  (GUID_TIMEOUT, the land detector, FOLLOW's) runs in simulated seconds, and the achieved
  speedup is below the requested one and varies with the machine's load, so the 10 Hz loop must
  run on the autopilot's time, not the host's. Through a link outage it keeps running at the
  last measured rate, so telemetry ages still grow.

``TimeAlign`` maps one system's own time stamps (``time_boot_ms``, ``time_usec``) onto the
runtime clock: offset = the smallest (receipt time - source time) seen over a sliding window,
i.e. the least-delayed message defines the offset (as NTP's minimum-delay filter does); the
latency of every other message then shows as the age of its data instead of shifting its time.
A source time running backwards by more than a second (an autopilot reboot) restarts it.
MAVLink's TIMESYNC would need the other system to answer, which a ship or a GNSS platform does
not; this works for every stream.
"""
from __future__ import annotations

import math
import time
from collections import deque


class WallClock:
    """Runtime time = time.monotonic() (s)."""

    name = "wall"

    def now(self) -> float:
        return time.monotonic()

    def wall(self, dt: float) -> float:
        return dt

    @property
    def rate(self) -> float:
        return 1.0

    def observe(self, t_src: float, mono: float) -> None:
        pass

    def ready(self) -> bool:
        return True


class AutopilotClock:
    """Runtime time = the autopilot's time (s), t = rate * mono + offset, where rate is the
    autopilot/wall ratio over the last ``window_s`` wall seconds and offset puts the
    least-delayed message of that window exactly on its own time stamp. ``now()`` never runs
    backwards."""

    name = "autopilot"
    RATE_MIN, RATE_MAX = 0.02, 100.0

    def __init__(self, window_s: float = 2.0, refit_s: float = 0.05):
        self.window_s, self.refit_s = float(window_s), float(refit_s)
        self._obs: deque = deque()
        self._rate = 1.0
        self._offset: float | None = None
        self._fit_mono = -math.inf
        self._last_now = -math.inf
        self.resets = 0

    @property
    def rate(self) -> float:
        return self._rate

    def ready(self) -> bool:
        return self._offset is not None

    def observe(self, t_src: float, mono: float) -> None:
        if not (math.isfinite(t_src) and math.isfinite(mono)):
            return
        if self._obs and t_src < self._obs[-1][0] - 1.0:
            self._obs.clear()  # the autopilot restarted: its time began again
            self._last_now = -math.inf
            self.resets += 1
        self._obs.append((t_src, mono))
        while self._obs and self._obs[0][1] < mono - self.window_s:
            self._obs.popleft()
        if self._offset is None or mono - self._fit_mono >= self.refit_s:
            self._fit(mono)

    def _fit(self, mono: float) -> None:
        t0, m0 = self._obs[0]
        t1, m1 = self._obs[-1]
        if m1 - m0 > 0.25 and t1 > t0:
            self._rate = min(max((t1 - t0) / (m1 - m0), self.RATE_MIN), self.RATE_MAX)
        r = self._rate
        self._offset = max(t - r * m for t, m in self._obs)
        self._fit_mono = mono

    def now(self) -> float:
        if self._offset is None:
            raise RuntimeError("AutopilotClock: no time stamp from the autopilot yet")
        t = self._rate * time.monotonic() + self._offset
        if t < self._last_now:
            t = self._last_now
        self._last_now = t
        return t

    def wall(self, dt: float) -> float:
        return dt / self._rate


class TimeAlign:
    """Source time (s) -> runtime time (s) for one MAVLink system (see the module docstring).
    window_s: runtime seconds over which the minimum is kept (two buckets: the offset follows
    a slow drift between the clocks within one to two windows)."""

    def __init__(self, window_s: float = 5.0):
        self.window_s = float(window_s)
        self._cur = math.inf
        self._prev = math.inf
        self._bucket_t = -math.inf
        self._last_src = -math.inf
        self.resets = 0

    @property
    def offset(self) -> float:
        return min(self._cur, self._prev)

    def ready(self) -> bool:
        return math.isfinite(self.offset)

    def observe(self, t_src: float, t_rx: float) -> float:
        """Record a message stamped t_src (source s) received at t_rx (runtime s); returns its
        time on the runtime clock."""
        if t_src < self._last_src - 1.0:
            self._cur = self._prev = math.inf  # the source restarted
            self._bucket_t = -math.inf
            self.resets += 1
        self._last_src = t_src
        if t_rx - self._bucket_t >= self.window_s:
            self._prev, self._cur, self._bucket_t = self._cur, math.inf, t_rx
        self._cur = min(self._cur, t_rx - t_src)
        return t_src + self.offset
