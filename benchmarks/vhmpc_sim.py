"""VH-MPC against the fixed-horizon MPC in the closed-loop simulator of `coopland sim`
(issue 23): the same starts (run k of seed S uses seed S*100003+k for both controllers),
time to land (median, p90), overshoot, the safety figures and the per-step solve times
measured in the loop.

    python benchmarks/vhmpc_sim.py --runs 300 --jobs 2                 # quad-boat, waves-gust, fixedwing-car
    python benchmarks/vhmpc_sim.py --scenario quad-boat --runs 30

Overshoot (m), as of a step response: how far the truth relative position runs past the
platform along the initial line of sight (a = p . p0/|p0|) from its first crossing of the
platform (a <= 0) until the approach stops (a no longer decreasing); 0 if it never crosses.
``targets`` names each target of issue 23 (true/false) for each scenario; the solve-time targets are
judged on the CPU times (wall times on a shared machine measure the other load too).
Time to rendezvous: the first time the truth horizontal distance is within 0.3 m (the descent
to the deck follows). Excursion (m): the largest -a over the whole flight, which adds the station keeping over the
deck (GNSS noise, hover) to the overshoot and grows with the time spent hovering. Solve times: the controller step of each sample (horizontal
search + vertical QP + command) in wall time (``solver_ms``) and CPU time of the stepping
thread or process (``solver_cpu_ms``: insensitive to other load on the machine, which
inflates wall times; the load average is printed with the figures). Fixed-wing: --plant
model (the identified closed-loop model of C.1) unless --plant jsbsim is given.
Last line: one JSON object.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

# the repository first: benchmarks/estimation.py would shadow the estimation package
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

QUAD = ("quad-boat", "quad-boat-waves-gust")
FIXEDWING = ("fixedwing-car",)
TARGET_P99_MS, TARGET_MAX_MS = 10.0, 25.0
RENDEZVOUS_M = 0.3  # m: the touchdown error budget
VZ_MIN_MPS = -0.5   # m/s: quadcopter touchdown relative vertical speed floor
FW_TOUCHDOWN_M = 0.5  # m: fixed-wing roof contact radius of a landing


def _along(trace):
    dx, dy = np.asarray(trace["dx"], float), np.asarray(trace["dy"], float)
    r0 = np.hypot(dx[0], dy[0]) if dx.size else 0.0
    return (dx * dx[0] + dy * dy[0]) / r0 if r0 > 1e-6 else np.zeros(dx.size)


def overshoot_m(trace) -> float:
    """First peak (m) past the platform along the initial line of sight (module doc)."""
    a = _along(trace)
    past = np.flatnonzero(a <= 0.0)
    if past.size == 0:
        return 0.0
    i0 = int(past[0])
    stop = np.flatnonzero(np.diff(a[i0:]) >= 0.0)
    j = i0 + (int(stop[0]) if stop.size else a.size - 1 - i0)
    return float(max(0.0, -a[i0: j + 1].min()))


def rendezvous_s(trace, tol: float = RENDEZVOUS_M) -> float:
    """First time (s) the truth horizontal distance is within tol (m): the horizontal rendezvous,
    which the descent then follows (nan if never)."""
    d = np.hypot(np.asarray(trace["dx"], float), np.asarray(trace["dy"], float))
    i = np.flatnonzero(d <= tol)
    return float(trace["t"][i[0]] - trace["t"][0]) if i.size else float("nan")


def excursion_m(trace) -> float:
    """Largest distance (m) past the platform along the initial line of sight, whole flight."""
    a = _along(trace)
    return float(max(0.0, -a.min())) if a.size else float("nan")


def _pct(a, q):
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return round(float(np.percentile(a, q)), 3) if a.size else None


def _max(a):
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return round(float(a.max()), 3) if a.size else None


def run_scenario(name: str, runs: int, seed: int, jobs: int, plant: str) -> dict:
    if name in FIXEDWING:
        from tools.sim.fixedwing.montecarlo import run_fw_seeds, summarize_fw
        from tools.sim.fixedwing.scenario import FIXEDWING_SCENARIOS
        sc = FIXEDWING_SCENARIOS[name]
        run = lambda ctrl: run_fw_seeds(sc, ctrl, seed, runs, plant=plant, jobs=jobs)
        summ = lambda res, wall: summarize_fw(sc, res, wall)
    else:
        from tools.sim.montecarlo import run_seeds, summarize
        from tools.sim.scenarios import get_scenario
        sc = get_scenario(name)
        run = lambda ctrl: run_seeds(sc, ctrl, seed, runs, jobs=jobs)
        summ = summarize
    out = {"runs": runs, "seed": seed}
    by = {}
    for ctrl in ("mpc", "vhmpc"):
        t0 = time.perf_counter()
        res = run(ctrl)
        s = summ(res, time.perf_counter() - t0)
        by[ctrl] = res
        landed = [r.touchdown_t for r in res if r.landed]
        wall = np.concatenate([r.trace["solver_ms"] for r in res])
        cpu = np.concatenate([r.trace["solver_cpu_ms"] for r in res])
        p = "vh" if ctrl == "vhmpc" else "mpc"
        out.update({
            f"{p}_time_to_land_median_s": _pct(landed, 50), f"{p}_time_to_land_p90_s": _pct(landed, 90),
            f"{p}_overshoot_m_max": _max([overshoot_m(r.trace) for r in res]),
            f"{p}_excursion_m_max": _max([excursion_m(r.trace) for r in res]),
            f"{p}_time_to_rendezvous_median_s": _pct([rendezvous_s(r.trace) for r in res], 50),
            f"{p}_landed": s["landed"], f"{p}_first_attempt_rate": s["first_attempt_rate"],
            f"{p}_safety_violations": s["safety_violations"], f"{p}_touchdown_vz_min_mps": s["touchdown_vz_min_mps"],
            f"{p}_touchdown_err_max_m": s["touchdown_err_max_m"],
            f"{p}_solver_ms_p50": _pct(wall, 50), f"{p}_solver_ms_p99": _pct(wall, 99), f"{p}_solver_ms_max": _max(wall),
            f"{p}_solver_cpu_ms_p50": _pct(cpu, 50), f"{p}_solver_cpu_ms_p99": _pct(cpu, 99),
            f"{p}_solver_cpu_ms_max": _max(cpu)})
        if name in FIXEDWING:
            out[f"{p}_touchdown_constraint_met"] = s["touchdown_constraint_met"]
            out[f"{p}_crashes"] = s["crashes"]
            out[f"{p}_runway_violations"] = s["runway_violations"]
        print(f"{name} {ctrl}: {s['landed']}/{runs} landed, first attempt {s['first_attempt_rate']}, "
              f"{s['safety_violations']} violations, vz >= {s['touchdown_vz_min_mps']}, err <= "
              f"{s['touchdown_err_max_m']} m, time to land median/p90 {out[f'{p}_time_to_land_median_s']}/"
              f"{out[f'{p}_time_to_land_p90_s']} s, step CPU p50/p99/max {out[f'{p}_solver_cpu_ms_p50']}/"
              f"{out[f'{p}_solver_cpu_ms_p99']}/{out[f'{p}_solver_cpu_ms_max']} ms", flush=True)
    out["time_ratio_vh_vs_mpc"] = round(out["vh_time_to_land_median_s"] / out["mpc_time_to_land_median_s"], 4)
    out["time_ratio_p90_vh_vs_mpc"] = round(out["vh_time_to_land_p90_s"] / out["mpc_time_to_land_p90_s"], 4)
    # paired: the same start flown by both
    d = [a.touchdown_t - b.touchdown_t for a, b in zip(by["vhmpc"], by["mpc"]) if a.landed and b.landed]
    out["paired_vh_minus_mpc_s_median"] = _pct(d, 50)
    out["paired_vh_later_by_0.5s_runs"] = int(np.sum(np.asarray(d) > 0.5))
    if name in FIXEDWING:  # a landing is a roof contact within 0.5 m meeting the touchdown constraint (3.11)
        safe = (out["vh_touchdown_constraint_met"] == runs and out["vh_crashes"] == 0
                and out["vh_runway_violations"] == 0 and out["vh_touchdown_err_max_m"] <= FW_TOUCHDOWN_M)
    else:
        safe = out["vh_touchdown_vz_min_mps"] >= VZ_MIN_MPS and out["vh_touchdown_err_max_m"] <= RENDEZVOUS_M
    # each target of issue 23 on its own, so a report can say which one does not hold
    out["targets"] = {
        "median_time_ratio_le_1": out["time_ratio_vh_vs_mpc"] <= 1.0,
        "p90_time_ratio_le_1": out["time_ratio_p90_vh_vs_mpc"] <= 1.0,
        "overshoot_le_mpc": out["vh_overshoot_m_max"] <= out["mpc_overshoot_m_max"] + 1e-9,
        "first_attempt_all_no_violations": out["vh_first_attempt_rate"] == 1.0 and out["vh_safety_violations"] == 0,
        "touchdown_safe": bool(safe),
        "cpu_p99_le_10ms": out["vh_solver_cpu_ms_p99"] <= TARGET_P99_MS,
        "cpu_max_le_25ms": out["vh_solver_cpu_ms_max"] <= TARGET_MAX_MS}
    out["targets_met"] = all(out["targets"].values())
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", action="append", choices=QUAD + FIXEDWING)
    ap.add_argument("--runs", type=int, default=300)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--plant", default="model", choices=("model", "jsbsim"))
    a = ap.parse_args()
    t0 = time.perf_counter()
    load0 = os.getloadavg()
    res = {name: run_scenario(name, a.runs, a.seed, a.jobs, a.plant) for name in (a.scenario or QUAD + FIXEDWING)}
    out = {"scenarios": res, "fixedwing_plant": a.plant, "jobs": a.jobs, "benchmark_s": round(time.perf_counter() - t0, 1),
           # solve times were taken on a shared machine: the load they were taken at
           "load_avg_1_5_15min_start": [round(v, 2) for v in load0],
           "load_avg_1_5_15min_end": [round(v, 2) for v in os.getloadavg()], "cpu_count": os.cpu_count(),
           "all_targets_met": all(r["targets_met"] for r in res.values())}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
