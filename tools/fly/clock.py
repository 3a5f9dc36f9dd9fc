"""The runtime's clock and the alignment of each MAVLink system's time stamps to it.

Two clocks, one interface (``now()`` in runtime seconds, ``wall(dt)`` for how many wall seconds a
runtime interval lasts, ``observe(t_src, mono)`` fed with the vehicle's own time stamps):

* ``WallClock``: ``time.monotonic()``. For real flights: the autopilot runs in real time.
* ``AutopilotClock``: the vehicle's ``time_boot_ms`` (ATTITUDE, 50 Hz), extrapolated between its
  messages at the measured autopilot/wall rate. For SITL with ``--speedup`` > 1 every ArduPilot timeout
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
    """Runtime time = the autopilot's time (s): t = t_a + rate * (mono - m_a), anchored on the
    least-delayed of the last second's messages (t_a their time stamp, m_a their receipt),
    with rate the median of the autopilot/wall slopes between messages ~2 s apart over the
    last ``window_s``: a burst of messages that queued up while this process was descheduled
    arrives with compressed receipt times and moves a few slopes, not the median. ``now()``
    never runs backwards."""

    name = "autopilot"
    RATE_MIN, RATE_MAX = 0.02, 100.0

    def __init__(self, window_s: float = 10.0, sample_s: float = 0.1, span_s: float = 2.0):
        self.window_s, self.sample_s, self.span_s = float(window_s), float(sample_s), float(span_s)
        self._pts: deque = deque()   # (t_src, mono), one per sample_s
        self._recent: deque = deque()  # every observation of the last second
        self._rate = 1.0
        self._anchor: tuple | None = None
        self._last_now = -math.inf
        self.resets = 0

    @property
    def rate(self) -> float:
        return self._rate

    def ready(self) -> bool:
        return self._anchor is not None

    def observe(self, t_src: float, mono: float) -> None:
        if not (math.isfinite(t_src) and math.isfinite(mono)):
            return
        if self._recent and t_src < self._recent[-1][0] - 1.0:
            self._pts.clear()  # the autopilot restarted: its time began again
            self._recent.clear()
            self._last_now = -math.inf
            self.resets += 1
        self._recent.append((t_src, mono))
        while self._recent[0][1] < mono - 1.0:
            self._recent.popleft()
        refit = self._anchor is None or self._anchor[1] < mono - 1.0
        if not self._pts or mono - self._pts[-1][1] >= self.sample_s:
            self._pts.append((t_src, mono))
            while self._pts[0][1] < mono - self.window_s:
                self._pts.popleft()
            self._fit_rate()
            refit = True
        r = self._rate
        if refit:
            self._anchor = max(self._recent, key=lambda x: x[0] - r * x[1])
        elif t_src - r * mono >= self._anchor[0] - r * self._anchor[1]:
            self._anchor = (t_src, mono)

    def _fit_rate(self) -> None:
        pts = self._pts
        k = max(1, int(round(self.span_s / self.sample_s)))
        if len(pts) <= k:
            return
        slopes = [(pts[i + k][0] - pts[i][0]) / (pts[i + k][1] - pts[i][1]) for i in range(len(pts) - k)
                  if pts[i + k][1] - pts[i][1] > 0.5 * self.span_s]
        if slopes:
            slopes.sort()
            self._rate = min(max(slopes[len(slopes) // 2], self.RATE_MIN), self.RATE_MAX)

    def now(self) -> float:
        if self._anchor is None:
            raise RuntimeError("AutopilotClock: no time stamp from the autopilot yet")
        t_a, m_a = self._anchor
        t = t_a + self._rate * (time.monotonic() - m_a)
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
