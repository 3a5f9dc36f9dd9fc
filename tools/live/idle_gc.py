"""Python's cyclic garbage collector moved off the latency path of a live session.

Why: with the default thresholds a collection of the young generations starts every 700
container allocations, and decoding and solving one RTK epoch allocates many thousands, so
several collections ran inside every solve, and now and then a full one over the whole heap
(every ephemeris and buffered epoch): measured on the STR pair at 10x, 5 ms of collector time
per epoch and single pauses up to 470 ms. With :class:`IdleCollector` the objects alive at
the start (modules, preloaded navigation data) are frozen out of the collector's view
(:func:`gc.freeze`), automatic collection is off while the session runs, and the engine
collects the young generations right after each solution is written (and at idle ticks), a
full collection at most every FULL_EVERY_S. Memory stays bounded: nothing the engine makes
lives longer than an epoch or two, and cycles are found at most one epoch later.

The collector is process-wide, so this is the choice of whoever owns the process:
``coopland live`` turns it on; an application embedding :class:`tools.live.LiveSession`
passes ``idle_gc=True`` if its other threads do not rely on automatic collection.
"""

from __future__ import annotations

import gc
import time

from tools import heap

FULL_EVERY_S = 30.0   # longest time between two full collections [s]
IDLE_EVERY_S = 1.0    # at idle ticks, collect if none ran for this long [s]


class IdleCollector:
    """Automatic collection off between :meth:`start` and :meth:`stop` (the previous state
    restored); :meth:`collect` where a pause costs no latency."""

    def __init__(self) -> None:
        self._was_enabled = False
        self._froze = False
        self._last_full = 0.0
        self.active = False
        self.collections = 0

    def start(self, collect_first: bool = True) -> None:
        """``collect_first``: a full collection before freezing, so that no garbage of the time
        before is frozen for the whole session (which may run for days). A short owner (one
        simulated landing) skips it: it costs 50-60 ms over the heap of a Monte Carlo worker,
        and what it would free is collected anyway once :meth:`stop` unfreezes it.

        A heap its owner froze already (:mod:`tools.heap`: a Dask worker after its first
        task, the forked ``--jobs`` workers) is left as it is: frozen, not frozen again, not
        given back at :meth:`stop`. Unfreezing it after every landing made each later full
        collection of such a worker traverse its whole heap again (~125 ms, one every few
        landings, measured)."""
        self._was_enabled = gc.isenabled()
        self._froze = not heap.frozen()
        if self._froze:
            heap.freeze(collect_first)
        gc.disable()
        self._last_full = self._last = time.monotonic()
        self.active = True

    def collect(self) -> None:
        """The young generations (about a millisecond), the whole heap every FULL_EVERY_S."""
        if not self.active:
            return
        now = time.monotonic()
        if now - self._last_full >= FULL_EVERY_S:
            gc.collect(2)
            self._last_full = now
        else:
            gc.collect(1)
        self._last = now
        self.collections += 1

    def idle(self) -> None:
        """At an idle tick (no rover epoch for a while): :meth:`collect` if due."""
        if self.active and time.monotonic() - self._last >= IDLE_EVERY_S:
            self.collect()

    def stop(self) -> None:
        if not self.active:
            return
        self.active = False
        if self._froze:
            heap.unfreeze()
        if self._was_enabled:
            gc.enable()
