"""Closed-loop landing simulator speed (tools.sim, error-model GNSS).

realtime_factor = simulated seconds / wall seconds over a few quad-boat landings
(plant RK4 at 50 Hz, IMU, GNSS error model, link, cooperative EKF at 50 Hz, heave
estimator, supervisor + MPC at 10 Hz). The controller's share is measured from
its step times, giving the factor of everything else (sim_only_realtime_factor).
The machine is shared: wall-clock factors drop with other load, so the same factors
are also given per CPU second of this process (cpu_realtime_factor, the factor of an
otherwise idle core; controller CPU from the steps' thread CPU time), with the load.
Peer: control.quadboat.sim.simulate_landing (truth-state feedback, no sensors, no EKF) on
the same starts, in the same run. Monte Carlo throughput: tools.sim.montecarlo.run_seeds
over MC_RUNS random starts with jobs = 1 and jobs = 2 (worker processes, spawn and
numba-cache load included), same run (mc_realtime_factor_jobs1/2, mc_jobs2_speedup).
Usage: python benchmarks/sim.py [mpc|vhmpc]. Last line: one JSON object.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

# benchmarks/ holds estimation.py: the project root must come first on the path
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from control.quadboat.controller import QuadBoatLandingController, QuadBoatSetup  # noqa: E402
from control.quadboat.model import SineHeave  # noqa: E402
from control.quadboat.sim import simulate_landing  # noqa: E402
from tools.sim import Start, get_scenario, run_landing  # noqa: E402
from tools.sim.engine import WARMUP_S  # noqa: E402
from tools.sim.montecarlo import run_seeds  # noqa: E402

STARTS = [Start(-15.0, 6.0, 8.0, 1.0), Start(10.0, -8.0, 10.0, 0.5), Start(-6.0, -12.0, 9.0, 2.0)]
MC_RUNS = 12


def monte_carlo(sc, controller: str) -> dict:
    out = {}
    for jobs in (1, 2):
        t0 = time.perf_counter()
        res = run_seeds(sc, controller, seed=0, runs=MC_RUNS, jobs=jobs, record=False)
        out[jobs] = sum(r.sim_time for r in res) / (time.perf_counter() - t0)
    return {"mc_runs": MC_RUNS, "mc_realtime_factor_jobs1": round(out[1], 1),
            "mc_realtime_factor_jobs2": round(out[2], 1), "mc_jobs2_speedup": round(out[2] / out[1], 2)}


def main(controller: str = "mpc") -> dict:
    sc = get_scenario("quad-boat")
    run_landing(sc, controller, seed=0, start=STARTS[0])  # warm numba/osqp caches
    sim_t = wall = ctrl = cpu = ctrl_cpu = 0.0
    landed = 0
    load0 = os.getloadavg()[0]
    for k, s in enumerate(STARTS):
        t0, c0 = time.perf_counter(), time.process_time()
        r = run_landing(sc, controller, seed=k, start=s)
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
        sim_t += r.sim_time
        ctrl += float(np.nansum(r.trace["solver_ms"])) / 1e3
        ctrl_cpu += float(np.nansum(r.trace.get("solver_cpu_ms", np.nan))) / 1e3
        landed += r.landed
    peer_t = peer_wall = 0.0
    for s in STARTS:
        c = QuadBoatLandingController(QuadBoatSetup(N=50))
        d = np.zeros(12)
        d[0], d[1], d[2], d[3] = s.dx, s.dy, s.h, s.speed
        t0 = time.perf_counter()
        log = simulate_landing(c, d, np.array([0.0, 0.0, 2.0, 0.0]), T=60.0, heave=SineHeave(0.8, 0.1))
        peer_wall += time.perf_counter() - t0
        peer_t += log.t[-1]
    ours = sim_t / wall
    peer = peer_t / peer_wall
    mc = monte_carlo(sc, controller)
    return {**mc, "benchmark": "sim", "controller": controller, "runs": len(STARTS), "landed": landed,
            "simulated_s": round(sim_t, 1), "wall_s": round(wall, 2), "realtime_factor": round(ours, 1),
            "controller_share": round(ctrl / wall, 3),
            "sim_only_realtime_factor": round(sim_t / max(wall - ctrl, 1e-9), 1),
            "cpu_s": round(cpu, 2), "cpu_realtime_factor": round(sim_t / cpu, 1),
            "controller_cpu_share": round(ctrl_cpu / cpu, 3),
            "sim_only_cpu_realtime_factor": round(sim_t / max(cpu - ctrl_cpu, 1e-9), 1),
            "load_avg_1min": [round(load0, 2), round(os.getloadavg()[0], 2)],
            "peer": "control.quadboat.sim.simulate_landing (no sensors/EKF)", "peer_realtime_factor": round(peer, 1),
            "ratio_vs_peer": round(ours / peer, 3), "goal_realtime_factor": 50, "warmup_s_included": WARMUP_S}


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1] if len(sys.argv) > 1 else "mpc")))
