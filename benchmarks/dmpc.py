"""Benchmark (thesis Fig 6.11): per-step horizontal solve time of the centralized MPC
(Algorithm 5: one QP over both vehicles, 10 states) against the distributed MPC
(Algorithms 6/7: a drone QP with 8 states and a boat QP with 4 states) at
N = 193, on closed-loop quadcopter/boat rendezvous with the linear 12-state plant.

Both use the same split-able cost (B.2 weights, stage weight as terminal weight,
see control.quadboat.dmpc), so they steer to the same plans (tests/test_control_dmpc.py);
only the problem structure differs. Each loop runs on its own commands; in the
distributed loop plans are exchanged once per sample (the other's plan from the
previous sample, shifted one stage). Times: wall time of the whole solve call
(data update, QP solver, verification) and its CPU time (thread_time, robust to other
load). The two distributed nodes run on different vehicles, so the distributed
step time is the larger of the two (dist_ms_*); their sum (one CPU) is reported too.
Solver: LinearMPC's default backend (the interior-point solver of control/qp/ipm.py;
*_iter_* are its Newton steps).
Prints one JSON object as its last line.
"""
from __future__ import annotations

import json
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from dataclasses import replace  # noqa: E402

from control.mpc.horizontal import HorizontalMPC  # noqa: E402
from control.mpc.linear_model import c2d_zoh  # noqa: E402
from control.qp.osqp_solver import SolverSettings  # noqa: E402
from control.quadboat.controller import QuadBoatSetup, quadboat_horizontal_config  # noqa: E402
from control.quadboat.dmpc import (BoatHorizontalMPC, DroneHorizontalMPC, boat_plan, constant_velocity_plan,
                                   drone_plan)
from control.quadboat.model import quadboat_horizontal_continuous, quadboat_horizontal_reduced  # noqa: E402

N = 193
STEPS = 150  # 15 s at 10 Hz per start
# starts [dx, dy, vx_drone] with the boat at 2 m/s east: 40 m behind (Fig 4.8), and closer with an offset
STARTS = ((-40.0, 0.0, 2.0), (-15.0, 3.0, 2.0), (10.0, -8.0, 0.0))
# no time limit: the distribution is measured, not truncated
SETUP = QuadBoatSetup(N=N, offset_free=False, settings=SolverSettings(time_limit=0.0, first_time_limit=0.0))


def _reduce(z):
    return np.array([z[0] - z[8], z[1] - z[9], *z[2:8], z[10], z[11]])


def _plant():
    s = SETUP
    return c2d_zoh(quadboat_horizontal_continuous(s.quad, s.boat, psi0=s.psi0, v0=s.v_ref), s.dt)


def _z0(start):
    z = np.zeros(12)
    z[0], z[1], z[2], z[10] = start[0], start[1], start[2], SETUP.v_ref
    return z


def _timed(f, *a):
    c0, w0 = time.thread_time(), time.perf_counter()
    r = f(*a)
    return r, 1e3 * (time.perf_counter() - w0), 1e3 * (time.thread_time() - c0)


def central_loop(full, start):
    s = SETUP
    red = quadboat_horizontal_reduced(full)
    mpc = HorizontalMPC(red, replace(quadboat_horizontal_config(s), terminal="stage"))
    r = np.array([0.0, 0.0, s.v_ref, 0.0])
    z, wall, cpu, its = _z0(start), [], [], []
    for k in range(STEPS):
        res, w, c = _timed(mpc.solve, _reduce(z), r)
        if k > 0:  # the first, cold solve includes the solver setup
            wall.append(w), cpu.append(c), its.append(res.iterations)
        if not res.ok:
            raise RuntimeError(f"centralized solve failed at step {k}: {res.status.value} {res.message}")
        z = full.A @ z + full.B @ res.command
    return wall, cpu, float(np.hypot(*_reduce(z)[0:2])), its


def distributed_loop(full, start):
    s, dt = SETUP, SETUP.dt
    d, b = DroneHorizontalMPC(s), BoatHorizontalMPC(s)
    z = _z0(start)
    dw, dc, bw, bc, its = [], [], [], [], []
    dp = bp = None
    boat_pos = []
    for k in range(STEPS):
        t, xh = k * dt, _reduce(z)
        boat_pos.append(z[8:10].copy())
        if bp is None:
            bp = constant_velocity_plan("boat", t, dt, N, [0.0, 0.0], [z[10], 0.0], b.us)
        rd, w1, c1 = _timed(d.solve, xh[0:8], d.target(bp, t, N))
        ub = np.array([z[10], 0.0])
        new_bp = bp
        if dp is not None:
            shift = z[8:10] - boat_pos[int(round(dp.t0 / dt))]
            rb, w2, c2 = _timed(b.solve, np.array([0.0, 0.0, z[10], z[11]]), b.target(dp, t, N, shift))
            if not rb.ok:
                raise RuntimeError(f"boat solve failed at step {k}: {rb.status.value} {rb.message}")
            if k > 1:
                bw.append(w2), bc.append(c2), its.append(max(rd.iterations, rb.iterations))
            ub, new_bp = rb.command, boat_plan(t, dt, rb, b)
        if not rd.ok:
            raise RuntimeError(f"drone solve failed at step {k}: {rd.status.value} {rd.message}")
        if k > 0:
            dw.append(w1), dc.append(c1)
        dp, bp = drone_plan(t, dt, rd), new_bp
        z = full.A @ z + full.B @ np.concatenate([rd.command, ub])
    # align: boat times start one step later (it needs a drone plan first)
    n = min(len(dw), len(bw))
    return dw[-n:], dc[-n:], bw[-n:], bc[-n:], float(np.hypot(*_reduce(z)[0:2])), its


def _p(a, q):
    return round(float(np.percentile(a, q)), 3)


def main():
    full = _plant()
    cw, cc, dw, dc, bw, bc, cend, dend, ci, di = [], [], [], [], [], [], [], [], [], []
    for st in STARTS:
        w, c, e, it = central_loop(full, st)
        cw += w
        cc += c
        ci += it
        cend.append(e)
        a, b_, c_, d_, e2, it2 = distributed_loop(full, st)
        di += it2
        dw += a
        dc += b_
        bw += c_
        bc += d_
        dend.append(e2)
    dw, dc, bw, bc = map(np.asarray, (dw, dc, bw, bc))
    n = min(len(dw), len(bw))
    mx_w = np.maximum(dw[:n], bw[:n])
    mx_c = np.maximum(dc[:n], bc[:n])
    out = {
        "N": N, "steps_central": len(cw), "steps_dist": int(n),
        "central_ms_p50_N193": _p(cw, 50), "central_ms_p99_N193": _p(cw, 99),
        "dist_drone_ms_p50_N193": _p(dw, 50), "dist_drone_ms_p99_N193": _p(dw, 99),
        "dist_boat_ms_p50_N193": _p(bw, 50), "dist_boat_ms_p99_N193": _p(bw, 99),
        "dist_ms_p50_N193": _p(mx_w, 50), "dist_ms_p99_N193": _p(mx_w, 99),
        "dist_sum_ms_p50_N193": _p(dw[:n] + bw[:n], 50),
        "ratio_dist_vs_central_p50": round(float(np.percentile(mx_w, 50) / np.percentile(cw, 50)), 3),
        "ratio_dist_vs_central_p99": round(float(np.percentile(mx_w, 99) / np.percentile(cw, 99)), 3),
        "central_cpu_ms_p50_N193": _p(cc, 50), "dist_cpu_ms_p50_N193": _p(mx_c, 50),
        "ratio_dist_vs_central_cpu_p50": round(float(np.percentile(mx_c, 50) / np.percentile(cc, 50)), 3),
        "backend": SolverSettings.backend,
        "central_iter_p50": _p(ci, 50), "central_iter_p99": _p(ci, 99),
        "dist_iter_p50": _p(di, 50), "dist_iter_p99": _p(di, 99),
        "final_distance_m_central": [round(e, 4) for e in cend],
        "final_distance_m_dist": [round(e, 4) for e in dend],
        "machine": platform.machine(), "load_1min": round(os.getloadavg()[0], 2),
    }
    print(f"centralized (10 states): p50 {out['central_ms_p50_N193']} ms, p99 {out['central_ms_p99_N193']} ms")
    print(f"distributed drone (8 states): p50 {out['dist_drone_ms_p50_N193']} ms; boat (4 states): "
          f"p50 {out['dist_boat_ms_p50_N193']} ms; max of both p50 {out['dist_ms_p50_N193']} ms, "
          f"p99 {out['dist_ms_p99_N193']} ms")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
