"""One thread per input: open (reconnecting with backoff), read, log raw, decode, hand over.

Bytes go to the raw log first (nothing received is lost), then through the project's
incremental :class:`gnss.io.reader.StreamDecoder`; the decoded objects go to the session's
:class:`Inbox` stamped with the arrival time of the chunk that completed them. A dropped
peer or a vanished device is retried after 1, 2, 4 ... 30 s (reset once data flows again);
``max_retries`` failed attempts in a row end the stream.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from dataclasses import dataclass, field, replace

from gnss.io.reader import StreamDecoder
from gnss.obs import Epoch

from tools.live.rawlog import RawLog
from tools.live.transports import Source, StreamEnded, StreamFatal, backoff_delays

log = logging.getLogger("coopland.live")
READ_TIMEOUT_S = 0.2
INBOX_MAX = 20000  # objects queued per stream before its reader waits for the session
YIELD_MAX_S = 0.05  # longest a live reader defers decoding to a running solve


@dataclass
class StreamStats:
    """Counters of one input (read by the status line; plain ints, updated by its reader).
    ``state``: connecting, up, retrying, ended (end of file), failed (gave up / fatal)."""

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

    def snapshot(self) -> "StreamStats":
        return replace(self)


@dataclass
class Item:
    """A decoded object with the arrival of the chunk that completed it: ``mono``
    (time.monotonic) and ``wall`` (time.time, UTC epoch seconds)."""

    obj: object
    mono: float
    wall: float


@dataclass
class Inbox:
    """Per-stream FIFOs of decoded objects and the condition the session waits on."""

    roles: tuple[str, ...]
    cv: threading.Condition = field(default_factory=threading.Condition)
    solves: int = 0  # epochs the session has solved (readers wait on it, see YIELD_MAX_S)
    queues: dict = field(default_factory=dict)
    ended: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for r in self.roles:
            self.queues[r] = collections.deque()
            self.ended[r] = False

    def put(self, role: str, items: list[Item], stop: threading.Event) -> None:
        with self.cv:
            while len(self.queues[role]) > INBOX_MAX and not stop.is_set():
                self.cv.wait(0.2)
            self.queues[role].extend(items)
            self.cv.notify_all()

    def solved(self) -> None:
        with self.cv:
            self.solves += 1
            self.cv.notify_all()

    def wait_solve(self, after: int, timeout: float) -> None:
        """Wait until more than ``after`` epochs are solved, at most ``timeout`` s."""
        end = time.monotonic() + timeout
        with self.cv:
            while self.solves <= after:
                left = end - time.monotonic()
                if left <= 0:
                    return
                self.cv.wait(left)

    def end(self, role: str) -> None:
        with self.cv:
            self.ended[role] = True
            self.cv.notify_all()


class StreamReader(threading.Thread):
    """Reads ``source`` for ``role`` until ``stop`` is set, the file ends or it gives up."""

    def __init__(self, role: str, source: Source, inbox: Inbox, stop: threading.Event,
                 time_hint=None, raw: RawLog | None = None, max_retries: int | None = None,
                 epoch_timeout_s: float | None = 1.0) -> None:
        super().__init__(name=f"live-{role}", daemon=True)
        self.role, self.source, self.inbox, self.stop = role, source, inbox, stop
        self.raw = raw
        self.max_retries = max_retries
        self.dec = StreamDecoder(time_hint, epoch_timeout_s if source.realtime else None)
        self.stats = StreamStats(role, source.spec.redacted())
        self.fatal: str = ""

    def _push(self, objs: list, mono: float, wall: float) -> None:
        if objs:
            self.inbox.put(self.role, [Item(o, mono, wall) for o in objs], self.stop)

    def _count(self) -> None:
        st, fr = self.stats, self.dec.framer
        st.rejected_bytes = fr.rejected_bytes
        st.problems = len(self.dec.rtcm.problems) + len(self.dec.ubx.problems)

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
                self._push(self.dec.finish(), time.monotonic(), time.time())
                self._count()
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
                self._push(self.dec.poll(), time.monotonic(), time.time())
                continue
            mono, wall = time.monotonic(), time.time()
            if self.raw is not None:
                self.raw.write(data)
            st.bytes_in += len(data)
            st.last_data = mono
            objs: list = []
            for o in self.dec.feed_iter(data):
                objs.append(o)
                if isinstance(o, Epoch):
                    st.epochs += 1
                    n = self.inbox.solves
                    self._push(objs, mono, wall)
                    objs = []
                    if self.source.realtime:
                        # what follows (ephemerides) can wait for the solve this epoch
                        # allows: decoding them meanwhile would only share the GIL with it
                        self.inbox.wait_solve(n, YIELD_MAX_S)
            self._count()
            self._push(objs, mono, wall)

    def _give_up(self, why: str) -> None:
        self.fatal = why
        self.stats.state, self.stats.error = "failed", why
        log.error("%s: %s", self.role, why)


def _why(e: BaseException) -> str:
    text = str(e) or type(e).__name__
    return text.splitlines()[0]
