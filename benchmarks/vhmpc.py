"""VH-MPC inner problem: horizon-change cost and VH step times (wall and CPU), ours vs osqp.

Ours = control.vhmpc.StageOSQP (OSQP's ADMM on the forward-recursive stage
factorization); peers = stock osqp 1.1.3 with a new setup per horizon (a) and
with one cached workspace per horizon (b). Same settings for all (eps 1e-4,
check_termination 5, adaptive rho every 50 iterations at tolerance 2: VHConfig's
defaults; a sub-run repeats the N ~ 100 case at osqp's 25 / 5). Problem: the
quadcopter/boat horizontal VH-MPC (control.quadboat.vhmpc) and an LTV
variant linearized about a turning heading (a new model every sample, so no
workspace can be reused). Numba compile/cache-load time is measured
separately and excluded. Last line: one JSON object.
"""
from __future__ import annotations

import json
import os
import time

import numpy as np
import osqp
import scipy.sparse as sp

from control.quadboat.vhmpc import ltv_quadboat_models, quadboat_initial_horizon, quadboat_vh
from control.vhmpc import ADMMSettings, StageOSQP, to_sparse
from control.vhmpc.outer import VHConfig

EPS = 1e-4
CHECK, RHO_TOL = 5, 2.0  # VHConfig's defaults (osqp's: 25, 5; the "osqp_defaults" sub-run)
SET = ADMMSettings(eps_abs=EPS, eps_rel=EPS, check_termination=CHECK, adaptive_rho_tolerance=RHO_TOL)
OSQP_KW = dict(verbose=False, eps_abs=EPS, eps_rel=EPS, check_termination=CHECK, adaptive_rho_interval=50,
               adaptive_rho_tolerance=RHO_TOL, polishing=False, warm_starting=True)
STEPS = 40  # timed samples per case, after one untimed cold-start sample


def ms(t):
    return 1e3 * t


def osqp_setup(P, q, A, l, u, eps=EPS, rho=0.1, check=None, tol=None):
    kw = dict(OSQP_KW, eps_abs=eps, eps_rel=eps, rho=rho)
    if check is not None:
        kw.update(check_termination=check, adaptive_rho_tolerance=tol)
    m = osqp.OSQP()
    m.setup(sp.triu(P, format="csc"), q, A, l, u, **kw)
    return m


def initial_state(xs, k=0):
    x = xs.copy()
    x[0], x[1] = -15.0 + 0.05 * k, 6.0 - 0.02 * k
    return x


def refactor_vs_N(data, Ns):
    s = StageOSQP(data, SET, N=10)
    out = {}
    for N in Ns:
        ours, setup = [], []
        for rep in range(30):
            s.set_horizon(N + 1)
            s.factorize()
            t0 = time.perf_counter()
            s.set_horizon(N)  # truncate by one
            s.factorize()
            t1 = time.perf_counter()
            s.set_horizon(N + 1)  # extend by one
            s.factorize()
            t2 = time.perf_counter()
            ours.append(max(t1 - t0, t2 - t1))
        P, q, A, l, u, _ = to_sparse(data, N)
        for rep in range(7):
            t0 = time.perf_counter()
            osqp_setup(P, q, A, l, u)
            setup.append(time.perf_counter() - t0)
        out[N] = (ms(np.median(ours)), ms(np.median(setup)))
    return out


def vh_problem(eps=EPS, rho=0.1, check=CHECK, tol=RHO_TOL):
    """The rendezvous VH-MPC problem with the same ADMM settings as the osqp peers."""
    return quadboat_vh(cfg=VHConfig(N_max=201, inner="admm", settings=ADMMSettings(
        eps_abs=eps, eps_rel=eps, rho=rho, check_termination=check, adaptive_rho_tolerance=tol)))


def vh_steps(prob, Nc, ltv_models=None):
    """Per-step wall time (s) of testing horizons Nc-1, Nc-2, Nc for (a), (b), (c), and the
    ADMM iterations per step. Sample 0 (cold start of every method) is not timed."""
    mpc = prob.mpc
    solver = mpc.solver
    eps, rho = solver.settings.eps_abs, solver.settings.rho
    ck, tol = solver.settings.check_termination, solver.settings.adaptive_rho_tolerance
    data0 = solver.data.copy()
    horizons = (Nc - 1, Nc - 2, Nc)
    ta, tb, tc, diffs = [], [], [], []
    cpu = {"a": [], "b": [], "c": []}  # time.process_time per step (robust to a shared machine)
    iters = {"a": 0, "b": 0, "c": 0}
    cached = {}
    if ltv_models is None:
        for N in horizons:
            P, q, A, l, u, mp = to_sparse(data0, N)
            cached[N] = (osqp_setup(P, q, A, l, u, eps, rho, ck, tol), mp)
    prev_a, prev_c = {}, {}
    for k in range(STEPS + 1):
        x0 = initial_state(prob.xs, k)
        lc, uc = mpc.stages.coupling_bounds(x0)
        if ltv_models is not None:
            As, Bs = ltv_models[k]
        # ---- (c) ours
        t0, c0 = time.perf_counter(), time.process_time()
        if ltv_models is not None:
            solver.update_model(1, F=mpc.stages.coupling_F(As, Bs))
        solver.update_vectors(lc=lc, uc=uc)
        sols = {}
        for N in horizons:
            solver.set_horizon(N)
            if N in prev_c:
                solver.warm_start(x=prev_c[N].x, y=(prev_c[N].yl, prev_c[N].yc))
            sols[N] = solver.solve()
        tc.append(time.perf_counter() - t0)
        cpu["c"].append(time.process_time() - c0)
        iters["c"] += sum(sl.iterations for sl in sols.values()) if k else 0
        prev_c = sols
        d = solver.data
        # ---- (a) osqp, new setup per horizon (matrix assembly excluded)
        flat = {N: to_sparse(d, N) for N in horizons}
        t = c = 0.0
        for N in horizons:
            P, q, A, l, u, mp = flat[N]
            t0, c0 = time.perf_counter(), time.process_time()
            m = osqp_setup(P, q, A, l, u, eps, rho, ck, tol)
            if N in prev_a:
                m.warm_start(x=prev_a[N][0], y=prev_a[N][1])
            r = m.solve()
            t += time.perf_counter() - t0
            c += time.process_time() - c0
            prev_a[N] = (r.x, r.y)
            iters["a"] += r.info.iter if k else 0
            if sols[N].ok and r.info.status_val == 1:
                diffs.append(np.abs(mp.stage_to_x(sols[N].x) - r.x).max())
        ta.append(t)
        cpu["a"].append(c)
        # ---- (b) osqp, one cached workspace per horizon (LTI only)
        if ltv_models is None:
            t = c = 0.0
            for N in horizons:
                m, mp = cached[N]
                P, q, A, l, u, _ = flat[N]
                t0, c0 = time.perf_counter(), time.process_time()
                m.update(q=q, l=l, u=u)
                iters["b"] += m.solve().info.iter if k else 0
                t += time.perf_counter() - t0
                c += time.process_time() - c0
            tb.append(t)
            cpu["b"].append(c)
    cut = lambda t: np.array(t[1:])
    per = {m: round(v / STEPS, 1) for m, v in iters.items() if v}
    global LAST_CPU
    LAST_CPU = {m: cut(v) for m, v in cpu.items() if v}
    return cut(ta), cut(tb), cut(tc), max(diffs) if diffs else float("nan"), per


LAST_CPU = {}  # per-step CPU times of the last vh_steps call


def cpu_summary():
    """Medians (ms) and ratios of the per-step CPU times of the last vh_steps call."""
    c = LAST_CPU
    out = {f"{m}_ms_p50": round(ms(np.median(v)), 3) for m, v in c.items()}
    out["ours_ms_p99"] = round(ms(np.percentile(c["c"], 99)), 3)
    if "b" in c:
        out["ratio_vs_cached"] = round(float(np.median(c["c"]) / np.median(c["b"])), 3)
    out["ratio_vs_setup"] = round(float(np.median(c["c"]) / np.median(c["a"])), 3)
    return out


def closed_loop(dx, dy, c=200.0, inner="admm"):
    """VH-MPC landing on the linear quadcopter/boat model with the thesis budget t_max = 50 ms:
    (N, wall ms) per sample from the start to the rendezvous; candidates on ``inner``."""
    prob = quadboat_vh(cfg=VHConfig(N_max=201, c=c, t_max=0.05, inner=inner))
    x = prob.xs.copy()
    x[0], x[1] = dx, dy
    guess = quadboat_initial_horizon(prob, x)
    trace, plan, missed = [], None, 0
    for _ in range(300):
        r = prob.mpc.step(x, N_guess=guess)
        if r.ok:
            plan = list(r.U)
            trace.append((r.N, ms(r.seconds)))
        else:
            # no plan within the budget: replay the last plan (what the supervisor does)
            missed += 1
            if not plan:
                raise RuntimeError(f"closed loop: first sample failed ({r.status})")
        x = prob.A @ x + prob.B @ plan.pop(0)
        if r.ok and r.N <= prob.mpc.cfg.N_min:
            break
    return guess, np.array(trace), missed


def accuracy(prob, Ns):
    """Max |x_ours - x_osqp| at tight tolerances (1e-7) on the rendezvous QP."""
    worst = 0.0
    for N in Ns:
        s = StageOSQP(prob.mpc.solver.data, ADMMSettings(eps_abs=1e-7, eps_rel=1e-7, max_iter=50000), N=N)
        lc, uc = prob.mpc.stages.coupling_bounds(initial_state(prob.xs))
        s.update_vectors(lc=lc, uc=uc)
        sol = s.solve()
        P, q, A, l, u, mp = to_sparse(s.data, N)
        m = osqp.OSQP()
        m.setup(sp.triu(P, format="csc"), q, A, l, u, verbose=False, eps_abs=1e-7, eps_rel=1e-7, max_iter=50000)
        r = m.solve()
        if not sol.ok or r.info.status_val != 1:
            raise RuntimeError(f"accuracy run N={N}: ours {sol.status}, osqp {r.info.status}")
        worst = max(worst, float(np.abs(mp.stage_to_x(sol.x) - r.x).max()))
    return worst


def main():
    t0 = time.perf_counter()
    prob = vh_problem()
    s = StageOSQP(prob.mpc.solver.data, SET, N=20)
    s.solve()
    compile_s = time.perf_counter() - t0
    out = {"numba_compile_or_cache_load_s": round(compile_s, 2)}
    # One untimed pass of the N~100 sequence first: in a fresh process the first warm step runs
    # code paths (horizon change, warm start, rho update) for the first time and measured ~6 ms
    # against ~3 ms on the same step in a second pass; a controller does that once at start-up,
    # so it is reported on its own instead of setting the p99 of 40 steps.
    _, _, tw, _, _ = vh_steps(vh_problem(), 100)
    out["first_step_ms_fresh_process"] = round(ms(tw[0]), 3)
    Ns = [10, 25, 50, 100, 150, 200]
    rf = refactor_vs_N(prob.mpc.solver.data, Ns)
    print("N  refactor_ms(ours, |dN|=1)  setup_ms(osqp)")
    for N in Ns:
        print(f"{N:4d} {rf[N][0]:10.4f} {rf[N][1]:10.3f}")
    out["refactor_ms_N200"] = round(rf[200][0], 4)
    out["setup_ms_osqp_N200"] = round(rf[200][1], 3)
    out["refactor_ms_by_N"] = {str(N): round(rf[N][0], 4) for N in Ns}
    out["setup_ms_osqp_by_N"] = {str(N): round(rf[N][1], 3) for N in Ns}
    diffs = []
    for Nc in (100, 200):
        ta, tb, tc, dmax, its = vh_steps(prob, Nc)
        diffs.append(dmax)
        print(f"LTI N~{Nc}: step ms p50/p99  (a) setup {ms(np.median(ta)):.2f}/{ms(np.percentile(ta, 99)):.2f}"
              f"  (b) cached {ms(np.median(tb)):.2f}/{ms(np.percentile(tb, 99)):.2f}"
              f"  (c) ours {ms(np.median(tc)):.2f}/{ms(np.percentile(tc, 99)):.2f}   ADMM iterations/step {its}")
        out[f"lti_N{Nc}_iterations_per_step"] = its
        out[f"lti_N{Nc}_ms_p50"] = {"osqp_setup": round(ms(np.median(ta)), 3),
                                   "osqp_cached": round(ms(np.median(tb)), 3), "ours": round(ms(np.median(tc)), 3)}
        out[f"lti_N{Nc}_cpu"] = cpu_summary()
        if Nc == 100:
            out["vh_step_ms_p99_N100"] = round(ms(np.percentile(tc, 99)), 3)
            out["lti_ratio_vs_cached"] = round(float(np.median(tc) / np.median(tb)), 3)
            out["lti_ratio_vs_setup"] = round(float(np.median(tc) / np.median(ta)), 3)
    # sensitivity runs (the same settings for every solver in each)
    for key, label, kw in (("eps1e-3", "eps 1e-3", dict(eps=1e-3)),  # osqp's default tolerance
                           ("rho0.03", "rho 0.03", dict(rho=0.03)),
                           ("osqp_defaults_check25_tol5", "check 25, rho tol 5", dict(check=25, tol=5.0))):
        ta, tb, tc, _, its = vh_steps(vh_problem(**kw), 100)
        print(f"LTI N~100 {label}: step ms p50/p99  (a) setup {ms(np.median(ta)):.2f}/{ms(np.percentile(ta, 99)):.2f}"
              f"  (b) cached {ms(np.median(tb)):.2f}/{ms(np.percentile(tb, 99)):.2f}"
              f"  (c) ours {ms(np.median(tc)):.2f}/{ms(np.percentile(tc, 99)):.2f}   ADMM iterations/step {its}")
        out[key] = {"vh_step_ms_p99_N100": round(ms(np.percentile(tc, 99)), 3),
                    "lti_ratio_vs_cached": round(float(np.median(tc) / np.median(tb)), 3),
                    "lti_ratio_vs_setup": round(float(np.median(tc) / np.median(ta)), 3),
                    "iterations_per_step": its, "cpu": cpu_summary()}
    # LTV: the boat turns at 0.1 rad/s; each sample's model sequence is re-linearized along it.
    heading = 0.01 * np.arange(STEPS + 202)
    seq = ltv_quadboat_models(prob.setup, heading)
    for Nc in (100,):
        prob_l = vh_problem()
        models = [(seq[0][k:k + 201], seq[1][k:k + 201]) for k in range(STEPS + 1)]
        ta, _, tc, dmax, its = vh_steps(prob_l, Nc, models)
        diffs.append(dmax)
        print(f"LTV N~{Nc}: step ms p50/p99  (a) setup {ms(np.median(ta)):.2f}/{ms(np.percentile(ta, 99)):.2f}"
              f"  (c) ours {ms(np.median(tc)):.2f}/{ms(np.percentile(tc, 99)):.2f}   ADMM iterations/step {its}")
        out["ltv_N100_iterations_per_step"] = its
        out["ltv_N100_cpu"] = cpu_summary()
        out["ltv_ratio_vs_setup"] = round(float(np.median(tc) / np.median(ta)), 3)
        out["ltv_N100_ms_p50"] = {"osqp_setup": round(ms(np.median(ta)), 3), "ours": round(ms(np.median(tc)), 3)}
    for (dx, dy), inner in [(p, i) for i in ("admm", "ipm") for p in ((-15.0, 6.0), (-40.0, 10.0))]:
        guess, tr, missed = closed_loop(dx, dy, inner=inner)
        dN = np.diff(tr[:, 0])
        key = f"closed_loop_dx{int(-dx)}" + ("" if inner == "admm" else "_ipm")
        out[key] = {"N_guess": guess, "N_first": int(tr[0, 0]), "samples": len(tr) + missed, "missed": missed,
                    "share_dN_minus1": round(float(np.mean(dN == -1)), 3),
                    "step_ms_median_first10": round(float(np.median(tr[:10, 1])), 2),
                    "step_ms_median_last10": round(float(np.median(tr[-10:, 1])), 2),
                    "first_sample_ms": round(float(tr[0, 1]), 2),  # cold start, budget t_first
                    "step_ms_max_after_first": round(float(tr[1:, 1].max()), 2)}
        print(f"closed loop ({inner}) from dx={dx}, dy={dy}: guess N={guess}, first N={int(tr[0, 0])}, {len(tr)} samples, "
              f"dN=-1 in {100 * np.mean(dN == -1):.0f}% of samples, step ms median first/last 10: "
              f"{np.median(tr[:10, 1]):.1f}/{np.median(tr[-10:, 1]):.1f}, samples without a plan in budget: {missed}")
    out["max_step_solution_diff_vs_osqp_eps1e-4"] = round(float(max(diffs)), 6)
    out["max_solution_diff_vs_osqp"] = accuracy(prob, (50, 100, 200))
    out["benchmark_s"] = round(time.perf_counter() - t0, 1)
    # timings are wall/CPU on a shared machine: the load they were taken at
    out["load_avg_1_5_15min"] = [round(v, 2) for v in os.getloadavg()]
    out["cpu_count"] = os.cpu_count()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
