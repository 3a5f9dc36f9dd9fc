"""``--platform live:SPEC``: the platform seen through ``coopland live``'s moving baseline.

``coopland live --mode moving-base`` solves the baseline from the platform's receiver (the
moving base) to the drone's (the rover) and writes one JSON object per epoch
(``--out json+udp://HOST:PORT`` or ``json+tcpsrv://:PORT``; tools.live.outputs.solution_record).
This source reads that stream (SPEC: one of tools.live's input forms, ``udp://[HOST]:PORT`` to
receive the datagrams, ``tcp://HOST:PORT`` to connect to a ``json+tcpsrv`` output) and turns each
*fixed* baseline into an estimation.RelativeBaseline (drone antenna minus platform antenna, ENU m)
on the runtime clock. Float and single solutions are counted, not fused: the simulator's EKF is
fed by fixed baselines only, and a float baseline's metre-level error is what the supervisor's
quality rule is there to keep out of the descent.

Heights follow the MAVLink platform's definitions (tools.cli.fly): the relative height above the
deck is ``up - landed_height_m - deck_height_m`` (landed_height: the drone's antenna above the
deck standing on it; deck_height: the deck above the platform's antenna).

Time: the solution's GPST epoch is mapped onto the runtime clock by tools.fly.clock.TimeAlign
(least-delayed record of a sliding window), so it needs the wall clock (``--clock wall``).

The platform has no absolute state of its own here: its first state is the drone's reported
position minus the baseline, its velocity the drone's minus the baseline's rate over the last
records (least squares). A platform reached this way is predicted, never commanded.
"""
from __future__ import annotations

import json
import math
from collections import Counter, deque

import numpy as np

from control.quadboat.vehicle import BoatCommand
from estimation import RelativeBaseline, SharedState
from tools.fly.clock import TimeAlign
from tools.fly.frames import LocalFrame, ned_to_enu

GPS_WEEK_S = 604800.0
LINE_MAX = 1 << 16          # a JSON record longer than this is not one of coopland live's
VEL_WINDOW_S = 2.0          # baselines the platform's first velocity is fitted over
VEL_MIN_SPAN_S = 0.4
SD_MIN_M = 0.005            # floor of a reported sigma (a 0 m sigma would make the filter overconfident)
SD_MAX_M = 10.0
INIT_VEL_SIGMA = 0.3        # m/s, the fitted first velocity
RECONNECT_EVERY_S = 1.0     # a lost tcp:// stream is reopened at most this often ...
RECONNECT_TIMEOUT_S = 0.05  # ... waiting this long for the connection


def parse_live_spec(spec: str):
    """'udp://[HOST]:PORT' or 'tcp://HOST:PORT' (after 'live:') -> tools.live StreamSpec;
    ValueError naming the accepted forms."""
    from tools.live.spec import SpecError, parse_input

    forms = "live:udp://[HOST]:PORT (coopland live --out json+udp://...) or live:tcp://HOST:PORT " \
            "(coopland live --out json+tcpsrv://:PORT)"
    try:
        s = parse_input(spec)
    except SpecError as exc:
        raise ValueError(f"--platform live:{spec}: {exc}; expected {forms}") from None
    if s.kind not in ("udp", "tcp"):
        raise ValueError(f"--platform live:{spec}: a {s.kind} stream cannot carry coopland live's solutions "
                         f"to coopland fly; expected {forms}")
    return s


def read_record(line: bytes):
    """One JSON line of coopland live -> (gpst_s, q, enu (3,), sd (3,)) or a str saying why not."""
    try:
        r = json.loads(line)
    except (ValueError, UnicodeDecodeError) as exc:
        return f"not JSON ({exc.__class__.__name__})"
    if not isinstance(r, dict):
        return "not a JSON object"
    try:
        week, tow, q = r["week"], r["tow"], r["q"]
    except KeyError as exc:
        return f"no field {exc.args[0]!r}"
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (week, tow, q)):
        return "week/tow/q not numbers"
    if not (math.isfinite(tow) and 0 <= week < 10000 and 0.0 <= tow < GPS_WEEK_S):
        return f"time out of range (week {week}, tow {tow})"
    if q != 1:
        return {2: "float solution (not fused)", 5: "single solution (not fused)", 0: "no solution"}.get(
            int(q), f"solution status {q} (not fused)")
    enu, sd = r.get("enu"), r.get("sd_enu")
    if not (isinstance(enu, list) and isinstance(sd, list) and len(enu) == 3 and len(sd) == 3):
        return "fixed solution without a baseline (enu, sd_enu): not a moving-base solution"
    try:
        e, s = np.array(enu, float), np.array(sd, float)
    except (TypeError, ValueError):
        return "enu/sd_enu not numbers"
    if not (np.isfinite(e).all() and np.isfinite(s).all()):
        return "non-finite baseline or sigma"
    if float(np.abs(e).max()) > 1e4 or float(s.min()) < 0.0 or float(s.max()) > SD_MAX_M:
        return f"baseline or sigma out of range ({e.tolist()}, {s.tolist()} m)"
    return week * GPS_WEEK_S + tow, 1, e, np.maximum(s, SD_MIN_M)


class LivePlatform:
    """The platform through coopland live's moving baseline (see the module docstring).
    tel: the vehicle's tools.fly.telemetry.Telemetry (its position and velocity anchor the
    platform's first state); source: a tools.live byte source (default: made from spec);
    counts: baselines taken, and records refused by reason."""

    commandable = False

    def __init__(self, spec, tel, clock, landed_height_m: float = 0.0, deck_height_m: float = 0.0, source=None,
                 pos_sigma_m: float = 0.1):
        from tools.live.transports import make_source

        self.spec, self.tel, self.clock = spec, tel, clock
        self.name = f"live:{spec.redacted()}"
        self.deck_height_m = float(deck_height_m)
        self.src = source if source is not None else make_source(spec)
        if hasattr(self.src, "connect_timeout"):
            self.src.connect_timeout = RECONNECT_TIMEOUT_S  # a reconnect happens inside the 50 Hz loop
        self.src.open()  # OSError (nothing listening) is the user's error, named by tools.cli.main
        self._open, self._retry_t = True, -math.inf
        self.counts: Counter = Counter()
        self.align = TimeAlign()
        self.frame: LocalFrame | None = None
        self.pos_sigma_m = float(pos_sigma_m)
        self._buf = b""
        self._queue: list = []
        self.recent: deque = deque()   # (t runtime s, baseline (3,)) of the last VEL_WINDOW_S
        self.latest: RelativeBaseline | None = None
        self.t_rx = -math.inf
        self.set_landed_height(landed_height_m)

    def close(self) -> None:
        self.src.close()

    def set_landed_height(self, h: float) -> None:
        """The drone's antenna above the deck standing on it (m): relative heights from now on."""
        self.landed_height_m = float(h)
        self.offset_up = self.landed_height_m + self.deck_height_m
        self.recent.clear()

    def measure_landed_height(self, link, n: int = 10, timeout_s: float = 10.0) -> float:
        """Standing on the deck: the median up component of the next n fixed baselines minus
        the deck height (m). link: pumped meanwhile (tools.fly.link.MavLink); TimeoutError
        naming the stream when they do not come."""
        ups: list = []
        self.set_landed_height(0.0)
        self.offset_up = 0.0  # the raw up component
        self._queue = []

        def enough():
            self.pump(self.clock.now())
            ups.extend(float(z.baseline[2]) for z in self._queue)
            self._queue = []
            return len(ups) >= n
        link.wait(enough, timeout_s, f"{n} fixed baselines from {self.name}")
        return float(np.median(ups)) - self.deck_height_m

    # ---------------------------------------------------------------- reading
    def pump(self, now: float) -> None:
        """Read what the stream holds (without waiting) and queue its fixed baselines, stamped
        on the runtime clock; now: runtime s of the read."""
        if not self._open:
            self._reopen(now)
            if not self._open:
                return
        for _ in range(64):  # bounded: a flood of datagrams must not hold the 50 Hz loop
            try:
                data = self.src.read(0.0)
            except OSError as exc:  # ConnectionError included: a tcp:// source is reopened later
                self.counts[f"stream lost: {exc.__class__.__name__}"] += 1
                self.src.close()
                self._open, self._retry_t, self._buf = False, now, b""
                return
            if not data:
                return
            self._buf += data
            *lines, self._buf = self._buf.split(b"\n")
            if len(self._buf) > LINE_MAX:
                self.counts["over-long line dropped"] += 1
                self._buf = b""
            for line in lines:
                if line.strip():
                    self._record(line, now)

    def _reopen(self, now: float) -> None:
        if now - self._retry_t < RECONNECT_EVERY_S:
            return
        self._retry_t = now
        try:
            self.src.open()
            self._open = True
            self.counts["reconnected"] += 1
        except OSError:
            self.counts["reconnect failed"] += 1

    def _record(self, line: bytes, now: float) -> None:
        r = read_record(line)
        if isinstance(r, str):
            self.counts[r] += 1
            return
        gpst, _, enu, sd = r
        t = self.align.observe(gpst, now)
        if self.latest is not None and t <= self.latest.t:
            self.counts["not newer than the last baseline"] += 1
            return
        b = enu.copy()
        b[2] -= self.offset_up
        z = RelativeBaseline(t, b, np.diag(sd ** 2))
        self.counts["baselines"] += 1
        self.latest, self.t_rx = z, now
        self._queue.append(z)
        self.recent.append((t, b))
        while self.recent and self.recent[0][0] < t - VEL_WINDOW_S:
            self.recent.popleft()

    # ---------------------------------------------------------------- PlatformSource
    def start(self, frame: LocalFrame) -> None:
        self.frame = frame
        self._queue = []

    def origin(self):
        """(lat deg, lon deg, alt m) for the runtime's local frame once a first state exists,
        else None: the drone's reported position (the frame only has to be local; heights
        come out relative)."""
        if self.clock.ready():
            self.pump(self.clock.now())
        pos = self.tel.latest.get(("vehicle", "position"))
        if pos is None or self._fit() is None:
            return None
        return pos.lat, pos.lon, pos.alt

    def _fit(self):
        """(baseline at the newest record, its rate m/s) by least squares over the recent
        records, or None while they span less than VEL_MIN_SPAN_S."""
        if len(self.recent) < 3 or self.recent[-1][0] - self.recent[0][0] < VEL_MIN_SPAN_S:
            return None
        t = np.array([r[0] for r in self.recent])
        b = np.array([r[1] for r in self.recent])
        tc = t - t[-1]
        A = np.stack([np.ones_like(tc), tc], axis=1)
        coef, *_ = np.linalg.lstsq(A, b, rcond=None)
        return coef[0], coef[1]

    def initial(self):
        pos = self.tel.latest.get(("vehicle", "position"))
        fit = self._fit()
        if pos is None or fit is None or self.frame is None:
            return None
        b, bdot = fit
        p_drone = self.frame.enu(pos.lat, pos.lon, pos.alt)
        p_drone[2] -= self.landed_height_m  # the drone's height as the estimator has it (above the deck)
        v_drone = ned_to_enu([pos.vn, pos.ve, pos.vd])
        cov = np.diag([self.pos_sigma_m ** 2] * 3 + [INIT_VEL_SIGMA ** 2] * 3)
        cov[:3, :3] += self.latest.cov
        b = b + bdot * (pos.t - self.recent[-1][0])  # the baseline at the drone's position time
        return SharedState(pos.t, "boat", p_drone - b, v_drone - bdot, cov), None

    def poll(self) -> list:
        self.pump(self.clock.now())
        q, self._queue = self._queue, []
        return q

    def send(self, t: float, cmd: BoatCommand) -> bool:
        return False
