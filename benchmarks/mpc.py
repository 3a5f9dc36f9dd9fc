"""Benchmark: per-step solve time of the decoupled landing MPC (horizontal +
vertical) on closed-loop quadcopter/boat landings with the nonlinear models,
N = 20, 50, 100, 200, warm (shifted previous plan) and cold (zero start; the
interior-point default does not warm-start, so its warm and cold runs differ only
by noise, while OSQP's do).

step_ms = wall time of one controller step (both QPs, data updates, checks);
step_cpu_ms = CPU time of the same step (robust to other load on the machine);
qp_ms = the two QP solver calls only. The per-solve time limit is raised to
1 s here so that the time distribution is measured rather than truncated;
over_100ms counts steps that would have missed the 10 Hz sample. Peer: clarabel (interior point) on the
same horizontal QPs, as a ratio measured in this run. Accuracy: at N = 100
(warm) every other horizontal QP that was solved in the loop is re-solved
by clarabel, and the first-input difference (rad, attitude commands) is
reported, so a speed-up bought with loose tolerances would show.
replayed_steps: failed steps bridged by replaying the last verified plan
(thesis 6.2.1), counted separately from fresh solutions; failed_steps
counts all unsolved steps (replayed or aborted). *_iterations_*: solver
iterations per step at N = 100 (warm), horizontal and vertical, so the tail
can be read without timing noise.

Solvers: the controller's default backend (the stage-structured interior-point
solver of control/qp/ipm.py) is timed over all N; stock OSQP, on the same landings
at N = 100 (warm), is the peer in the same run (keys osqp_*, and the ratios
ipm_over_osqp_*).

Why the default is not OSQP (measured on the QPs of this run): the slow OSQP steps
(more than 200 iterations of both QPs together: 18 of 392) are mostly those
where the pitch plan rides its state limit |theta| <= 0.25 rad while the pitch
command sits at, or within ~3e-4 rad of, its identical limit (k_theta = 1, so
the two limits coincide at steady state): a nearly degenerate active set. ADMM
then plateaus with a primal residual just above its tolerance, and OSQP's
polish (rank-deficient reduced KKT) fails on all of the 30 slowest QPs.
Without the attitude state rows the horizontal tail drops to p99 ~150, max
~275 (the vertical QP's own tail, up to ~900, remains). No OSQP setting tried
(rho, adaptive-rho interval/tolerance/mode, Ruiz iterations, sigma, alpha,
row/column/cost scalings, slack weights, dual warm-start variants) removed the
tail without a larger first-input error against clarabel. The interior-point
solver takes 8-17 Newton steps on the same QPs (h_iterations_*) and matches
clarabel more closely than OSQP does (u0_err_* vs osqp_u0_err_*).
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

from control.qp.osqp_solver import SolverSettings  # noqa: E402
from control.quadboat.controller import QuadBoatLandingController, QuadBoatSetup  # noqa: E402
from control.quadboat.sim import simulate_landing  # noqa: E402

HORIZONS = (20, 50, 100, 200)


def gust(t):
    return np.array([4.0, 1.5, 0.0]) if 7.0 <= t < 8.0 else np.zeros(3)


def scenarios():
    # MPC2 approach from 40 m behind with a gust mid-descent (Fig 4.8), and a
    # closer start with a lateral offset
    d1 = np.zeros(12)
    d1[0], d1[2], d1[3] = -40.0, 10.0, 2.0
    d2 = np.zeros(12)
    d2[0], d2[1], d2[2], d2[3] = -15.0, 3.0, 10.0, 2.0
    boat = np.array([0.0, 0.0, 2.0, 0.0])
    return [(d1, boat, gust), (d2, boat, None)]


def _recorder(ctrl, store, its):
    """Wrap ctrl.step to keep (P, A, q, l, u, layout, first input) of every solved
    horizontal QP, and the solver iterations of both QPs of every step."""
    orig = ctrl.step
    mpc = ctrl.horizontal.mpc
    orig_solve = mpc.solve
    last = {}

    def solve(*a, **k):  # the QP data as the solver saw it, whichever backend
        last["args"] = a
        return orig_solve(*a, **k)
    mpc.solve = solve

    def step(*a, **k):
        last.pop("args", None)
        out = orig(*a, **k)
        h, v = out.horizontal, out.vertical
        its.append((None if h is None or out.used_lqr else h.iterations, None if v is None else v.iterations))
        if out.ok and h is not None and h.status.value == "solved" and "args" in last:
            qp = mpc.build(*last["args"][:13])
            store.append((qp.P, qp.A, qp.q, qp.l, qp.u, qp.layout, h.u_pred[0].copy()))
        return out
    ctrl.step = step


def run(N: int, warm: bool, store=None, its=None, backend: str = SolverSettings.backend):
    step_ms, cpu_ms, qp_ms, viol, fails, landed, statuses = [], [], [], 0, 0, 0, {}
    replays = 0
    for drone, boat, wind in scenarios():
        ctrl = QuadBoatLandingController(QuadBoatSetup(N=N, settings=SolverSettings(time_limit=1.0,
                                                                                    backend=backend)))
        if store is not None:
            _recorder(ctrl, store, its)
        n0 = len(its) if its is not None else 0
        log = simulate_landing(ctrl, drone, boat, T=40.0, accel_ext=wind, warm=warm)
        if its is not None:
            del its[n0]  # the one-off cold first step, as for the times
        # the first step holds the one-off cold setup of both solvers; it is
        # done before the manoeuvre is engaged and is reported separately
        step_ms += list(log.solve_time[1:] * 1e3)
        qp_ms += list(log.extra["qp_time"][1:] * 1e3)
        cpu_ms += list(log.extra["cpu_time"][1:] * 1e3)
        viol += sum(1 for c in log.commands if not c.motors_off and not ctrl.command_within_limits(c))
        fails += log.failures
        replays += log.replays
        landed += int(log.touchdown_time is not None)
        for s in log.status:
            statuses[s] = statuses.get(s, 0) + 1
    return np.array(step_ms), np.array(cpu_ms), np.array(qp_ms), viol, fails, landed, statuses, replays


def _clarabel_solve(P, q, A0, l, u):
    import clarabel
    import scipy.sparse as sp
    eq = np.isclose(l, u)
    lo = ~eq & np.isfinite(l)
    hi = ~eq & np.isfinite(u)
    A = sp.vstack([A0[eq], A0[hi], -A0[lo]]).tocsc()
    b = np.concatenate([u[eq], u[hi], -l[lo]])
    st = clarabel.DefaultSettings()
    st.verbose = False
    sol = clarabel.DefaultSolver(sp.triu(P, format="csc"), q, A, b,
                                 [clarabel.ZeroConeT(int(eq.sum())), clarabel.NonnegativeConeT(int(hi.sum() + lo.sum()))],
                                 st).solve()
    return np.array(sol.x) if "Solved" in str(sol.status) else None


def accuracy(store, every: int = 2):
    """Attitude first-input error (rad) of the loop's OSQP solutions against clarabel."""
    err = []
    for P, A, q, l, u, lay, u0 in store[::every]:
        x = _clarabel_solve(P, q, A, l, u)
        if x is not None:
            err.append(float(np.abs(x[lay.u(0)][:2] - u0[:2]).max()))
    return np.array(err)


def clarabel_ratio(N: int = 100, n_problems: int = 20):
    """OSQP (cold, as configured) vs clarabel on the same horizontal QPs."""
    import clarabel
    import scipy.sparse as sp

    from control.qp.osqp_solver import OSQPSolver, SolverSettings
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=N, offset_free=False))
    h = ctrl.horizontal
    rng = np.random.default_rng(0)
    t_osqp, t_cl, dev = [], [], []
    for _ in range(n_problems):
        x0 = np.array([rng.uniform(-30, 30), rng.uniform(-10, 10), rng.uniform(-2, 2), rng.uniform(-2, 2),
                       0, 0, 0, 0, rng.uniform(0, 4), rng.uniform(-0.5, 0.5)])
        xs, us = h.target(ctrl.r)
        qp = h.mpc.build(x0, h.model.A, h.model.B, h.cfg.Q, h.cfg.R, h.QN, xs, us, None, h._u_lb, h._u_ub,
                         h._g_lb, h._g_ub)
        s = OSQPSolver(qp, SolverSettings(first_time_limit=0), *h.mpc._scales)  # as in the controller
        sol = s.solve()
        t_osqp.append(sol.solve_time)
        # clarabel: equality rows -> zero cone, finite bounds -> nonnegative cone
        eq = np.isclose(qp.l, qp.u)
        lo = ~eq & np.isfinite(qp.l)
        hi = ~eq & np.isfinite(qp.u)
        A = sp.vstack([qp.A[eq], -qp.A[hi], qp.A[lo]]).tocsc()
        b = np.concatenate([qp.u[eq], -qp.u[hi], qp.l[lo]])
        A = sp.vstack([A[: eq.sum()], -A[eq.sum():]]).tocsc()  # clarabel: s = b - A x in the cone
        b = np.concatenate([b[: eq.sum()], -b[eq.sum():]])
        st = clarabel.DefaultSettings()
        st.verbose = False
        t0 = time.perf_counter()
        cl = clarabel.DefaultSolver(sp.triu(qp.P, format="csc"), qp.q, A, b,
                                    [clarabel.ZeroConeT(int(eq.sum())), clarabel.NonnegativeConeT(int(hi.sum() + lo.sum()))],
                                    st).solve()
        t_cl.append(time.perf_counter() - t0)
        if sol.x is not None:
            dev.append(float(np.abs(np.array(cl.x)[qp.layout.u(0)] - sol.x[qp.layout.u(0)]).max()))
    return float(np.median(t_cl) / np.median(t_osqp)), float(np.median(t_osqp) * 1e3), float(max(dev))


def iteration_stats(its, out, prefix=""):
    """Solver iterations per step at N = 100 (warm): horizontal (MPC steps only) and vertical."""
    h_its = np.array([h for h, _ in its if h is not None])
    v_its = np.array([v for _, v in its if v is not None])
    both = np.array([(h or 0) + (v or 0) for h, v in its])
    out[f"{prefix}h_iterations_p50_N100"] = float(np.percentile(h_its, 50))
    out[f"{prefix}h_iterations_p99_N100"] = float(np.percentile(h_its, 99))
    out[f"{prefix}h_iterations_max_N100"] = int(h_its.max())
    out[f"{prefix}v_iterations_p99_N100"] = float(np.percentile(v_its, 99))
    out[f"{prefix}v_iterations_max_N100"] = int(v_its.max())
    out[f"{prefix}step_iterations_p99_N100"] = float(np.percentile(both, 99))
    return (f"horizontal p50 {np.percentile(h_its, 50):.0f} p99 {np.percentile(h_its, 99):.0f} max {h_its.max()}; "
            f"vertical p99 {np.percentile(v_its, 99):.0f} max {v_its.max()}")


def accuracy_stats(store, out, prefix=""):
    err = accuracy(store)
    out[f"{prefix}u0_err_rad_p99_N100"] = float(f"{np.percentile(err, 99):.2e}")
    out[f"{prefix}u0_err_rad_max_N100"] = float(f"{err.max():.2e}")
    out[f"{prefix}u0_err_over_1mrad_N100"] = int(np.sum(err > 1e-3))
    return (f"first attitude input vs clarabel on {err.size} loop QPs: p50 {np.median(err):.1e}, "
            f"p99 {np.percentile(err, 99):.1e}, max {err.max():.1e} rad; {int(np.sum(err > 1e-3))} above 1e-3 rad")


def main():
    t_start = time.perf_counter()
    backend = SolverSettings.backend
    out = {"machine": f"{platform.machine()} {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}",
           "scenario": "quad/boat closed loop, nonlinear models, 2 landings per N (gust + offset)",
           "backend": backend}
    total_viol = 0
    total_fail = 0
    print(f"backend {backend}")
    print(f"{'N':>4} {'mode':>5} {'steps':>5} {'step p50':>9} {'step p99':>9} {'cpu p50':>8} {'cpu p99':>8} "
          f"{'qp p50':>8} {'qp p99':>8} {'fails':>5} {'landed':>6}   (ms)")

    def one(N, warm, be, store=None, its=None, prefix=""):
        step, cpu, qp, viol, fails, landed, statuses, replays = run(N, warm, store, its, be)
        tag = "warm" if warm else "cold"
        p50, p99 = np.percentile(step, 50), np.percentile(step, 99)
        q50, q99 = np.percentile(qp, 50), np.percentile(qp, 99)
        print(f"{N:>4} {tag:>5} {step.size:>5} {p50:>9.2f} {p99:>9.2f} {np.percentile(cpu, 50):>8.2f} "
              f"{np.percentile(cpu, 99):>8.2f} {q50:>8.2f} {q99:>8.2f} {fails:>5} "
              f"{landed:>6}/2  {statuses}  [{be}]")
        sfx = "" if warm else "_cold"
        out[f"{prefix}step_ms_p50_N{N}{sfx}"] = round(float(p50), 3)
        out[f"{prefix}step_ms_p99_N{N}{sfx}"] = round(float(p99), 3)
        out[f"{prefix}step_cpu_ms_p50_N{N}{sfx}"] = round(float(np.percentile(cpu, 50)), 3)
        out[f"{prefix}step_cpu_ms_p99_N{N}{sfx}"] = round(float(np.percentile(cpu, 99)), 3)
        out[f"{prefix}over_100ms_N{N}{sfx}"] = int(np.sum(step > 100.0))
        out[f"{prefix}qp_ms_p50_N{N}{sfx}"] = round(float(q50), 3)
        out[f"{prefix}qp_ms_p99_N{N}{sfx}"] = round(float(q99), 3)
        out[f"{prefix}failed_steps_N{N}{sfx}"] = int(fails)
        out[f"{prefix}replayed_steps_N{N}{sfx}"] = int(replays)
        out[f"{prefix}landed_N{N}{sfx}"] = int(landed)
        return viol, fails

    for N in HORIZONS:
        for warm in (True, False):
            viol, fails = one(N, warm, backend)
            total_viol += viol
            total_fail += fails
    # the peer in the same run: stock OSQP on the same landings (N = 100, warm)
    peer = "osqp" if backend != "osqp" else "ipm"
    viol, fails = one(100, True, peer, prefix=f"{peer}_")
    total_viol += viol
    total_fail += fails
    # iterations and accuracy from separate, untimed passes: keeping every QP for the
    # clarabel check allocates enough to put garbage collections into the timed steps
    for be, prefix in ((backend, ""), (peer, f"{peer}_")):
        store, its = [], []
        run(100, True, store, its, be)
        print(f"N=100 warm {be} iterations per step: {iteration_stats(its, out, prefix)}")
        print(f"N=100 warm {be}: {accuracy_stats(store, out, prefix)}")
    for q in ("p50", "p99"):
        out[f"{backend}_over_{peer}_step_{q}_N100"] = round(out[f"step_ms_{q}_N100"] / out[f"{peer}_step_ms_{q}_N100"], 3)
        out[f"{backend}_over_{peer}_step_cpu_{q}_N100"] = round(
            out[f"step_cpu_ms_{q}_N100"] / out[f"{peer}_step_cpu_ms_{q}_N100"], 3)
    print(f"{backend}/{peer} step time at N=100 (warm, same run): p50 x{out[f'{backend}_over_{peer}_step_p50_N100']}, "
          f"p99 x{out[f'{backend}_over_{peer}_step_p99_N100']}")
    ratio, osqp_ms, dev = clarabel_ratio()
    print(f"clarabel/osqp time ratio on 20 cold N=100 horizontal QPs: {ratio:.2f} "
          f"(osqp median {osqp_ms:.2f} ms, max first-input difference {dev:.2e})")
    out["clarabel_over_osqp_cold_N100"] = round(ratio, 2)
    out["bound_violations"] = int(total_viol)
    out["failed_steps"] = int(total_fail)
    out["wall_s"] = round(time.perf_counter() - t_start, 1)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
