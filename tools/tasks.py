"""Independent tasks run serially, in local worker processes (``--jobs``) or on a Dask cluster
(``--cluster``), their outcomes handed back as they finish so that the caller can stream them to
disk and drive a progress bar.

Every task must be pure - its value depends on its arguments only - so that a task that was
running on a worker that died can be run again elsewhere with the same outcome (Dask does that by
itself) and so that the order of completion never changes a result.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

# A task whose worker died this many times is given up (Dask's scheduler setting
# distributed.scheduler.allowed-failures, default 3, applies on a remote scheduler): it is the
# task that kills its workers (out of memory, a crash in compiled code), not bad luck.
TASK_RETRIES = 1  # reruns of a task that raised outside its own error handling (deserialization)


@dataclass(frozen=True)
class Task:
    """fn(*args, **kwargs) under a key that is unique in its batch and stable between runs
    (Dask's task key: equal keys are taken to be equal results)."""

    key: str
    fn: Callable
    args: tuple = ()
    kwargs: dict = field(default_factory=dict)


@dataclass
class Done:
    """A finished task: its value, or why there is none (``error``: the exception text, or the
    cluster giving up on it)."""

    key: str
    value: Any = None
    error: str | None = None


def progress_bar(total: int, desc: str, unit: str, initial: int = 0, show: bool | None = None):
    """A tqdm bar on stderr (its rate is of this session: ``initial`` counts as already done), or
    None when stderr is not a terminal (a redirected log would get every refresh) or not ``show``."""
    import sys

    if not (sys.stderr.isatty() if show is None else show):
        return None
    from tqdm import tqdm
    return tqdm(total=total, initial=initial, desc=desc, unit=unit, file=sys.stderr)


def _call(task: Task):
    return task.fn(*task.args, **task.kwargs)


_WORKER_HEAP_FROZEN = False


def _call_blob(blob: bytes):
    """A pickled Task run on a Dask worker (see _run_dask_tasks)."""
    import pickle

    try:
        return _call(pickle.loads(blob))
    finally:
        if not _WORKER_HEAP_FROZEN:
            _freeze_worker_heap()


def _freeze_worker_heap() -> None:
    """After a worker's first task (it has imported what its tasks run on: numba, the project),
    its heap is moved out of the garbage collector's view, as the local worker processes inherit
    theirs frozen (:func:`_run_processes`): Python's full collections traversed it all, about
    125 ms each on a worker of a landing campaign, measured in the tasks, one every few
    landings (a fifth of a landing on average). One collection first, so that what the first
    task left as garbage is not kept for good; what later tasks leave is collected as usual."""
    from tools import heap

    global _WORKER_HEAP_FROZEN
    _WORKER_HEAP_FROZEN = True
    heap.freeze(collect_first=True)


def _error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def run_tasks(tasks: list[Task], jobs: int = 1, client=None, capture: bool = True) -> Iterator[Done]:
    """Run ``tasks`` and yield a :class:`Done` for each as it finishes (in completion order);
    they are started in the order given.

    ``client``: a ``distributed.Client`` (see :mod:`tools.cluster`); else ``jobs`` local
    processes (1: in this process, in order). ``capture``: an exception of a task becomes
    ``Done.error`` (False: it propagates; on a cluster errors are always captured). Closing the
    iterator early (or Ctrl-C) cancels the tasks not yet started."""
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    if client is not None:
        yield from _run_dask(tasks, client)
    elif jobs == 1 or len(tasks) <= 1:
        for t in tasks:
            try:
                value = _call(t)
            except Exception as exc:  # noqa: BLE001 - reported per task, the batch goes on
                if not capture:
                    raise
                yield Done(t.key, error=_error_text(exc))
                continue
            yield Done(t.key, value)
    else:
        yield from _run_processes(tasks, jobs, capture)


def _run_processes(tasks: list[Task], jobs: int, capture: bool) -> Iterator[Done]:
    """Workers are forked where the platform can (Linux): they inherit the imported modules and
    the compiled numba kernels, so a pool starts in ~0.05 s; spawned workers (macOS, Windows)
    re-import everything and load numba's cache first (measured 3-6 s per pool)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from tools import heap

    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    # Forked workers inherit the parent's objects (e.g. an earlier Monte Carlo's traces); frozen,
    # the workers' garbage collector does not traverse them: a full collection over them landed
    # in a timed controller step (90-100 ms measured in the second Monte Carlo of a run).
    heap.freeze()
    ex = ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=mp.get_context(method))
    try:
        futures = {ex.submit(_call, t): t for t in tasks}
        for f in as_completed(futures):
            t = futures.pop(f)
            exc = f.exception()
            if exc is None:
                yield Done(t.key, f.result())
            elif capture:
                yield Done(t.key, error=_error_text(exc))
            else:
                raise exc
    finally:
        ex.shutdown(wait=True, cancel_futures=True)
        heap.unfreeze()


def _run_dask(tasks: list[Task], client) -> Iterator[Done]:
    """The heap this process holds when the tasks start is frozen out of the garbage collector's
    view until they end: every submission and every result passes through this process's Dask
    event loop, and from a process holding 3 million objects (a 20-run serial campaign before
    it did the same) 40 landings on 2 workers took 15.2 s instead of 10.3 s; frozen, 10.3 s."""
    from tools import heap

    heap.freeze()
    try:
        yield from _run_dask_tasks(tasks, client)
    finally:
        heap.unfreeze()


def _run_dask_tasks(tasks: list[Task], client) -> Iterator[Done]:
    from distributed import as_completed

    # one submit per task, each with its own priority: the cluster starts them in this order
    # (a client.map batch shares one priority and the scheduler may order it by key)
    # each task goes as one opaque blob: the scheduler unpickles every graph it is given, and a
    # task's own objects (a Campaign's scenario) made it import the simulator and scipy -- 1.0 s
    # before the first landing started, measured; a blob only needs this light module there
    import cloudpickle

    futures = [client.submit(_call_blob, cloudpickle.dumps(t), key=t.key, retries=TASK_RETRIES, pure=True,
                             priority=len(tasks) - i)
               for i, t in enumerate(tasks)]
    keys = {f.key: t.key for f, t in zip(futures, tasks)}
    try:
        # on the loop of the client the futures belong to: as_completed otherwise takes the
        # *current* client's (a caller's own ``with Client(...)`` block, e.g. to record the task
        # stream), and a future's completion, set on the other loop, only reached the waiting
        # iterator when that loop next woke - in 1 s bursts, measured: the last of 40 landings
        # was seen 0.4-1.1 s after it ended, and a worker's result 0.1-1.9 s late throughout
        for f in as_completed(futures, loop=client.loop):
            key = keys[f.key]
            if f.status == "finished":
                done = Done(key, f.result())
            elif f.status == "error":
                # KilledWorker (the task was running on each of the workers that died under it)
                # included: its text says so
                done = Done(key, error=_error_text(f.exception()))
            else:
                done = Done(key, error=f"task {f.status} (lost the scheduler?)")
            f.release()
            yield done
    finally:
        client.cancel([f for f in futures if not f.done()])
