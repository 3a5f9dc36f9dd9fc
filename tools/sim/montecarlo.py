"""Monte Carlo over random initial relative positions and the summary statistics
of summary.json (one object per controller)."""
from __future__ import annotations

from collections import Counter

import numpy as np

from tools.sim.engine import VIOLATION_TOL_M, RunResult, run_landing
from tools.sim.scenarios import Scenario

TOUCHDOWN_VZ_MIN = -0.5   # m/s, relative (requirement)
TOUCHDOWN_ERR_MAX = 0.3   # m, horizontal (requirement)


def run_seeds(sc: Scenario, controller: str, seed: int, runs: int, gnss: str = "model", progress=None,
              record: bool = True, jobs: int = 1) -> list[RunResult]:
    """Run `runs` landings; run k uses seed (seed * 100003 + k) so a run is reproducible alone.
    jobs > 1: that many worker processes share the runs (run_calls), same results."""
    return run_calls(run_landing, [((sc, controller), dict(seed=run_seed(seed, k), gnss=gnss, record=record))
                                   for k in range(runs)], jobs, progress)


def run_calls(fn, calls: list[tuple[tuple, dict]], jobs: int = 1, progress=None) -> list:
    """fn(*args, **kwargs) for each (args, kwargs) of calls, results in the order of calls;
    progress(result) as each finishes. jobs > 1: in that many worker processes
    (tools.tasks.run_tasks; every run depends on its own seed only, so the results are those of
    jobs = 1). Each run limits BLAS to one thread itself (tools.blas)."""
    from tools.tasks import Task, run_tasks

    out = [None] * len(calls)
    for done in run_tasks([Task(str(i), fn, a, kw) for i, (a, kw) in enumerate(calls)], jobs, capture=False):
        out[int(done.key)] = done.value
        if progress is not None:
            progress(done.value)
    return out


def run_seed(seed: int, k: int) -> int:
    return int(seed) * 100003 + int(k)


def _f(x):
    return None if x is None or not np.isfinite(x) else round(float(x), 4)


def run_record(r: RunResult) -> dict:
    """One run's outcome for runs.json (rerun it alone with run_landing(..., seed=r.seed))."""
    return {"seed": r.seed, "start": [round(r.start.dx, 3), round(r.start.dy, 3), round(r.start.h, 3),
                                      round(r.start.speed, 3)],
            "landed": r.landed, "attempts": r.attempts, "aborts": r.abort_reasons,
            "touchdown_t_s": _f(r.touchdown_t), "touchdown_vz_mps": _f(r.touchdown_vz),
            "touchdown_err_m": _f(r.touchdown_err), "min_margin_m": _f(r.min_margin),
            "violation_m": _f(r.violation), "violation_at_t_dx_dy_h": r.violation_at, "gnss_epochs": r.gnss_counts,
            "pauses": getattr(r, "pauses", 0), "climb_samples": getattr(r, "climbs", 0)}


def summarize(results: list[RunResult], wall_s: float | None = None, vz_min: float = TOUCHDOWN_VZ_MIN,
              err_max: float = TOUCHDOWN_ERR_MAX) -> dict:
    """The per-controller summary object of summary.json (units in the key names).
    vz_min (m/s) and err_max (m): the scenario's touchdown requirements counted in
    touchdown_vz_ok / touchdown_err_ok (defaults: the quad-boat ones)."""
    n = len(results)
    landed = [r for r in results if r.landed]
    vz = [r.touchdown_vz for r in landed]
    err = [r.touchdown_err for r in landed]
    solver = np.concatenate([r.trace["solver_ms"] for r in results if r.trace]) if results and results[0].trace \
        else np.array([])
    solver = solver[np.isfinite(solver)]
    solver_cpu = np.concatenate([r.trace.get("solver_cpu_ms", []) for r in results if r.trace]) if results \
        and results[0].trace else np.array([])
    solver_cpu = solver_cpu[np.isfinite(solver_cpu)]
    sim_t = sum(r.sim_time for r in results)
    wall = sum(r.wall_time for r in results) if wall_s is None else wall_s
    cpu = sum(getattr(r, "cpu_time", 0.0) for r in results)
    reasons = Counter()
    for r in results:
        for a in r.abort_reasons:
            reasons[a.split(":")[0].split(" for ")[0][:60]] += 1
    return {
        "runs": n,
        "landed": len(landed),
        "first_attempt_rate": _f(sum(r.first_attempt for r in results) / n) if n else None,
        "retries": int(sum(r.attempts - 1 for r in results)),
        "aborts": int(sum(r.aborts for r in results)),
        "failures": int(n - len(landed)),
        "safety_violations": int(sum(r.violation > VIOLATION_TOL_M for r in results)),
        "safety_violation_tol_m": VIOLATION_TOL_M,
        "max_violation_m": _f(max((r.violation for r in results), default=None)),
        "touchdown_vz_min_mps": _f(min(vz)) if vz else None,
        "touchdown_vz_ok": int(sum(v >= vz_min for v in vz)),
        "touchdown_err_max_m": _f(max(err)) if err else None,
        "touchdown_err_ok": int(sum(e <= err_max for e in err)),
        "contact_before_cutoff": int(sum(r.contact_before_cutoff for r in results)),
        "time_to_land_s_median": _f(np.median([r.touchdown_t for r in landed])) if landed else None,
        "min_safety_margin_m": _f(min(r.min_margin for r in results)) if n else None,
        "solver_ms_p50": _f(np.percentile(solver, 50)) if solver.size else None,
        "solver_ms_p99": _f(np.percentile(solver, 99)) if solver.size else None,
        # the same steps in CPU time of the controller's thread (wall times grow with other load)
        "solver_cpu_ms_p50": _f(np.percentile(solver_cpu, 50)) if solver_cpu.size else None,
        "solver_cpu_ms_p99": _f(np.percentile(solver_cpu, 99)) if solver_cpu.size else None,
        "realtime_factor": _f(sim_t / wall) if wall > 0 else None,
        # simulated s per CPU s of the runs: the realtime factor of an otherwise idle machine
        "cpu_realtime_factor": _f(sim_t / cpu) if cpu > 0 else None,
        "paused_runs": int(sum(getattr(r, "pauses", 0) > 0 for r in results)),
        "climb_samples": int(sum(getattr(r, "climbs", 0) for r in results)),
        "abort_reasons": dict(reasons),
        "gnss_epochs": dict(sum((Counter(r.gnss_counts) for r in results), Counter())),
    }
