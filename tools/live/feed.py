"""The solutions of a live session handed to every consumer: a callback (in the session's
engine thread), blocking iterators (a bounded queue) and asyncio iterators."""

from __future__ import annotations

import collections
import logging
import queue
import threading
from typing import Callable, Iterator

log = logging.getLogger("coopland.live")
END = object()   # after the last solution


class SolutionFeed:
    """Fan-out of the engine's solutions. ``on_solution``: called with every solution (keep
    it short: it runs in the engine thread). ``queue_size``: solutions kept for the blocking
    iterators (the oldest are dropped, and counted in ``counts``, when nobody reads).
    ``counts``: the session's counters (``dropped_by_reader``, ``callback_errors``)."""

    def __init__(self, on_solution: Callable | None, queue_size: int,
                 counts: collections.Counter) -> None:
        self.counts = counts
        self.finished = False
        self._lock = threading.Lock()
        self._listeners: list[Callable] = []
        if on_solution is not None:
            self._listeners.append(lambda s: s is not END and on_solution(s))
        self._queue: queue.Queue = queue.Queue(maxsize=max(1, queue_size))
        self._listeners.append(self._enqueue)

    def emit(self, item) -> None:
        """Hand ``item`` (a solution, or END) to every consumer."""
        with self._lock:
            if item is END:
                self.finished = True
            for fn in list(self._listeners):
                try:
                    fn(item)
                except Exception:
                    self.counts["callback_errors"] += 1
                    log.exception("solution callback failed")

    def _enqueue(self, item) -> None:
        while True:
            try:
                self._queue.put_nowait(item)
                return
            except queue.Full:
                try:
                    self._queue.get_nowait()
                    self.counts["dropped_by_reader"] += 1
                except queue.Empty:
                    pass

    def solutions(self, timeout: float | None = None) -> Iterator:
        """The solutions, as they come, until END (``timeout``: longest wait for one [s],
        then the iterator ends)."""
        while True:
            try:
                item = self._queue.get(timeout=timeout)
            except queue.Empty:
                return
            if item is END:
                self._queue.put(END)  # other iterators end too
                return
            yield item

    async def asolutions(self):
        """The solutions in an asyncio loop, until END."""
        import asyncio

        loop = asyncio.get_running_loop()
        aq: asyncio.Queue = asyncio.Queue()

        def push(item):
            loop.call_soon_threadsafe(aq.put_nowait, item)

        with self._lock:
            self._listeners.append(push)
            if self.finished:
                push(END)
        try:
            while True:
                item = await aq.get()
                if item is END:
                    return
                yield item
        finally:
            with self._lock:
                if push in self._listeners:
                    self._listeners.remove(push)
