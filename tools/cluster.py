"""``--cluster``: a Dask distributed client for :func:`tools.tasks.run_tasks`.

``tcp://HOST:PORT`` (or ``HOST:PORT``) connects to a running scheduler (``dask scheduler``,
workers started with ``dask worker tcp://HOST:PORT``); ``local`` / ``local:N`` starts a
``LocalCluster`` of N worker processes of one thread each (default: one per CPU) for the
duration of the command. Dask is the optional extra ``cluster``: it is imported here only, when
a command is given ``--cluster``.
"""
from __future__ import annotations

import functools
import hashlib
import os
import sys
from contextlib import contextmanager
from pathlib import Path

INSTALL_HINT = "pip install -e \".[cluster]\" (or pip install \"dask[distributed]\")"
CONNECT_TIMEOUT_S = 15.0
WORKER_WAIT_S = 60.0
_PACKAGES = ("gnss", "estimation", "control", "tools")
# Dask's statistical profiler (on by default) wakes every worker's event loop every 10 ms to walk
# the stack of the running task. A landing is pure-Python numerics holding the GIL, so each wake
# takes the GIL from it: measured on the 2-core machine, 16 landings on 2 workers took 5.9-6.2 s
# of wall with it against 3.8-4.8 s without, for 5 % more CPU per landing. The profile only
# feeds the dashboard's profile page, so coopland's workers run without it.
PROFILER_KEY = "distributed.worker.profile.enabled"
PROFILER_ENV = "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False"
# The other periodic wakes of a worker, for the same reason less often: the event loop's health
# tick (20 ms; it only warns when the loop was blocked for seconds), the memory monitor (100 ms;
# it pauses, spills or restarts a worker near its memory limit - a landing or an RTK job uses
# ~100 MB and grows slowly, so once a second still catches it) and the system monitor (500 ms;
# the dashboard's CPU/memory/network plots). Measured on a 1-worker LocalCluster, 12 landings:
# the worker process's CPU outside the landings went from 0.18-0.24 s to 0.06-0.07 s, and the
# landing thread's own CPU was 3-6 % lower (fewer forced GIL hand-overs); on benchmarks/cluster.py's
# 2 workers a landing's wall time went from 0.486-0.517 s to 0.447-0.449 s (0.44 s serially).
QUIET_WORKER = {PROFILER_KEY: False, "distributed.admin.tick.interval": "1s",
                "distributed.worker.memory.monitor-interval": "1s",
                "distributed.admin.system-monitor.interval": "5s"}
WORKER_ENV = " ".join(
    "DASK_" + k.upper().replace(".", "__").replace("-", "_") + "=" + str(v) for k, v in QUIET_WORKER.items())


def add_cluster_arg(p) -> None:
    p.add_argument("--cluster", metavar="ADDRESS", default=None,
                   help="run on a Dask cluster: tcp://HOST:PORT of a scheduler (dask scheduler; "
                        "workers: dask worker tcp://HOST:PORT --nthreads 1), or local[:WORKERS] for a "
                        "LocalCluster on this machine (default one worker per CPU). Needs "
                        + INSTALL_HINT)


def parse_cluster(spec: str) -> tuple[str, int | str]:
    """("local", workers) or ("remote", address); ValueError naming the bad value."""
    s = spec.strip()
    if s == "local" or s.startswith("local:"):
        n = s[6:] if s.startswith("local:") else ""
        if n and not (n.isdigit() and int(n) >= 1):
            raise ValueError(f"--cluster {spec}: local:WORKERS needs a worker count >= 1")
        return "local", int(n) if n else (os.cpu_count() or 1)
    addr = s if "://" in s else f"tcp://{s}"
    scheme, _, rest = addr.partition("://")
    host, _, port = rest.rpartition(":")
    if scheme not in ("tcp", "tls", "ucx", "inproc") or not host or not port.isdigit():
        raise ValueError(f"--cluster {spec}: expected tcp://HOST:PORT of a Dask scheduler or local[:WORKERS]")
    return "remote", addr


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """A hash of the project's source files: workers running other code would give other results.
    Once per process (20 ms, twice per campaign and once per worker check): a process runs the
    code it imported, so a later edit on disk would not change what it computes anyway."""
    h = hashlib.sha1()
    root = Path(__file__).resolve().parent.parent
    for pkg in _PACKAGES:
        for f in sorted((root / pkg).rglob("*.py")):
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:12]


def _probe() -> tuple[str, bool]:
    """(this worker's code fingerprint, whether Dask's profiler samples its tasks)."""
    import dask

    return code_fingerprint(), bool(dask.config.get(PROFILER_KEY, True))


def require_dask(spec: str):
    """Check a --cluster value and that Dask distributed is installed (before any work starts);
    returns the distributed module."""
    parse_cluster(spec)
    try:
        import distributed
    except ImportError:
        raise ValueError(f"--cluster needs Dask distributed, which is not installed: {INSTALL_HINT}") from None
    return distributed


@contextmanager
def dask_client(spec: str, log=None):
    """A connected ``distributed.Client`` for ``spec`` (closed, and a local cluster shut down,
    on exit). Checks that a worker is there and that every worker runs this code; ``log``
    (default: stderr) gets one line about the cluster and warnings."""
    distributed = require_dask(spec)
    kind, val = parse_cluster(spec)
    say = log or (lambda m: print(m, file=sys.stderr))
    cluster = None
    try:
        if kind == "local":
            # processes, one thread each: a landing or an RTK run is single-threaded Python. All on
            # loopback, the scheduler's HTTP server too, on a free port (with dashboard_address=None
            # it still binds 8787 on every interface: a real cluster's dashboard port)
            import dask

            with dask.config.set(QUIET_WORKER):   # the nannies hand it to their workers
                cluster = distributed.LocalCluster(n_workers=val, threads_per_worker=1, processes=True,
                                                   host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                                   scheduler_kwargs={"dashboard": False}, silence_logs=40)
            client = distributed.Client(cluster)
        else:
            try:
                client = distributed.Client(val, timeout=f"{CONNECT_TIMEOUT_S}s")
            except (OSError, TimeoutError) as exc:
                raise ValueError(f"--cluster {spec}: no Dask scheduler answered at {val} within "
                                 f"{CONNECT_TIMEOUT_S:g} s ({exc}); start one with: dask scheduler") from None
    except BaseException:
        if cluster is not None:
            cluster.close()
        raise
    try:
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except (TimeoutError, OSError):
            raise ValueError(f"--cluster {spec}: no worker joined the scheduler within {WORKER_WAIT_S:g} s; "
                             f"start workers with: dask worker {val} --nthreads 1") from None
        _check_workers(client, spec, say)
        n = len(client.scheduler_info().get("workers", {}))
        say(f"cluster {val if kind == 'remote' else f'local ({val} worker processes)'}: {n} worker(s)")
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _check_workers(client, spec: str, say) -> None:
    try:
        seen = client.run(_probe)
    except Exception as exc:  # noqa: BLE001 - a worker that cannot import the project
        raise ValueError(f"--cluster {spec}: the workers cannot run coopland ({type(exc).__name__}: {exc}); "
                         f"install it on every worker: {INSTALL_HINT}") from None
    here = code_fingerprint()
    other = sorted(w for w, (fp, _) in seen.items() if fp != here)
    if other:
        say(f"warning: {len(other)} worker(s) run other coopland source than this machine "
            f"({_some(other)}): results may differ from a local run")
    profiled = sorted(w for w, (_, prof) in seen.items() if prof)
    if profiled:
        say(f"warning: {len(profiled)} worker(s) run Dask's profiler ({_some(profiled)}), which takes the "
            f"interpreter from a running landing every 10 ms (about 1.5x its wall time, measured): start workers "
            f"with {WORKER_ENV} dask worker ...")


def _some(workers: list[str]) -> str:
    return ", ".join(workers[:3]) + (" ..." if len(workers) > 3 else "")
