"""Rascal 110 in JSBSim with the TECS / cascaded lateral autopilots: closed-loop
parameters identified from step tests (tools.sim.fixedwing.identify) against
thesis appendix C.1 (at 25 m/s, and at 20 and 30 m/s in by_speed_m_s), course step metrics of JSBSim vs the C.1 course model, and
plant speed.

wall_ms_per_sim_s: wall time of RascalPlant.step (autopilot + FDM at 120 Hz,
commands held for 0.1 s as the 10 Hz MPC does) per simulated second, median of
3 repetitions of 60 s of manoeuvring flight. Peer in the same run: JSBSim's
fdm.run() alone at 120 Hz with fixed controls (jsbsim_only_ms_per_sim_s), and
the ratio. Needs jsbsim and the aircraft root (COOPLAND_JSBSIM_ROOT or
../shared/jsbsim). Last line: one JSON object.
"""
from __future__ import annotations

import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from tools.sim.fixedwing import RascalPlant  # noqa: E402
from tools.sim.fixedwing.identify import (COURSE_TEST, THESIS_C1, c1_course_response, identify,  # noqa: E402
                                          step_metrics, step_test)


def plant_speed(p: RascalPlant, sim_s: float = 60.0) -> float:
    p.reset(0.0, 0.0, 50.0, 25.0, 0.0)
    n = int(sim_s / 0.1)
    t0 = time.perf_counter()
    for k in range(n):
        t = 0.1 * k
        p.step(0.5 * math.sin(0.3 * t), 0.03 * math.sin(0.2 * t), 0.3 * math.sin(0.1 * t), 0.1)
    return (time.perf_counter() - t0) / sim_s * 1e3


def jsbsim_speed(p: RascalPlant, sim_s: float = 60.0) -> float:
    p.reset(0.0, 0.0, 50.0, 25.0, 0.0)
    fdm, n = p.fdm, int(sim_s * p.rate_hz)
    t0 = time.perf_counter()
    for _ in range(n):
        fdm.run()
    return (time.perf_counter() - t0) / sim_s * 1e3


def main() -> dict:
    root = (os.environ.get("COOPLAND_JSBSIM_ROOT")
            or str(Path(__file__).resolve().parent.parent / ".." / "shared" / "jsbsim"))
    p = RascalPlant(root=root)
    t0 = time.perf_counter()
    p.reset(0.0, 0.0, 20.0, 25.0, 0.0)
    reset_ms = (time.perf_counter() - t0) * 1e3
    r = identify(p)
    rc = step_test(p, "course", COURSE_TEST)
    amp, t_step = COURSE_TEST[1][0], COURSE_TEST[0][1]
    mj = step_metrics(rc.t, rc.y, t_step, amp)
    c1 = c1_course_response(rc)
    mc = step_metrics(rc.t, c1, t_step, amp)
    rms_c1 = float(np.sqrt(np.mean((c1 - rc.y) ** 2)))
    # the MPC flies 15..30 m/s: the same identification at the envelope's ends
    by_speed = {}
    for v in (20.0, 30.0):
        rv = identify(p, v0=v)
        by_speed[f"{v:.0f}"] = {k: round(getattr(rv, k), 3) for k in ("tau_a_s", "k_a", "tau_gamma_s", "k_gamma",
                                                                      "k1", "k2", "k3", "k4")}
    ours = [plant_speed(p) for _ in range(3)]
    peer = [jsbsim_speed(p) for _ in range(3)]
    wall, raw = statistics.median(ours), statistics.median(peer)
    print("identified (JSBSim closed loop) vs thesis C.1:")
    for k, name in (("tau_a_s", "tau_a s"), ("k_a", "k_a"), ("tau_gamma_s", "tau_gamma s"), ("k_gamma", "k_gamma"),
                    ("k1", "k1"), ("k2", "k2"), ("k3", "k3"), ("k4", "k4")):
        print(f"  {name:12s} {getattr(r, k):8.3f}   thesis {THESIS_C1[k]:6.2f}")
    print(f"  fit RMS: a {r.rmse_a:.3f} m/s^2, gamma {r.rmse_gamma:.4f} rad, chi {r.rmse_chi:.4f} rad, "
          f"x3 {r.rmse_x3:.4f} rad/s")
    print(f"course step {amp} rad: JSBSim rise {mj.rise_s:.2f} s overshoot {mj.overshoot:.1%} settle(5%) "
          f"{mj.settle_s:.2f} s | C.1 model rise {mc.rise_s:.2f} s overshoot {mc.overshoot:.1%} "
          f"settle {mc.settle_s:.2f} s | RMS(C.1 - JSBSim) {rms_c1:.3f} rad")
    print(f"plant step {wall:.2f} ms per simulated s (JSBSim alone {raw:.2f}); reset (flown trim) {reset_ms:.1f} ms; "
          f"load {os.getloadavg()[0]:.2f}")
    for v, d in by_speed.items():
        print(f"at {v} m/s: " + ", ".join(f"{k} {x:.3f}" for k, x in d.items()))
    out = {"tau_a_s": r.tau_a_s, "k_a": r.k_a, "tau_gamma_s": r.tau_gamma_s, "k_gamma": r.k_gamma,
           "course_k1": r.k1, "course_k2": r.k2, "course_k3": r.k3, "course_k4": r.k4,
           "rmse_a": r.rmse_a, "rmse_gamma": r.rmse_gamma, "rmse_chi": r.rmse_chi,
           "thesis_tau_a_s": THESIS_C1["tau_a_s"], "thesis_k_a": THESIS_C1["k_a"],
           "thesis_tau_gamma_s": THESIS_C1["tau_gamma_s"], "thesis_k_gamma": THESIS_C1["k_gamma"],
           "thesis_course_k1": THESIS_C1["k1"], "thesis_course_k2": THESIS_C1["k2"],
           "thesis_course_k3": THESIS_C1["k3"], "thesis_course_k4": THESIS_C1["k4"],
           "course_rise_s": mj.rise_s, "course_overshoot": mj.overshoot, "course_settle5_s": mj.settle_s,
           "c1_course_rise_s": mc.rise_s, "c1_course_overshoot": mc.overshoot, "c1_course_settle5_s": mc.settle_s,
           "course_rms_c1_vs_jsbsim_rad": rms_c1,
           "wall_ms_per_sim_s": wall, "jsbsim_only_ms_per_sim_s": raw, "plant_over_jsbsim": wall / raw,
           "reset_ms": reset_ms, "loadavg_1min": os.getloadavg()[0], "by_speed_m_s": by_speed}
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in out.items()}


if __name__ == "__main__":
    print(json.dumps(main()))
