"""Python's cyclic garbage collector between the simulator's controller samples, off the timed
steps, as a real 10 Hz loop keeps it (the live session does the same: tools.live.idle_gc).

Why: the step CPU times of the closed loop (``solver_cpu_ms``, judged against the 10 ms p99 /
25 ms max of a companion computer's 10 Hz loop) included whatever collection the allocation
counter started inside the step. In a Monte Carlo worker a full collection took 22.8 and
51.4 ms (60 quad-boat-waves-gust starts, seed 1, gc callbacks), landing on a VH-MPC sample at
N = 0 whose own work was under 8 ms (25.3 ms measured in the loop, 12.5 ms the same run alone)
and on an MPC sample of 92 ms (fixedwing-car on JSBSim). Here automatic collection is off
while a landing runs and the loop collects the young generations after each controller sample,
in the sample's idle time (the whole heap every tools.live.idle_gc.FULL_EVERY_S of wall time);
both controllers alike."""
from __future__ import annotations

from contextlib import contextmanager

from tools.live.idle_gc import IdleCollector


@contextmanager
def collection_between_samples():
    """An IdleCollector started for the block (restored after it); call ``.collect()`` after
    each controller sample."""
    c = IdleCollector()
    c.start(collect_first=False)   # a full collection per landing was ~12 % of a quad-boat landing
    try:
        yield c
    finally:
        c.stop()
