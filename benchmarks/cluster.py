"""Monte Carlo campaign and batch post-processing: serial vs a 2-worker Dask cluster, same run.

The cluster is real: ``dask scheduler`` and two ``dask worker --nthreads 1`` processes on
loopback (tests/dask_helpers.ProcessCluster). Both sides are warm when timed - this process has
run a landing and a post-processing job, every worker has imported the project and run one
landing and one post-processing job (numba's kernels loaded) - so the figures compare steady-state throughput; the cluster
start is reported apart (cluster_start_s). Steady state also for the garbage collector: this
process's heap and each worker's are frozen before the timing (as a serial campaign freezes its
own after its first run, a worker after its first task), so the one-time collection before a
freeze (60-150 ms) falls in no timed repetition.

The campaign is measured ``--repeat`` times (default 3), serial and cluster each time; every
figure of the campaign is that of the repetition with the median speedup (``speedups``,
``speedup_min``, ``serial_s_all``, ``cluster_s_all`` list them all): on this shared machine one
40-landing measurement moves by several per cent from run to run (1.78-1.91 in seven single
runs of one afternoon).

* campaign: the same RUNS quad-boat MPC landings (tools.sim.campaign.run_campaign, runs.jsonl
  streamed) with jobs = 1 here (serial_s) and on the cluster (cluster_s, client connection and
  worker check included); speedup = serial_s / cluster_s; identical: every run record of runs.jsonl
  equal, every field and trace sample, but the measured times (wall, CPU, solver step).
* overhead_ms_per_task: what distributing costs per run, from the scheduler's task stream (the
  workers' own start/stop times of every task): the gaps on each worker between the end of one
  landing task and the start of its next (result hand-in, scheduling, transfer:
  worker_gap_ms_per_task) plus the time inside each task outside the landing itself (seed, record
  encoding: in_task_ms_per_task), over the runs; in_task_ms_median / _max the same per task
  (a first task that collected before freezing its worker's heap, tools.tasks._freeze_worker_heap,
  60-150 ms, would show as the max; the warm-up above takes it out of the timing). idle_ms_per_task = (workers x cluster_s - sum of
  the runs' own wall times) / runs also counts the start and the tail, where one worker idles while
  the other finishes its last run (that part shrinks with campaign size, not per task).
  noop_task_ms: the same pipeline (tools.tasks.run_tasks) on NOOP trivial tasks, wall per task.
* batch: coopland post --batch of 20 jobs (the real pairs of ../shared/data and data/sample_*,
  repeated) with --jobs 1 and with --cluster; batch_speedup = serial / cluster wall time.
* Both serial measurements are split in two halves timed before and after the cluster's (the
  campaign's second half by --resume), so that a load drifting during the run weighs on both.
  cores_used_serial / cores_used_cluster: the runs' CPU seconds over the wall time of each side -
  the CPU the shared machine gave it (a speedup >= 1.8 needs the cluster to get >= 1.8x the
  serial side's cores).

The machine's 2 cores are shared with other work: the 1-minute load average before and after
is given (load_avg_1min); speedups are depressed while it is above ~0.5. Last line: one JSON object.
"""
from __future__ import annotations

import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import cloudpickle
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))            # benchmarks/ holds estimation.py: the project first
sys.path.append(str(ROOT / "tests"))     # ProcessCluster

from dask_helpers import ProcessCluster  # noqa: E402
from tools.batch.job import run_job  # noqa: E402
from tools.batch.manifest import read_manifest  # noqa: E402
from tools.cli import main as coopland  # noqa: E402
from tools.sim.campaign import Campaign, landing_task, run_campaign, untimed  # noqa: E402
from tools.sim.montecarlo import run_record  # noqa: E402
from tools.sim.scenarios import get_scenario  # noqa: E402
from tools import heap  # noqa: E402
from tools.tasks import Task, _call_blob, run_tasks  # noqa: E402

RUNS, SEED, WORKERS, BATCH_JOBS, NOOP = 40, 7, 2, 20, 200
SHARED = (ROOT / ".." / "shared" / "data").resolve()
DATA = ROOT / "data"
# (name, rover, base, mode, options, truth): the README's truths of ../shared/data
PAIRS = [
    ("sample", DATA / "sample_rover.rtcm3", DATA / "sample_base.rtcm3", "kinematic", "", str(DATA / "sample_truth.pos")),
    ("str", SHARED / "swift-gnss-converters/week-rollover-STR24.rtcm3",
     SHARED / "swift-gnss-converters/week-rollover-STR17.rtcm3", "kinematic", "",
     "-4467074.3577 2683011.9038 -3667008.2845"),
    ("sept", SHARED / "cssrlib/SEPT078M1.21O", SHARED / "cssrlib/3034078M1.21O", "kinematic",
     f"--nav {SHARED / 'cssrlib/SEPT078M.21P'} --base-pos -3959400.631 3385704.533 3667523.111",
     "-3962108.673 3381309.574 3668678.638"),
    ("rinex2", SHARED / "rtklib/rinex/07590920.05o", SHARED / "rtklib/rinex/30400920.05o", "kinematic",
     "--base-pos -3978241.958 3382840.234 3649900.853", ""),
    ("geofis", SHARED / "geofis-ppk/rover_2022-02-25_13-26-06_GNSS-1.obs",
     SHARED / "geofis-ppk/base_2022-02-25_00-00-00_GNSS-1.obs", "static",
     f"--nav {SHARED / 'geofis-ppk/base_2022-02-25_00-00-00_GNSS-1.nav'} "
     "--base-pos 2078720.6329 -5683487.5402 2007608.6397", "2077971.2964 -5684020.9218 2006789.7159"),
]


def _manifest(path: Path) -> tuple[int, list[str]]:
    pairs = [p for p in PAIRS if p[1].exists() and p[2].exists()]
    missing = [p[0] for p in PAIRS if p not in pairs]
    lines = ["name,rover,base,mode,options,truth"]
    for i in range(BATCH_JOBS):
        name, rover, base, mode, opts, truth = pairs[i % len(pairs)]
        lines.append(f'{name}-{i // len(pairs) + 1},{rover},{base},{mode},"{opts}",{truth}')
    path.write_text("\n".join(lines) + "\n")
    return len(pairs), missing


def _halves(manifest: Path) -> tuple[Path, Path]:
    """The manifest's jobs in two manifests (every other job: both halves hold every pair)."""
    head, *jobs = manifest.read_text().splitlines()
    out = []
    for i in (0, 1):
        p = manifest.with_name(f"{manifest.stem}-{i + 1}.csv")
        p.write_text("\n".join([head] + jobs[i::2]) + "\n")
        out.append(p)
    return out[0], out[1]


def _timeline(stream: list[dict]) -> tuple[float, float, dict[int, float]]:
    """(sum over workers of the gaps between consecutive landing tasks, sum of the tasks' compute
    spans) in s, and each task's compute span by its run's seed, from the scheduler's task
    stream (keys coopland-landing-CONTROLLER-SEED-TOKEN)."""
    spans: dict = {}
    by_seed: dict[int, float] = {}
    for rec in stream:
        key = str(rec.get("key", ""))
        if key.startswith("coopland-landing"):
            for ss in rec.get("startstops", ()):
                if ss["action"] == "compute":
                    spans.setdefault(rec["worker"], []).append((ss["start"], ss["stop"]))
                    by_seed[int(key.split("-")[3])] = ss["stop"] - ss["start"]
    gaps = task = 0.0
    for sp in spans.values():
        sp.sort()
        gaps += sum(max(b[0] - a[1], 0.0) for a, b in zip(sp, sp[1:]))
        task += sum(b - a for a, b in sp)
    return gaps, task, by_seed


def _untimed(out: Path) -> list[dict]:
    """The campaign's run records without the measured times, every other field and trace sample."""
    recs = [json.loads(ln) for ln in (out / "runs.jsonl").read_text().splitlines()]
    return sorted((untimed(r) for r in recs if "controller" in r), key=lambda r: r["k"])


def _rows(pos: Path) -> list[str]:
    """The solution lines of a .pos (its % header names the output file and the time of the run)."""
    return [ln for ln in pos.read_text().splitlines() if not ln.startswith("%")]


def _batch(manifest: Path, out: Path, extra: list[str]) -> tuple[float, int]:
    t0 = time.perf_counter()
    rc = coopland(["post", "--batch", str(manifest), *extra, "-o", str(out)])
    return time.perf_counter() - t0, rc


def _campaign(cl, camp: Campaign, out: Path) -> dict:
    """One serial / cluster measurement of the RUNS-landing campaign (outputs under ``out``)."""
    from distributed import Client, get_task_stream

    # serial, cluster, serial: the serial campaign in two sessions (its first half, then --resume)
    # around the cluster's, so that a load that drifts during the benchmark weighs on both alike
    t0 = time.perf_counter()
    run_campaign(camp, ["mpc"], RUNS // 2, out / "serial", progress=False, log=lambda m: None)
    serial_s = time.perf_counter() - t0
    with Client(cl.address) as c, get_task_stream(client=c) as stream:   # the workers' own timeline
        t0 = time.perf_counter()
        clu = run_campaign(camp, ["mpc"], RUNS, out / "cluster", cluster=cl.address, progress=False,
                           log=lambda m: None)
        cluster_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    ser = run_campaign(camp, ["mpc"], RUNS, out / "serial", resume=True, progress=False, log=lambda m: None)
    serial_s += time.perf_counter() - t0
    identical = _untimed(out / "serial") == _untimed(out / "cluster") and len(clu.results["mpc"]) == RUNS
    identical = identical and [run_record(r) for r in ser.results["mpc"]] == [run_record(r) for r in clu.results["mpc"]]
    run_s = sum(r.wall_time for r in clu.results["mpc"])
    gaps_s, task_s, span_by_seed = _timeline(stream.data)
    in_task = [span_by_seed[r.seed] - r.wall_time for r in clu.results["mpc"] if r.seed in span_by_seed]
    return {
        "serial_s": round(serial_s, 2), "cluster_s": round(cluster_s, 2),
        "speedup": round(serial_s / cluster_s, 3),
        "overhead_ms_per_task": round((gaps_s + task_s - run_s) / RUNS * 1e3, 1),
        "worker_gap_ms_per_task": round(gaps_s / RUNS * 1e3, 1),
        "in_task_ms_per_task": round((task_s - run_s) / RUNS * 1e3, 1),
        "in_task_ms_median": round(float(np.median(in_task)) * 1e3, 2) if in_task else None,
        "in_task_ms_max": round(max(in_task) * 1e3, 1) if in_task else None,
        "idle_ms_per_task": round((WORKERS * cluster_s - run_s) / RUNS * 1e3, 1),
        "run_s_mean_on_workers": round(run_s / RUNS, 3),
        # CPU the machine gave each side (in cores): under other load the 2 workers may get far
        # less than twice the serial process's share, which caps the speedup whatever the cluster does
        "cores_used_serial": round(sum(r.cpu_time for r in ser.results["mpc"]) / serial_s, 2),
        "cores_used_cluster": round(sum(r.cpu_time for r in clu.results["mpc"]) / cluster_s, 2),
        "identical": bool(identical),
    }


def main(repeat: int = 3) -> dict:
    load0 = os.getloadavg()[0]
    tmp = Path(tempfile.mkdtemp(prefix="coopland-cluster-bench-"))
    camp = Campaign("quad-boat", get_scenario("quad-boat"), "model", SEED)
    landing_task(camp, "mpc", RUNS, False)          # warm: numba kernels, imports (a run not timed)
    # steady state on both sides: this process's heap frozen as a serial campaign freezes it after
    # its first run, each worker's as after its first task (below), so that no repetition pays
    # the one-time collection before a freeze (60-150 ms) and the others not
    heap.freeze(collect_first=True)
    manifest = tmp / "jobs.csv"
    n_pairs, missing = _manifest(manifest)
    t0 = time.perf_counter()
    with ProcessCluster(workers=WORKERS, log_dir=tmp / "dask") as cl:
        from distributed import Client
        with Client(cl.address) as c:   # every worker runs one landing and one post job: kernels loaded
            warm = read_manifest(manifest)[0]
            for i, w in enumerate(c.scheduler_info()["workers"]):
                job = dataclasses.replace(warm, name=f"warm{i}")
                row = c.submit(run_job, job, str(tmp / "warm"), workers=[w], pure=False).result()
                assert row["status"] == "ok", row
                # then a landing as the campaign's tasks go (tools.tasks): the worker collects and
                # freezes its heap after it, the post job's garbage gone
                blob = cloudpickle.dumps(Task(f"warm-landing-{i}", landing_task, (camp, "mpc", RUNS + 1, False)))
                rec = c.submit(_call_blob, blob, workers=[w], pure=False).result()
                assert rec["ok"], rec
        start_s = time.perf_counter() - t0

        reps = [_campaign(cl, camp, tmp / f"rep{i + 1}") for i in range(repeat)]
        # the repetition of median speedup gives every figure: one noisy repetition cannot make it
        med = sorted(reps, key=lambda r: r["speedup"])[len(reps) // 2]
        with Client(cl.address) as c:
            t0 = time.perf_counter()
            done = list(run_tasks([Task(f"noop-{i}", abs, (-i,)) for i in range(NOOP)], client=c))
            noop_ms = (time.perf_counter() - t0) / NOOP * 1e3
            assert sorted(d.value for d in done) == list(range(NOOP)), [d.error for d in done if d.error][:3]

        # the batch: serial in this process (warm after one job), then on the cluster
        coopland(["post", str(PAIRS[0][1]), str(PAIRS[0][2]), "--no-progress", "-o", str(tmp / "warm.pos")])
        halves = _halves(manifest)      # serial, cluster, serial again, as the campaign
        batch_serial_s, rc1 = _batch(halves[0], tmp / "batch-serial", ["--jobs", "1"])
        batch_cluster_s, rc2 = _batch(manifest, tmp / "batch-cluster", ["--cluster", cl.address])
        more_s, rc3 = _batch(halves[1], tmp / "batch-serial", ["--jobs", "1"])
        batch_serial_s, rc1 = batch_serial_s + more_s, rc1 or rc3
    heap.unfreeze()
    same_pos = all(_rows(tmp / "batch-serial" / f.name) == _rows(f) for f in (tmp / "batch-cluster").glob("*.pos"))
    return {
        "benchmark": "cluster", "runs": RUNS, "workers": WORKERS, "scenario": "quad-boat", "controller": "mpc",
        **{k: v for k, v in med.items() if k != "identical"}, "goal_speedup": 1.8, "goal_overhead_ms": 50,
        "repeats": repeat, "speedups": [r["speedup"] for r in reps],
        "speedup_min": min(r["speedup"] for r in reps),
        "serial_s_all": [r["serial_s"] for r in reps], "cluster_s_all": [r["cluster_s"] for r in reps],
        "overhead_ms_per_task_max": max(r["overhead_ms_per_task"] for r in reps),
        "noop_task_ms": round(noop_ms, 2),
        "identical": all(r["identical"] for r in reps), "cluster_start_s": round(start_s, 1),
        "batch_jobs": BATCH_JOBS, "batch_pairs": n_pairs, "batch_pairs_missing": missing,
        "batch_serial_s": round(batch_serial_s, 2), "batch_cluster_s": round(batch_cluster_s, 2),
        "batch_speedup": round(batch_serial_s / batch_cluster_s, 3), "batch_all_ok": rc1 == 0 and rc2 == 0,
        "batch_pos_identical": bool(same_pos),
        "load_avg_1min": [round(load0, 2), round(os.getloadavg()[0], 2)], "cpus": os.cpu_count(),
    }


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3,
                    help="serial / cluster measurements of the campaign, one after the other (default 3)")
    a = ap.parse_args()
    if a.repeat < 1:
        ap.error(f"--repeat {a.repeat}: needs at least one measurement")
    print(json.dumps(main(a.repeat)))
