"""Start-up, first run and BLAS threads of the ``coopland`` command line, beside RTKLIB's
``rnx2rtkp`` in the same run (issue 22).

Every figure is the median of ``--runs`` runs of a fresh process (wall seconds; ``*_cpu_s``:
user + system CPU of that process, which depends far less on what else the shared machine
runs). ``python -m tools.cli`` is what the ``coopland`` script runs; ``python_bare_s`` is an
empty ``python -c pass``, the floor of any Python command here.

- ``help_s``: ``coopland --help``; ``help_post_s`` / ``help_sim_s``: ``coopland post|sim --help``
  beside ``rnx2rtkp_help_s`` (``rnx2rtkp -?``). Target 0.3 s.
- ``info_small_s``: ``coopland info`` on the bundled 92 kB sample base log, beside
  ``rnx2rtkp_single_sample_s`` (rnx2rtkp single-point on the same log converted to RINEX by
  convbin beforehand, outside the timing). Target 1 s.
- ``post_sample_s``: ``coopland post`` RTK on the bundled sample pair (numba cache warm), beside
  ``rnx2rtkp_sample_s`` (kinematic, the same pair as RINEX).
- ``first_run_compile_s``: numba compilation in ``coopland post`` on the sample with an empty
  ``NUMBA_CACHE_DIR`` (numba's event API: the seconds spent in its compiler; ``_cpu_s`` the
  thread's CPU seconds), ``first_run_post_s`` that run's wall time to its output, and
  ``second_run_kernels_compiled`` what the next run with that cache compiled (target 0).
  ``demo_first_run_compile_s``: the same for ``coopland demo`` (skipped with ``--no-demo``),
  whose first run compiles part of its kernels in a helper process beside it (tools.jit.BESIDE):
  the figure is the demo process's own compilation, what delays its output;
  ``demo_first_run_all_cpu_s`` the CPU seconds of the whole run, the helper's included.
  Target 10 s. ``coopland compile`` at install makes both first runs compile nothing.
- ``post_real_blas1_s`` / ``post_real_blas_default_s``: ``coopland post`` on a real pair (cssrlib
  Septentrio rover vs Trimble base, RINEX 3.04, 60 epochs G/E/J) with the one BLAS thread
  ``coopland`` sets (tools.blas) and with ``OPENBLAS_NUM_THREADS`` = the CPU count (numpy's
  default), beside ``rnx2rtkp_real_s``; ``post_real_blas_same_output`` compares the two .pos.

Last line: one JSON object. ``python benchmarks/startup.py [--runs 5] [--no-demo]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT.parent / "shared" / "data"
ROVER, BASE = ROOT / "data" / "sample_rover.rtcm3", ROOT / "data" / "sample_base.rtcm3"
CSSR = DATA / "cssrlib"
REAL = (CSSR / "SEPT078M1.21O", CSSR / "3034078M1.21O", CSSR / "SEPT078M.21P")
SAMPLE_DATE = "2026/03/15"
TIMEOUT = 3600


def _env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    env["PYTHONPATH"] = str(ROOT)
    env.update(extra)
    return env


def run_once(cmd: list, env: dict | None = None) -> tuple[float, float, subprocess.CompletedProcess]:
    """(wall s, CPU s of the child, result) of one run of ``cmd``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, env=env or _env(),
                       timeout=TIMEOUT, cwd=ROOT)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, p


def median_run(cmd: list, runs: int, env: dict | None = None, ok=(0,)) -> tuple[float, float]:
    walls, cpus = [], []
    for _ in range(runs):
        wall, cpu, p = run_once(cmd, env)
        if p.returncode not in ok:
            raise RuntimeError(f"{' '.join(map(str, cmd))}: exit {p.returncode}: {p.stderr[-800:]}")
        walls.append(wall)
        cpus.append(cpu)
    return round(statistics.median(walls), 3), round(statistics.median(cpus), 3)


def coopland(*args) -> list:
    return [sys.executable, "-m", "tools.cli", *args]


def to_rinex(tmp: Path) -> dict[str, Path]:
    """The bundled RTCM3 sample as RINEX for rnx2rtkp (convbin, outside the timings)."""
    out = {}
    for name, src in (("rover", ROVER), ("base", BASE)):
        obs, nav = tmp / f"{name}.obs", tmp / f"{name}.nav"
        subprocess.run(["convbin", "-r", "rtcm3", "-tr", SAMPLE_DATE, "10:00:00", "-v", "3.04",
                        "-od", "-os", "-o", str(obs), "-n", str(nav), str(src)],
                       capture_output=True, timeout=600, check=True)
        out[f"{name}_obs"], out[f"{name}_nav"] = obs, nav
    return out


def first_run(job: str, runs: int) -> dict:
    """``python -m tools.jit JOB`` (the warm-up of ``coopland compile``: the command on its
    default input, reporting what numba compiled) with an empty cache, then once more with
    that cache."""
    recs, second = [], None
    for _ in range(runs):
        cache = Path(tempfile.mkdtemp(prefix="numba-fresh-"))
        try:
            env = _env(NUMBA_CACHE_DIR=str(cache))
            _, cpu, p = run_once([sys.executable, "-m", "tools.jit", job], env)
            r = json.loads(p.stdout.strip().splitlines()[-1])
            if r.get("rc") != 0:
                raise RuntimeError(f"first run of {job}: {r}")
            recs.append({**r, "all_cpu_s": cpu})
            if second is None:
                _, _, p2 = run_once([sys.executable, "-m", "tools.jit", job], env)
                second = json.loads(p2.stdout.strip().splitlines()[-1])
        finally:
            shutil.rmtree(cache, ignore_errors=True)
    med = lambda k: round(statistics.median(r[k] for r in recs), 3)  # noqa: E731
    return {"compile_s": med("compile_s"), "compile_cpu_s": med("compile_cpu_s"), "all_cpu_s": med("all_cpu_s"),
            "wall_s": med("wall_s"), "kernels": recs[0]["kernels_compiled"],
            "kernel_names": recs[0]["kernels"],
            "second_run_kernels_compiled": second["kernels_compiled"],
            "second_run_compile_s": second["compile_s"]}


def pos_body(path: Path) -> list[str]:
    return [ln for ln in path.read_text().splitlines() if ln and not ln.startswith("%")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5, help="runs per start-up figure (median)")
    ap.add_argument("--post-runs", type=int, default=3, help="runs per post figure (median)")
    ap.add_argument("--fresh-runs", type=int, default=2, help="fresh-cache runs of post")
    ap.add_argument("--no-demo", action="store_true", help="skip the demo's fresh-cache run")
    a = ap.parse_args(argv)
    if shutil.which("rnx2rtkp") is None or shutil.which("convbin") is None:
        print("rnx2rtkp/convbin not found: apt-get install -y rtklib", file=sys.stderr)
        return 2
    res: dict = {"load_avg_start": round(os.getloadavg()[0], 2), "cpus": os.cpu_count()}
    tmp = Path(tempfile.mkdtemp(prefix="startup-bench-"))
    try:
        rx = to_rinex(tmp)
        # Warm the numba cache of post first (the start-up figures are of warm runs).
        run_once(coopland("post", ROVER, BASE, "--no-progress", "-o", tmp / "warm.pos"))

        res["python_bare_s"], res["python_bare_cpu_s"] = median_run([sys.executable, "-c", "pass"], a.runs)
        res["help_s"], res["help_cpu_s"] = median_run(coopland("--help"), a.runs)
        res["help_post_s"], _ = median_run(coopland("post", "--help"), a.runs)
        res["help_sim_s"], _ = median_run(coopland("sim", "--help"), a.runs)
        res["rnx2rtkp_help_s"], _ = median_run(["rnx2rtkp", "-?"], a.runs)
        print(f"help {res['help_s']} s (bare python {res['python_bare_s']} s, rnx2rtkp -? "
              f"{res['rnx2rtkp_help_s']} s)", file=sys.stderr)

        res["info_small_s"], res["info_small_cpu_s"] = median_run(coopland("info", BASE), a.runs)
        res["rnx2rtkp_single_sample_s"], _ = median_run(
            ["rnx2rtkp", "-p", "0", "-o", tmp / "sp.pos", rx["base_obs"], rx["base_nav"]], a.runs)
        print(f"info {res['info_small_s']} s (rnx2rtkp single {res['rnx2rtkp_single_sample_s']} s)",
              file=sys.stderr)

        res["post_sample_s"], res["post_sample_cpu_s"] = median_run(
            coopland("post", ROVER, BASE, "--no-progress", "-o", tmp / "s.pos"), a.post_runs)
        res["rnx2rtkp_sample_s"], _ = median_run(
            ["rnx2rtkp", "-p", "2", "-f", "2", "-sys", "G,E,C", "-o", tmp / "rk.pos",
             rx["rover_obs"], rx["base_obs"], rx["rover_nav"]], a.post_runs)
        print(f"post sample {res['post_sample_s']} s (rnx2rtkp {res['rnx2rtkp_sample_s']} s)",
              file=sys.stderr)

        fr = first_run("post", a.fresh_runs)
        res.update(first_run_compile_s=fr["compile_s"], first_run_compile_cpu_s=fr["compile_cpu_s"],
                   first_run_post_s=fr["wall_s"], first_run_kernels=fr["kernels"],
                   first_run_kernel_names=fr["kernel_names"],
                   second_run_kernels_compiled=fr["second_run_kernels_compiled"])
        print(f"post first run: {fr['kernels']} kernels, compile {fr['compile_s']} s "
              f"({fr['compile_cpu_s']} s CPU), then {fr['second_run_kernels_compiled']}", file=sys.stderr)
        if not a.no_demo:
            fd = first_run("demo", 1)
            res.update(demo_first_run_compile_s=fd["compile_s"],
                       demo_first_run_compile_cpu_s=fd["compile_cpu_s"],
                       demo_first_run_s=fd["wall_s"], demo_first_run_kernels=fd["kernels"],
                       demo_first_run_all_cpu_s=fd["all_cpu_s"],
                       demo_second_run_kernels_compiled=fd["second_run_kernels_compiled"])
            print(f"demo first run: {fd['kernels']} kernels, compile {fd['compile_s']} s "
                  f"({fd['compile_cpu_s']} s CPU), then {fd['second_run_kernels_compiled']}",
                  file=sys.stderr)

        if all(p.exists() for p in REAL):
            rover, base, nav = REAL
            args = ("post", rover, base, "--nav", nav, "--no-progress")
            res["post_real_blas1_s"], res["post_real_blas1_cpu_s"] = median_run(
                coopland(*args, "-o", tmp / "b1.pos"), a.post_runs)
            threads = str(os.cpu_count() or 1)
            res["post_real_blas_default_s"], res["post_real_blas_default_cpu_s"] = median_run(
                coopland(*args, "-o", tmp / "bn.pos"), a.post_runs, _env(OPENBLAS_NUM_THREADS=threads))
            res["post_real_blas_default_threads"] = int(threads)
            res["post_real_blas_same_output"] = pos_body(tmp / "b1.pos") == pos_body(tmp / "bn.pos")
            res["rnx2rtkp_real_s"], _ = median_run(
                ["rnx2rtkp", "-p", "2", "-f", "2", "-o", tmp / "rr.pos", rover, base, nav], a.post_runs)
            print(f"post real pair: 1 BLAS thread {res['post_real_blas1_s']} s, {threads} threads "
                  f"{res['post_real_blas_default_s']} s (rnx2rtkp {res['rnx2rtkp_real_s']} s)",
                  file=sys.stderr)
        else:
            res["post_real_skipped"] = f"{CSSR} not found"
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    res["load_avg_end"] = round(os.getloadavg()[0], 2)
    res["targets_met"] = {
        "help_le_0.3s": max(res["help_s"], res["help_post_s"], res["help_sim_s"]) <= 0.3,
        "info_small_le_1s": res["info_small_s"] <= 1.0,
        "post_first_run_compile_le_10s": res["first_run_compile_s"] <= 10.0,
        "demo_first_run_compile_le_10s": (res["demo_first_run_compile_s"] <= 10.0
                                          if "demo_first_run_compile_s" in res else None),
        "later_runs_compile_nothing": res["second_run_kernels_compiled"] == 0,
    }
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
