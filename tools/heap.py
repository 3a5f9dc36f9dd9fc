"""Who froze the process's heap out of the garbage collector's view (``gc.freeze``).

Owners of a process freeze what it holds once its modules are loaded - the local ``--jobs``
workers (forked from a frozen parent), a Dask worker after its first task, a client waiting
on the cluster (tools.tasks) - so that Python's full collections skip it. A collector that
freezes for a block of its own (tools.live.idle_gc: a live session, a simulated landing) must
then leave that heap frozen: ``gc.unfreeze`` gives back everything, not only what it froze.
This module keeps the count; why not ask ``gc.get_freeze_count()``: it walks the frozen
objects one by one, 20 ms for a worker's 190 000 (measured), once per landing.
:func:`collection_paused` is the other tool of an owner: no automatic collection while a
command reads its logs.
"""
from __future__ import annotations

import gc
from contextlib import contextmanager

_depth = 0


def frozen() -> bool:
    """An owner has frozen the heap (and not unfrozen it)."""
    return _depth > 0


def freeze(collect_first: bool = False) -> None:
    """Freeze what the process holds now (``collect_first``: a full collection before, so
    that no garbage of the time before is kept for good)."""
    global _depth
    if collect_first:
        gc.collect()
    gc.freeze()
    _depth += 1


def unfreeze() -> None:
    """The end of a :func:`freeze`: the heap is given back to the collector when the last
    owner unfreezes."""
    global _depth
    _depth = max(0, _depth - 1)
    if _depth == 0:
        gc.unfreeze()


@contextmanager
def collection_paused():
    """Automatic collection off for a block that builds objects which all stay alive, such
    as reading a log (its epochs, signals and ephemerides: 10^5-10^6 objects kept). With the
    default thresholds a young collection starts every 700 allocations and keeps traversing
    what the block made so far: measured, 10-25 % of reading a log (STR24 + STR17: 2.13 s of
    CPU against 1.83 s paused; geofis-ppk's rover RINEX 0.29 s against 0.22 s). For the
    process's owner (a command), as :func:`freeze`; the state before is restored, and
    garbage cycles made in the block are found by the first collection after it."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()
