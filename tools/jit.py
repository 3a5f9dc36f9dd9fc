"""The numba kernels' compilation: what a command compiles, and compiling it ahead of the
first run (``coopland compile``).

Every kernel is ``@njit(cache=True)`` and compiled lazily, on its first call, so a command
compiles only the kernels it runs; numba stores the machine code in ``__pycache__`` next to
the source, or -- when that folder is not writable, as in a read-only system install -- in
the user-wide cache (``~/.cache/numba``); ``NUMBA_CACHE_DIR`` overrides both. Later runs load
it (a few ms per kernel) and compile nothing until a kernel's source file changes.

What a first run compiles is large for the simulator: ``coopland demo`` compiles 41 kernels
(the estimator, the QP solvers, the variable-horizon MPC, the plant, LAMBDA), 16-30 s of
CPU on the 2-core machine (hosts differ) -- on two CPUs part of them in a helper process beside it
(:data:`BESIDE`), which brings the demo's own compilation down to 9.3-12.4 s as the host's speed goes (16.4 s
alone on its fast phase; benchmarks/startup.py, figures in the README);
``coopland post`` compiles the 7 LAMBDA kernels, 2-5 s
(benchmarks/startup.py measures both; the kernels avoid numba's sort and array-assignment shape
checks, which cost seconds of compilation each, see gnss/ambiguity/_kernels.py). Why not numba's ahead-of-time compiler (``numba.pycc``):
it is deprecated, needs a C compiler and an explicit signature for every kernel at install,
and cannot link kernels that call one another. Why not ship the cache: it is tied to the CPU
model and the numba version. So ``coopland compile`` runs the commands' own work on small
inputs once, at install time, in worker processes (:data:`WARMUPS`, :data:`PHASES`), which
fills the same cache the commands read; :func:`measure` reports what a command compiled
(numba's event API)."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = (ROOT / "data" / "sample_rover.rtcm3", ROOT / "data" / "sample_base.rtcm3")
PROJECT = ("gnss", "estimation", "control", "tools")

# name -> coopland arguments ({out} = a scratch folder). Each is the default path of a
# command: post = RTK (LAMBDA); sim = the fixed-horizon MPC, GNSS error model; demo = VH-MPC,
# raw GNSS through moving-baseline RTK.
WARMUPS = {
    "demo": ["demo", "-o", "{out}/demo"],
    "sim": ["sim", "--scenario", "quad-boat", "--controller", "mpc", "--runs", "1", "--seed", "1",
            "-o", "{out}/sim"],
    "post": ["post", "{rover}", "{base}", "--no-progress", "-o", "{out}/post.pos"],
}
# Run in phases, the warm-ups of a phase side by side: post and sim compile disjoint kernel
# sets (LAMBDA; estimator, QP solver, plant), the demo then loads those from the cache and
# compiles only its own (VH-MPC). Run together, demo and sim compiled the shared kernels
# twice (measured: 172 s of CPU for the three against 115 s for the demo alone).
PHASES = (("post", "sim"), ("demo",))


class CompileLog:
    """Listens to numba's compile events: one record per project kernel compiled, with the
    wall and thread-CPU seconds spent compiling it (nested compilations of the kernels and
    numba internals it calls included, counted once at the outermost kernel)."""

    def __init__(self):
        from numba.core import event

        self.kernels: list[dict] = []
        self.compiled: set[str] = set()  # every project kernel compiled, nested ones too
        self._stack: list[tuple[str, float, float]] = []
        log = self

        class _Listener(event.Listener):
            def on_start(self, ev):
                d = ev.data["dispatcher"]
                log._stack.append((f"{d.py_func.__module__}.{d.py_func.__qualname__}",
                                   time.perf_counter(), time.thread_time()))

            def on_end(self, ev):
                name, t0, c0 = log._stack.pop()
                if name.split(".")[0] in PROJECT:
                    log.compiled.add(name)
                if not log._stack:
                    log.kernels.append({"kernel": name, "s": time.perf_counter() - t0,
                                        "cpu_s": time.thread_time() - c0})

        event.register("numba:compile", _Listener())

    def summary(self) -> dict:
        return {"kernels_compiled": len(self.compiled),
                "compile_s": round(sum(k["s"] for k in self.kernels), 3),
                "compile_cpu_s": round(sum(k["cpu_s"] for k in self.kernels), 3),
                "kernels": sorted(self.compiled)}


def announce_compilation(command: str, say=None, beside: str | None = None) -> None:
    """One line on stderr (or to ``say``) when this process starts compiling a project kernel:
    an empty or outdated numba cache (the first run on a machine, or after the source changed)
    makes a command compile before its first output -- 10-30 s for ``coopland demo`` -- and
    without a word it looks hung. Costs nothing when the cache is filled (no compile events).
    ``beside``: a :data:`BESIDE` warm-up to start then in a helper process on another CPU
    (:func:`start_beside`; the command calls :func:`stop_beside` when it is done)."""
    from numba.core import event

    say = say or (lambda m: print(m, file=sys.stderr, flush=True))
    told = []

    class _Announce(event.Listener):
        def on_start(self, ev):
            if not told and ev.data["dispatcher"].py_func.__module__.split(".")[0] in PROJECT:
                told.append(True)
                helper = start_beside_if_cold(beside) if beside else False
                say(f"{command}: compiling numba kernels into the cache first (once per machine and code "
                    f"version; about {FIRST_RUN.get(command, 'a few seconds')}"
                    f"{', part of them in a second process' if helper else ''}; `coopland compile` does it "
                    "ahead of time)")

        def on_end(self, ev):
            pass

    event.register("numba:compile", _Announce())


# what a first run compiles, roughly (benchmarks/startup.py, 2-core machine): for the notice above
FIRST_RUN = {"demo": "10-30 s", "sim": "1-2 minutes", "post": "5-10 s"}

# Warm-ups run *beside* a command's first run, in a helper process on another CPU, compiling
# kernels the command needs after its first ones, so that it loads them from the cache when it
# gets there. The demo compiles its controller's QP first (6-7 s on the 2-core machine, when the
# controller is built), then the heave fit (1.1 s), LAMBDA (1.8 s), the plant's IMU, the EKF's
# prediction and update (5 s) and the plant step, in that order. The helper compiles LAMBDA, then
# the EKF: the two it can finish before the demo reaches them (started with the demo, it gets
# through both in the demo's QP time plus the heave fit, measured; the demo's next kernel
# after the QP, the heave fit, and the small plant kernels are left to the demo, which would
# otherwise catch up with the helper and compile the same kernel beside it). Each warm-up is
# the project's own ``compile_kernels`` of that part, whose argument types are those of every
# caller: one signature per kernel in both processes (tests/test_cli_startup.py), so whichever
# writes a cache index entry last writes the same. Measured, fresh cache, 2-core machine: the
# demo's own compilation 10.6-11.9 s with the earlier helper (a PD landing of the demo's scenario,
# compiling the same kernels in the demo's order, started at the demo's first compilation),
# 9.1 s with this one started with the demo.
BESIDE = {"demo": ("gnss.ambiguity:compile_kernels", "estimation.warmup:compile_kernels")}
# a kernel of each warm-up: when numba's cache holds all of them for this machine, the helper
# would compile nothing (:func:`beside_needed`)
BESIDE_KERNELS = {"demo": ("gnss.ambiguity._kernels:search", "estimation.kernels:update_joint")}
_beside: list = []   # the running helper's subprocess.Popen, if any


def start_beside(name: str) -> bool:
    """Start the :data:`BESIDE` warm-up ``name`` in a helper process (``python -m tools.jit
    --beside NAME``, its output discarded), unless this machine has one CPU (it would only
    take the CPU from the command) or ``COOPLAND_COMPILE_BESIDE=0``. True when a helper was
    started (now, or earlier and perhaps done by now)."""
    import atexit
    import subprocess

    if name not in BESIDE:
        raise ValueError(f"unknown beside warm-up {name}; choose from {', '.join(BESIDE)}")
    if _beside:
        return True
    if (os.cpu_count() or 1) < 2 or os.environ.get("COOPLAND_COMPILE_BESIDE", "1") == "0":
        return False
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])))
    try:
        p = subprocess.Popen([sys.executable, "-m", "tools.jit", "--beside", name], env=env,
                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    except OSError:
        return False     # the command compiles everything itself, as without the helper
    _beside.append(p)
    atexit.register(stop_beside)
    return True


def beside_needed(name: str) -> bool:
    """Whether the :data:`BESIDE` warm-up ``name`` would compile anything: one of its kernels
    (:data:`BESIDE_KERNELS`) has no entry for this machine's CPU in numba's cache index, or the
    index cannot be read (then the helper decides for itself, loading what is there). A command
    asks before it compiles anything of its own, so that the helper starts with it (its own
    start-up, ~1 s of imports, then overlaps the command's) instead of at its first compilation."""
    import importlib

    try:
        from numba.core.registry import cpu_target

        here = cpu_target.target_context.codegen().magic_tuple()
        for ref in BESIDE_KERNELS[name]:
            mod, _, attr = ref.partition(":")
            # numba's own index (private API, hence the fallback): the entries whose source
            # stamp and numba version match, keyed (signature, CPU, ...)
            index = getattr(importlib.import_module(mod), attr)._cache._cache_file._load_index()
            if not any(key[1] == here for key in index):
                return True
        return False
    except Exception:  # noqa: BLE001 - another numba's internals: let the helper find out
        return True


def start_beside_if_cold(name: str) -> bool:
    """:func:`start_beside` when :func:`beside_needed`; True when a helper was started."""
    return bool(_beside) or (beside_needed(name) and start_beside(name))


def stop_beside(timeout_s: float = 5.0) -> int | None:
    """Stop the helper of :func:`start_beside`, if one runs (SIGTERM, then SIGKILL after
    ``timeout_s``); its return code, or None when there was none."""
    import subprocess

    if not _beside:
        return None
    p = _beside.pop()
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(timeout_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
    return p.returncode


def measure(argv: list[str]) -> dict:
    """Run ``coopland ARGV`` in this process and report what it compiled:
    ``{"rc", "wall_s", "kernels_compiled", "compile_s", "compile_cpu_s", "kernels"}``."""
    from tools.cli import main

    log = CompileLog()
    t0 = time.perf_counter()
    rc = main(argv)
    return {"rc": rc, "wall_s": round(time.perf_counter() - t0, 3), **log.summary()}


def _argv(name: str, out: Path) -> list[str]:
    rover, base = SAMPLE
    if name == "post" and not rover.exists():  # not a source checkout: make the sample
        from tools.make_sample import main as make_sample

        make_sample(["--out", str(out)])
        rover, base = out / rover.name, out / base.name
    return [a.format(out=out, rover=rover, base=base) for a in WARMUPS[name]]


def _worker(name: str, beside: bool = False) -> dict:
    import tempfile

    if beside:
        return {"job": name, **_run_calls(BESIDE[name]), "signatures": signatures()}
    with tempfile.TemporaryDirectory(prefix=f"coopland-compile-{name}-") as tmp:
        with open(os.devnull, "w") as quiet:  # the commands' own printout is not the point here
            out, err = sys.stdout, sys.stderr
            sys.stdout = sys.stderr = quiet
            try:
                r = measure(_argv(name, Path(tmp)))
            finally:
                sys.stdout, sys.stderr = out, err
    return {"job": name, **r, "signatures": signatures()}


def _run_calls(calls) -> dict:
    """Call each ``"module:function"`` of ``calls`` in turn; :func:`measure`'s record of them."""
    import importlib

    log = CompileLog()
    t0 = time.perf_counter()
    for ref in calls:
        mod, _, fn = ref.partition(":")
        getattr(importlib.import_module(mod), fn)()
    return {"rc": 0, "wall_s": round(time.perf_counter() - t0, 3), **log.summary()}


def signatures() -> dict[str, int]:
    """Project kernel -> how many signatures this process compiled or loaded for it (what the
    :data:`BESIDE` note relies on: a kernel both processes compile has one)."""
    import gc

    from numba.core.dispatcher import Dispatcher

    out = {}
    for d in gc.get_objects():
        if isinstance(d, Dispatcher) and d.signatures:
            f = d.py_func
            if f.__module__.split(".")[0] in PROJECT:
                out[f"{f.__module__}.{f.__qualname__}"] = len(d.signatures)
    return dict(sorted(out.items()))


def compile_all(names=None, jobs: int | None = None, timeout_s: float = 1800.0,
                progress=print) -> list[dict]:
    """Run the warm-ups ``names`` (default all of :data:`WARMUPS`), phase by phase
    (:data:`PHASES`), each phase in up to ``jobs`` worker processes (default: the CPU count);
    returns each worker's :func:`measure` record (or ``{"job", "error"}``)."""
    import subprocess
    from concurrent.futures import ThreadPoolExecutor

    names = list(names or WARMUPS)
    bad = [n for n in names if n not in WARMUPS]
    if bad:
        raise ValueError(f"unknown warm-up {', '.join(bad)}; choose from {', '.join(WARMUPS)}")
    jobs = max(1, jobs or os.cpu_count() or 1)

    def one(name: str) -> dict:
        cmd = [sys.executable, "-m", "tools.jit", name]
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [str(ROOT)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])))
        try:
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, env=env)
        except subprocess.TimeoutExpired:
            r = {"job": name, "error": f"timed out after {timeout_s:.0f} s"}
        else:
            lines = p.stdout.strip().splitlines()
            try:
                r = json.loads(lines[-1])
            except (IndexError, json.JSONDecodeError):
                tail = (p.stderr.strip().splitlines() or ["no output"])[-1]
                r = {"job": name, "error": f"exit {p.returncode}: {tail}"}
        progress(describe(r))
        return r

    out = []
    for phase in PHASES:
        todo = [n for n in phase if n in names]
        if todo:
            with ThreadPoolExecutor(min(jobs, len(todo))) as pool:
                out += list(pool.map(one, todo))
    return out


def describe(r: dict) -> str:
    if "error" in r:
        return f"{r['job']}: FAILED ({r['error']})"
    state = "" if r["rc"] == 0 else f" (the command returned {r['rc']})"
    return (f"{r['job']}: {r['kernels_compiled']} kernels compiled in {r['compile_s']:.1f} s "
            f"({r['compile_cpu_s']:.1f} s CPU), run {r['wall_s']:.1f} s{state}")


def main(argv: list[str] | None = None) -> int:
    """Worker entry: ``python -m tools.jit NAME`` runs one warm-up, ``--beside NAME`` one
    :data:`BESIDE` warm-up; prints one JSON line."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m tools.jit")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("name", nargs="?", choices=list(WARMUPS))
    g.add_argument("--beside", choices=list(BESIDE))
    a = ap.parse_args(argv)
    if a.beside:
        import signal

        # stop_beside's SIGTERM: exit at once, the cache files numba writes are atomic
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
        print(json.dumps(_worker(a.beside, beside=True)))
    else:
        print(json.dumps(_worker(a.name)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
