"""A real Dask cluster on loopback for the tests and benchmarks/cluster.py: ``dask scheduler`` and
``dask worker`` as separate processes (the layout of a cluster of machines, on one machine), each
in its own process group so that a worker - its nanny and the worker process under it - can be
killed like a machine that dies, and everything is stopped by PID at the end."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from tools.cluster import WORKER_ENV

ROOT = Path(__file__).resolve().parent.parent
START_TIMEOUT_S = 180.0   # a worker under load imports the project and numba's cache first


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ProcessCluster:
    """``with ProcessCluster(workers=2, log_dir=d) as c:`` c.address, c.kill_worker(i), c.add_worker()."""

    def __init__(self, workers: int = 2, log_dir=None):
        self.n, self.log_dir = workers, Path(log_dir or ".")
        self.port = free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.scheduler = None
        self.workers: list[subprocess.Popen] = []
        self.env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in [
            os.environ.get("PYTHONPATH")] if p]), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
            # the worker command line of the README (tools.cluster.WORKER_ENV)
            **dict(kv.split("=", 1) for kv in WORKER_ENV.split()))

    def _spawn(self, name: str, argv: list[str]) -> subprocess.Popen:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log = open(self.log_dir / f"{name}.log", "w")
        return subprocess.Popen([sys.executable, "-m", "dask", *argv], stdout=log, stderr=subprocess.STDOUT,
                                cwd=self.log_dir, env=self.env, start_new_session=True)

    def __enter__(self):
        try:
            self.scheduler = self._spawn("scheduler", ["scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                                                       "--no-dashboard"])
            for _ in range(self.n):
                self.add_worker(wait=False)
            self.wait_for_workers(self.n)
            self._warm()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc):
        self.close()

    def add_worker(self, wait: bool = True) -> subprocess.Popen:
        i = len(self.workers)
        p = self._spawn(f"worker{i}", ["worker", self.address, "--nworkers", "1", "--nthreads", "1",
                                       "--host", "127.0.0.1", "--no-dashboard", "--name", f"w{i}",
                                       "--death-timeout", "60", "--local-directory", str(self.log_dir / f"w{i}")])
        self.workers.append(p)
        if wait:
            self.wait_for_workers(sum(w.poll() is None for w in self.workers))
            self._warm()
        return p

    def wait_for_workers(self, n: int) -> None:
        from distributed import Client

        deadline = time.monotonic() + START_TIMEOUT_S
        while True:   # the scheduler may not listen yet
            try:
                with Client(self.address, timeout="5s") as c:
                    c.wait_for_workers(n, timeout=max(1.0, deadline - time.monotonic()))
                return
            except OSError:
                if time.monotonic() > deadline or self.scheduler.poll() is not None:
                    raise RuntimeError(f"Dask scheduler at {self.address} did not start: see "
                                       f"{self.log_dir / 'scheduler.log'}") from None
                time.sleep(0.5)

    def _warm(self) -> None:
        """Import the project on every worker now, not inside the first task a test times or kills."""
        from distributed import Client

        with Client(self.address, timeout="10s") as c:
            c.run(exec, "import tools.sim.campaign, tools.batch.job")

    def processing(self, i: int) -> list[str]:
        """The task keys worker i is running or has queued, as the scheduler sees it."""
        from distributed import Client

        with Client(self.address, timeout="10s") as c:
            names = {a: w.get("name") for a, w in c.scheduler_info()["workers"].items()}
            return [str(k) for a, keys in c.processing().items() if names.get(a) == f"w{i}" for k in keys]

    def worker_pids(self, i: int) -> set[int]:
        """The nanny's PID and those of the worker process(es) it started."""
        import psutil

        p = psutil.Process(self.workers[i].pid)
        return {p.pid} | {c.pid for c in p.children(recursive=True)}

    def kill_worker(self, i: int) -> None:
        """SIGKILL the worker's whole process group: the machine is gone, nothing shuts down cleanly."""
        os.killpg(self.workers[i].pid, signal.SIGKILL)
        self.workers[i].wait(timeout=30)

    def close(self) -> None:
        procs = [w for w in self.workers if w.poll() is None] + ([self.scheduler] if self.scheduler else [])
        for p in procs:
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=30)
