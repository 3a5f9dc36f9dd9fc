"""One BLAS thread on the solver paths -- the one place that decides it.

Every solver of the project works on small matrices: RTK double differences and LAMBDA (a few
to a few dozen rows per epoch, in ``coopland post`` and the live streams), the cooperative EKF,
the heave fits and the MPC QPs of the simulator (a few hundred thousand tiny problems per
landing). OpenBLAS worker threads only spin on such matrices and take the cores from the
solver itself. Measured on the 2-core machine: a closed-loop landing 27-40x real time with the
default threads against 47-49x with one (benchmarks/sim.py); ``coopland post`` on the cssrlib
pair 3.75 s (2.51 s CPU) with one thread against 4.42 s (2.93 s CPU) with OpenBLAS's default
two, identical output (benchmarks/startup.py, ``post_real_blas1_s`` /
``post_real_blas_default_s``, timed both ways in every run).

Two ways, both here:

- :func:`limit_blas_threads` -- called by ``tools.cli.main`` before any command runs, so every
  ``coopland`` command (post, live, sim, demo, fly, ...) gets it without a line of its own. It
  sets ``OPENBLAS_NUM_THREADS``/``MKL_NUM_THREADS``/``BLIS_NUM_THREADS`` = 1 before numpy is
  first imported -- the only way the BLAS start-up reads it, and inherited by worker processes
  (``sim --jobs``) -- and, when numpy is already loaded (``main`` called in-process), limits
  the loaded BLAS at run time with threadpoolctl. A thread count the user set in the
  environment (any of those variables or ``OMP_NUM_THREADS``) is left alone.
- :func:`single_blas_thread` -- a scoped limit for code that runs a solver loop when called as a
  library (``tools.sim.engine.run_landing``), where no command line set the process up.
"""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager

BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")
_USER_VARS = BLAS_THREAD_VARS + ("OMP_NUM_THREADS",)

_CONTROLLER = None


def _controller():
    global _CONTROLLER
    if _CONTROLLER is None:  # inspecting the loaded libraries takes ~0.2 ms: once per process
        from threadpoolctl import ThreadpoolController

        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER


def limit_blas_threads() -> str:
    """Keep BLAS to one thread for the rest of this process and its children.

    Returns how: ``"user"`` (a thread count set in the environment is kept), ``"env"`` (numpy
    not loaded yet: the variables take effect when it loads) or ``"runtime"`` (numpy was
    already loaded: its BLAS limited now with threadpoolctl)."""
    if any(v in os.environ for v in _USER_VARS):
        return "user"
    for v in BLAS_THREAD_VARS:
        os.environ[v] = "1"
    if "numpy" not in sys.modules:
        return "env"
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")
    return "runtime"


@contextmanager
def single_blas_thread():
    """One BLAS thread inside the ``with`` block, the previous limits restored after it."""
    with _controller().limit(limits=1, user_api="blas"):
        yield
