"""One BLAS thread while a closed loop runs.

The simulator solves a few hundred thousand tiny linear-algebra problems per
landing (EKF updates, heave fits, QP set-up): OpenBLAS worker threads only spin on
them and compete for the cores with the loop itself. Measured with
benchmarks/sim.py on the 2-core machine at load ~2: 27-40x real time with the
default threads, 47-49x with one (identical results)."""
from __future__ import annotations

from contextlib import contextmanager

from threadpoolctl import ThreadpoolController

_CONTROLLER: ThreadpoolController | None = None


@contextmanager
def single_blas_thread():
    global _CONTROLLER
    if _CONTROLLER is None:  # inspecting the loaded libraries takes ~0.2 ms: once per process
        _CONTROLLER = ThreadpoolController()
    with _CONTROLLER.limit(limits=1, user_api="blas"):
        yield
