"""One thread per input: open (reconnecting with backoff), read, log raw, hand the bytes over.

Bytes go to the raw log first (nothing received is lost), then, stamped with their arrival
time, into the session's :class:`Inbox`; the session's engine decodes them (one thread decodes
and solves, so decoding never competes with a solve for the interpreter). A dropped peer or a
vanished device is retried after 1, 2, 4 ... 30 s (reset once data flows again);
``max_retries`` failed attempts in a row end the stream.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from dataclasses import dataclass, field, replace

from tools.live.rawlog import RawLog
from tools.live.transports import Source, StreamEnded, StreamFatal, backoff_delays

log = logging.getLogger("coopland.live")
READ_TIMEOUT_S = 0.2
INBOX_MAX_BYTES = 8 << 20  # bytes queued per stream before its reader waits for the session


@dataclass
class StreamStats:
    """Counters of one input (read by the status line; plain values, updated by its reader
    and, for what decoding finds, by the session). ``state``: connecting, up, retrying,
    ended (end of file), failed (gave up / fatal). ``source``: the observation source used
    (gnss.io.sources.source_key, e.g. "UBX RXM-RAWX", "RTCM MSM station 0"); ``dropped``:
    epochs of other sources in the stream (source -> epochs), left out."""

    role: str
    spec: str
    state: str = "connecting"
    bytes_in: int = 0
    rejected_bytes: int = 0
    problems: int = 0
    epochs: int = 0
    drops: int = 0
    reconnects: int = 0
    failed_attempts: int = 0
    error: str = ""
    last_data: float = 0.0  # monotonic time of the last chunk
    source: str = ""
    dropped: dict = field(default_factory=dict)
    realtime: bool = True  # False for a file replayed at speed=max (its data comes at once)

    def snapshot(self) -> "StreamStats":
        return replace(self, dropped=dict(self.dropped))

    def to_dict(self) -> dict:
        return {"role": self.role, "spec": self.spec, "state": self.state,
                "bytes_in": self.bytes_in, "rejected_bytes": self.rejected_bytes,
                "problems": self.problems, "epochs": self.epochs, "drops": self.drops,
                "reconnects": self.reconnects, "error": self.error, "source": self.source,
                "dropped_epochs": dict(self.dropped)}


@dataclass
class Chunk:
    """Bytes as read, with their arrival: ``mono`` (time.monotonic), ``wall`` (time.time)."""

    data: bytes
    mono: float
    wall: float


@dataclass
class Inbox:
    """Per-stream FIFOs of received chunks and the condition the session waits on."""

    roles: tuple[str, ...]
    cv: threading.Condition = field(default_factory=threading.Condition)
    queues: dict = field(default_factory=dict)
    queued: dict = field(default_factory=dict)   # bytes waiting per stream
    ended: dict = field(default_factory=dict)
    seq: int = 0   # counts puts and ends: a waiter that saw seq misses no wake-up

    def __post_init__(self) -> None:
        for r in self.roles:
            self.queues[r] = collections.deque()
            self.queued[r] = 0
            self.ended[r] = False

    def put(self, role: str, chunk: Chunk, stop: threading.Event) -> None:
        with self.cv:
            while self.queued[role] > INBOX_MAX_BYTES and not stop.is_set():
                self.cv.wait(0.2)
            self.queues[role].append(chunk)
            self.queued[role] += len(chunk.data)
            self.seq += 1
            self.cv.notify_all()

    def take(self, role: str) -> Chunk | None:
        """The oldest chunk of ``role`` (None: none waiting)."""
        with self.cv:
            q = self.queues[role]
            if not q:
                return None
            c = q.popleft()
            self.queued[role] -= len(c.data)
            self.cv.notify_all()
            return c

    def end(self, role: str) -> None:
        with self.cv:
            self.ended[role] = True
            self.seq += 1
            self.cv.notify_all()

    def wait_for_more(self, seen: int, timeout: float) -> None:
        """Wait until something was put or ended after ``seen`` (a value of ``seq``), or
        ``timeout`` s passed, or :meth:`wake`."""
        end = time.monotonic() + timeout
        with self.cv:
            while self.seq == seen:
                left = end - time.monotonic()
                if left <= 0:
                    return
                self.cv.wait(left)

    def wake(self) -> None:
        with self.cv:
            self.seq += 1
            self.cv.notify_all()


class StreamReader(threading.Thread):
    """Reads ``source`` for ``role`` until ``stop`` is set, the file ends or it gives up."""

    def __init__(self, role: str, source: Source, inbox: Inbox, stop: threading.Event,
                 raw: RawLog | None = None, max_retries: int | None = None) -> None:
        super().__init__(name=f"live-{role}", daemon=True)
        self.role, self.source, self.inbox, self.stop = role, source, inbox, stop
        self.raw = raw
        self.max_retries = max_retries
        self.stats = StreamStats(role, source.spec.redacted(), realtime=source.spec.realtime)
        self.fatal: str = ""

    def run(self) -> None:
        try:
            self._run()
        except Exception as e:  # a bug must not hang the session: end the stream, say why
            log.exception("%s %s: reader failed", self.role, self.stats.spec)
            self.fatal = self.fatal or f"{self.stats.spec}: {type(e).__name__}: {e}"
            self.stats.state, self.stats.error = "failed", self.fatal
        finally:
            self.source.close()
            self.inbox.end(self.role)

    def _run(self) -> None:
        st = self.stats
        delays = backoff_delays()
        opened_before = False
        while not self.stop.is_set():
            try:
                self.source.open()
            except StreamFatal as e:
                self._give_up(str(e))
                return
            except OSError as e:
                st.failed_attempts += 1
                if self.max_retries is not None and st.failed_attempts > self.max_retries:
                    self._give_up(f"{st.spec}: {_why(e)}; gave up after {self.max_retries} "
                                  "retries (--max-retries)")
                    return
                d = next(delays)
                st.state, st.error = "retrying", _why(e)
                log.warning("%s %s: cannot connect (%s); retry %d in %g s", self.role, st.spec,
                            _why(e), st.failed_attempts, d)
                self.stop.wait(d)
                continue
            if opened_before:
                st.reconnects += 1
                log.warning("%s %s: reconnected (%d)", self.role, st.spec, st.reconnects)
            else:
                log.info("%s %s: connected", self.role, st.spec)
            opened_before = True
            st.state, st.error, st.failed_attempts = "up", "", 0
            try:
                self._read_loop()
                return
            except StreamEnded:
                st.state = "ended"
                return
            except StreamFatal as e:
                self._give_up(str(e))
                return
            except OSError as e:  # ConnectionError included: the peer or device went away
                self.source.close()
                st.drops += 1
                st.state, st.error = "retrying", _why(e)
                if st.bytes_in and time.monotonic() - st.last_data < 60.0:
                    delays = backoff_delays()  # it was working: start again from 1 s
                d = next(delays)
                log.warning("%s %s: stream lost (%s); reconnecting in %g s", self.role,
                            st.spec, _why(e), d)
                self.stop.wait(d)

    def _read_loop(self) -> None:
        st = self.stats
        while not self.stop.is_set():
            data = self.source.read(READ_TIMEOUT_S)
            if data is None:
                continue
            mono, wall = time.monotonic(), time.time()
            if self.raw is not None:
                self.raw.write(data)
            st.bytes_in += len(data)
            st.last_data = mono
            self.inbox.put(self.role, Chunk(data, mono, wall), self.stop)

    def _give_up(self, why: str) -> None:
        self.fatal = why
        self.stats.state, self.stats.error = "failed", why
        log.error("%s: %s", self.role, why)


def _why(e: BaseException) -> str:
    text = str(e) or type(e).__name__
    return text.splitlines()[0]
