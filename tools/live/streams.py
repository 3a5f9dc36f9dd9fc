"""One input as the session's engine decodes it: received bytes in arrival order -> model
objects, one observation source per stream, the time hint checked against the stream's own
dates.

Decoding is lazy: :meth:`StreamInput.next` decodes only as far as the next object, so the
engine takes a rover epoch the moment its last message is decoded (an RTCM MSM epoch is
complete at the message whose multiple-message bit is clear, a UBX RXM-RAWX at its frame),
solves it, and decodes what followed it in the same chunk (ephemerides, station records)
afterwards.
"""

from __future__ import annotations

import collections
import logging
import time
from dataclasses import dataclass

from gnss.io.events import Problem
from gnss.io.reader import StreamDecoder
from gnss.io.sources import SourceSelector, source_key
from gnss.models.ephemeris import EphemerisStore, GlonassEphemeris, KeplerEphemeris
from gnss.obs import LLI_SLIP, Epoch
from gnss.time import GPSTime

from tools.live.reader import Inbox, StreamStats

log = logging.getLogger("coopland.live")
NO_FRAME_BYTES = 4096   # bytes without one frame after which a stream is said to be unreadable


@dataclass
class Item:
    """A decoded object with the arrival of the chunk that completed it: ``mono``
    (time.monotonic) and ``wall`` (time.time, UTC epoch seconds); ``decoded``: when its
    decoding was done (time.monotonic)."""

    obj: object
    mono: float
    wall: float
    decoded: float


class StreamInput:
    """The decoding side of input ``role``: chunks from ``inbox``, objects out of
    :meth:`next`. ``stats`` (the reader's counters) get the rejects, problems, epochs and
    the observation sources. ``fatal``: why the stream cannot be used (a time hint its own
    dates contradict), '' otherwise."""

    def __init__(self, role: str, inbox: Inbox, stats: StreamStats, realtime: bool,
                 time_hint: GPSTime | None = None, epoch_timeout_s: float | None = 1.0) -> None:
        self.role, self.inbox, self.stats, self.realtime = role, inbox, stats, realtime
        self.dec = StreamDecoder(time_hint, epoch_timeout_s if realtime else None)
        self.selector = SourceSelector()
        self.hint = time_hint
        self.fatal = ""
        self.finished = False
        self._it = None
        self._chunk = None
        self._ready: collections.deque = collections.deque()
        self._own_nav = EphemerisStore()   # this stream's ephemerides: its own dates
        self._hint_checked = (0, None)
        self._unreadable_told = False

    @property
    def done(self) -> bool:
        """The stream has ended and every object of it was handed out."""
        return self.finished and self._it is None and not self._ready

    def next(self) -> Item | None:
        """The stream's next object, or None when nothing more has arrived yet."""
        while True:
            if self._ready:
                return self._ready.popleft()
            if self._it is not None:
                c = self._chunk
                for o in self._it:
                    item = self._accept(o, c.mono, c.wall)
                    if item is not None:
                        return item
                self._it = None
                self._after_chunk()
            ended = self.inbox.ended[self.role]  # read before take(): put() precedes end()
            c = self.inbox.take(self.role)
            if c is None:
                if not ended or self.finished:
                    return None
                self.finished = True
                self._complete(self.dec.finish())
                self._after_chunk()
                continue
            self._chunk = c
            self._it = self.dec.feed_iter(c.data)

    def poll(self) -> None:
        """Epochs completed by the passing of time alone (an RTCM epoch whose closing
        message never came, after epoch_timeout_s): queued for :meth:`next`."""
        if self.realtime and self._it is None:
            self._complete(self.dec.poll())

    def _complete(self, objs: list) -> None:
        now, wall = time.monotonic(), time.time()
        for o in objs:
            item = self._accept(o, now, wall)
            if item is not None:
                self._ready.append(item)

    def _accept(self, o, mono: float, wall: float) -> Item | None:
        if isinstance(o, Epoch):
            used = self.selector.feed(o)
            st = self.stats
            st.source = self.selector.describe() or source_key(o)
            st.dropped = dict(self.selector.dropped)
            if used is None:
                return None
            st.epochs += 1
            if self.selector.switched:
                # a more lossless source of the same receiver took over: its phases have
                # other integer offsets, so every signal starts anew
                for so in o.sats.values():
                    for sig in so.signals.values():
                        sig.lli |= LLI_SLIP
        elif isinstance(o, (KeplerEphemeris, GlonassEphemeris)):
            self._own_nav.add(o)
        return Item(o, mono, wall, time.monotonic())

    def _after_chunk(self) -> None:
        st, dec = self.stats, self.dec
        st.rejected_bytes = dec.framer.rejected_bytes
        st.problems = len(dec.rtcm.problems) + len(dec.ubx.problems)
        if not self._unreadable_told and st.rejected_bytes >= NO_FRAME_BYTES \
                and not dec.framer.frame_counts:
            # a serial port at the wrong baud rate, or a source of something else, shows only
            # as a rejects count growing in the status line: said once, with the likely causes
            self._unreadable_told = True
            log.warning("%s %s: %d bytes and not one UBX, RTCM3 or NMEA frame: the wrong baud "
                        "rate, or not a GNSS receiver's output?", self.role, st.spec, st.rejected_bytes)
        if self.hint is not None and not self.fatal and dec.framer.frame_counts.get("RTCM3"):
            self._check_hint()

    def _check_hint(self) -> None:
        """A time hint that the stream's own dates (RTCM 1013, else its ephemerides)
        contradict dates every observation in another week: fatal, as in coopland post."""
        from gnss.io.time_hint import conflict_message, hint_conflict

        first_1013 = self.dec.rtcm.first_1013
        state = (len(self._own_nav), first_1013)
        if state == self._hint_checked or self._hint_checked[1] is not None:
            return  # nothing new, or already confirmed by an exact 1013 date
        self._hint_checked = state
        bad = hint_conflict(self.hint, self._own_nav, first_1013)
        if bad is not None:
            self.fatal = conflict_message(f"{self.role} {self.stats.spec}", self.hint, *bad,
                                          kind="stream")

    def problems(self) -> list[Problem]:
        return self.dec.problems()
