"""VH-MPC closed loop on the quadcopter/boat horizontal model (thesis 6.5, 7.5):
the horizon behaviour of Figs 6.8/6.9/7.13, the landing time against the initial
guess of N (Fig 7.14) and the overshoot against a fixed-horizon MPC with a
quadratic penalty on the relative position (Fig 7.9); and the fixed-wing/UGV
VH-MPC (control.fixedwing.vhmpc) against the fixed-horizon controller of
control.fixedwing.controller on the nonlinear models.

Plant: the same linear reduced model the controllers use (control.quadboat.vhmpc,
dt = 0.1 s), so the numbers isolate the controller; a gust is a kick of the drone's
velocity. The outer search is budgeted by trial count (max_trials 8, as in the
tests), not wall time, so the horizons do not depend on the load of the machine;
the per-sample CPU times (time.process_time) are measured alongside.

Fixed-horizon baseline: control.mpc.horizontal.HorizontalMPC with the B.2 weights
(quadratic weight 5 on dx, dy, Riccati terminal cost, N = 50), i.e. the normal MPC
of Fig 7.9; VH-MPC: the same weights but dx, dy at 1e-3, the rendezvous as a
terminal set (|dp| <= 0.3 m, |dv| <= 0.3 m/s) and c = 200 per sample (5.3). The
thesis pairs c = 5 with the penalty 5, in its own cost units; in ours (P = 2Q,
B.2 weights) c = 5 makes the horizon cheap against J_N and the optimum a slow,
long approach (~16 s for 16 m, the horizon growing for the first 2 s), while
c = 200 gives the thesis' behaviour (horizon about the time to rendezvous,
shrinking by one per sample). Last line: one JSON object.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import replace

import numpy as np

from control.mpc.horizontal import HorizontalMPC
from control.quadboat.controller import QuadBoatSetup, quadboat_horizontal_config
from control.quadboat.vhmpc import quadboat_initial_horizon, quadboat_vh
from control.vhmpc.outer import VHConfig

C_HORIZON = 200.0   # cost per sample of horizon, in the units of our J_N (see below)
TOL = 0.3           # m and m/s: the rendezvous set of both controllers
GUST_AT = 20        # sample of the gust
GUST_DV = -2.5      # m/s, drone velocity kick along x (pushed back)
MAX_SAMPLES = 400


def vh(c=C_HORIZON, Q=None):
    return quadboat_vh(cfg=VHConfig(N_max=200, c=c, t_max=1e9, t_first=1e9, max_trials=8), Q=Q)


def start(prob, dx, dy):
    x = prob.xs.copy()
    x[0], x[1] = dx, dy
    return x


def rendezvous(x, v0):
    return abs(x[0]) <= TOL and abs(x[1]) <= TOL and abs(x[2] - x[8]) <= TOL and abs(x[3] - v0 * x[9]) <= TOL


def run_vh(prob, x, N_guess, gust_at=None):
    """Closed loop until the plan's horizon reaches N_min; returns per-sample (N, CPU s), the
    landing time (samples: the loop plus the rest of the last plan), the states and the first plan."""
    mpc, trace, X = prob.mpc, [], [x.copy()]
    first_plan = None
    for t in range(MAX_SAMPLES):
        if t == gust_at:
            x = x.copy()
            x[2] += GUST_DV
        c0 = time.process_time()
        r = mpc.step(x, N_guess=N_guess)
        cpu = time.process_time() - c0
        if not r.ok:
            raise RuntimeError(f"VH-MPC sample {t}: {r.status}")
        if first_plan is None:
            first_plan = r.X
        trace.append((r.N, cpu))
        if r.N <= mpc.cfg.N_min:
            for u in r.U:
                x = prob.A @ x + prob.B @ u
                X.append(x)
            return np.array(trace), t + r.N, np.array(X), first_plan
        x = prob.A @ x + prob.B @ r.u0
        X.append(x)
    raise RuntimeError(f"VH-MPC: no rendezvous in {MAX_SAMPLES} samples")


def run_fixed(setup, x, A, B, Q=None):
    """The fixed-horizon MPC with the position penalty until the rendezvous set is reached
    (and held for 1 s); returns the states, the landing time and the first plan."""
    cfg = quadboat_horizontal_config(setup)
    hz = HorizontalMPC(_model(setup), cfg if Q is None else replace(cfg, Q=Q))
    r_ref = np.array([0.0, 0.0, setup.v_ref, 0.0])
    X, first_plan, inside = [x.copy()], None, 0
    for t in range(MAX_SAMPLES):
        res = hz.solve(x, r_ref)
        if not res.ok:
            raise RuntimeError(f"fixed MPC sample {t}: {res.status} {res.message}")
        if first_plan is None:
            first_plan = res.x_pred
        x = A @ x + B @ res.command
        X.append(x)
        inside = inside + 1 if rendezvous(x, setup.v_ref) else 0
        if inside >= 10:
            return np.array(X), t + 1 - 9, first_plan
    raise RuntimeError("fixed MPC: no rendezvous")


def _model(setup):
    from control.mpc.linear_model import c2d_zoh
    from control.quadboat.model import quadboat_horizontal_continuous, quadboat_horizontal_reduced
    full = quadboat_horizontal_continuous(setup.quad, setup.boat, psi0=setup.psi0, v0=setup.v_ref)
    return quadboat_horizontal_reduced(c2d_zoh(full, setup.dt))


def overshoot(X, x0):
    """Largest excursion (m) of dx or dy past 0 to the side opposite its start."""
    out = 0.0
    for i in (0, 1):
        s = np.sign(x0[i])
        if s != 0:
            out = max(out, float(np.max(-s * X[:, i], initial=0.0)))
    return out


def slope(Ns):
    """Least-squares slope (samples of horizon per sample) of a horizon sequence."""
    k = np.arange(len(Ns))
    return float(np.polyfit(k, Ns, 1)[0]) if len(Ns) >= 3 else float("nan")


def spearman(a, b):
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    return float(np.corrcoef(ra, rb)[0, 1])


def horizon_section(out):
    prob = vh()
    x0 = start(prob, -15.0, 6.0)  # thesis 6.5: dx = 15 m, dy = 6 m
    guess = quadboat_initial_horizon(prob, x0)
    # undisturbed
    tr, t_land, _, _ = run_vh(prob, x0, guess)
    N, cpu = tr[:, 0], tr[:, 1]
    dN = np.diff(N)
    out["undisturbed"] = {"N_guess": guess, "N_first": int(N[0]), "landing_samples": int(t_land),
                          "horizon_slope": round(slope(N[1:]), 3), "share_dN_minus1": round(float(np.mean(dN == -1)), 3),
                          "cpu_ms_median_first10": round(1e3 * float(np.median(cpu[1:11])), 2),
                          "cpu_ms_median_last10": round(1e3 * float(np.median(cpu[-10:])), 2),
                          "spearman_N_vs_cpu": round(spearman(N[1:], cpu[1:]), 3)}
    print(f"undisturbed: N {int(N[0])} -> {int(N[-1])} in {len(N)} samples, slope {slope(N[1:]):.3f}/sample, "
          f"dN=-1 in {100 * np.mean(dN == -1):.0f}%, CPU ms median first/last 10 "
          f"{1e3 * np.median(cpu[1:11]):.2f}/{1e3 * np.median(cpu[-10:]):.2f}, "
          f"Spearman(N, CPU) {spearman(N[1:], cpu[1:]):.2f}")
    # gust
    prob = vh()
    tr, t_land_g, _, _ = run_vh(prob, x0, guess, gust_at=GUST_AT)
    N = tr[:, 0]
    before = N[1:GUST_AT]
    peak = GUST_AT + int(np.argmax(N[GUST_AT:GUST_AT + 10]))
    after = N[peak:]
    out["gust"] = {"gust_at_sample": GUST_AT, "gust_dv_mps": GUST_DV, "N_before_gust": int(N[GUST_AT - 1]),
                   "N_peak_after_gust": int(N[peak]), "regrowth_samples": int(N[peak] - N[GUST_AT - 1]),
                   "slope_before": round(slope(before), 3), "slope_after_peak": round(slope(after), 3),
                   "share_dN_minus1_after_peak": round(float(np.mean(np.diff(after) == -1)), 3),
                   "landing_samples": int(t_land_g), "landing_samples_undisturbed": int(t_land)}
    print(f"gust of {GUST_DV} m/s at sample {GUST_AT}: N {int(N[GUST_AT - 1])} -> {int(N[peak])} "
          f"(+{int(N[peak] - N[GUST_AT - 1])}), slope before {slope(before):.3f}, after the peak {slope(after):.3f}; "
          f"landing {t_land_g} samples (undisturbed {t_land})")


def guess_section(out):
    """Fig 7.14: landing time from fixed distances for initial guesses 0.5x..2x the estimate."""
    rows = {}
    for dx, dy in ((-15.0, 6.0), (-30.0, 10.0), (-45.0, 15.0)):
        prob = vh()
        est = quadboat_initial_horizon(prob, start(prob, dx, dy))
        times = {}
        for f in (0.5, 0.75, 1.0, 1.5, 2.0):
            g = int(np.clip(round(f * est), 2, 200))
            prob = vh()
            _, t_land, _, _ = run_vh(prob, start(prob, dx, dy), g)
            times[g] = int(t_land)
        v = np.array(list(times.values()))
        rows[f"d{int(np.hypot(dx, dy))}m"] = {"landing_samples_by_guess": {str(k): t for k, t in times.items()},
                                             "spread_samples": int(v.max() - v.min()), "estimate": est}
        print(f"distance {np.hypot(dx, dy):.0f} m: landing samples by initial N {times}, "
              f"spread {v.max() - v.min()} samples")
    out["initial_guess"] = rows
    out["initial_guess_max_spread_samples"] = max(r["spread_samples"] for r in rows.values())


def overshoot_section(out):
    """Fig 7.9: overshoot of dx, dy for the VH-MPC and the fixed-horizon MPC with the position
    penalty 5, with identical other weights; the relative-velocity weight (B.2: 5) is varied
    for both, as the damping it adds hides the position penalty's overshoot."""
    res = {}
    for wv in (5.0, 1.0, 0.2):
        Q = np.diag([5.0, 5.0, wv, wv, 0.01, 0.01, 0.0, 0.0, 15.0, 150.0])  # B.2 with vx, vy weight wv
        for dx, dy, dvx, dvy in ((-15.0, 6.0, 0.0, 0.0), (-15.0, 6.0, 4.0, 0.0), (-10.0, -8.0, 3.0, 3.0)):
            prob = vh(Q=Q)
            x0 = start(prob, dx, dy)
            x0[2] += dvx  # initial relative velocity (closing)
            x0[3] += dvy
            _, t_vh, Xv, plan_v = run_vh(prob, x0, quadboat_initial_horizon(prob, x0))
            Xf, t_f, plan_f = run_fixed(prob.setup, x0, prob.A, prob.B, Q)
            key = f"wv{wv:g}_dx{int(dx)}_dy{int(dy)}_dv{int(dvx)},{int(dvy)}"
            res[key] = {"vh_overshoot_m": round(overshoot(Xv, x0), 3),
                        "fixed_overshoot_m": round(overshoot(Xf, x0), 3),
                        "vh_plan_overshoot_m": round(overshoot(plan_v, x0), 3),
                        "fixed_plan_overshoot_m": round(overshoot(plan_f, x0), 3),
                        "vh_landing_samples": int(t_vh), "fixed_rendezvous_samples": int(t_f)}
            print(f"velocity weight {wv:g}, start dx={dx}, dy={dy}, dv=({dvx}, {dvy}): overshoot VH "
                  f"{overshoot(Xv, x0):.3f} m (first plan {overshoot(plan_v, x0):.3f}), fixed N=50 with position "
                  f"penalty {overshoot(Xf, x0):.3f} m (first plan {overshoot(plan_f, x0):.3f}); rendezvous after "
                  f"{t_vh} vs {t_f} samples")
    out["overshoot"] = res
    out["vh_overshoot_max_m"] = max(r["vh_overshoot_m"] for r in res.values())
    out["fixed_overshoot_max_m"] = max(r["fixed_overshoot_m"] for r in res.values())
    out["vh_minus_fixed_rendezvous_samples_median"] = float(np.median(
        [r["vh_landing_samples"] - r["fixed_rendezvous_samples"] for r in res.values()]))


def horizon_weight_section(out):
    """Thesis Fig 7.9 as the first experiment of issue 23: the VH-MPC with the B.2 weights, dx, dy
    at the token weight and the horizon weight c, against the fixed-horizon MPC with the position
    penalty 5, from the same starts. A relative speed v costs w_v v^2 per sample (w_v = 5), so the
    optimal plan approaches at about sqrt(c / w_v) (control.quadboat.vhmpc.horizon_weight):
    c = 5 (the thesis' value; 10 in our J_N, which lacks its factor 1/2) is a 1-1.4 m/s approach."""
    from control.quadboat.vhmpc import quadboat_horizon_weight
    rows = {}
    c_ours = quadboat_horizon_weight()
    for dx, dy in ((-15.0, 6.0), (-10.0, -8.0), (0.0, 25.0)):
        prob = vh()
        x0 = start(prob, dx, dy)
        _, t_f, _ = run_fixed(prob.setup, x0, prob.A, prob.B)
        d = float(np.hypot(dx, dy))
        row = {"fixed_rendezvous_samples": int(t_f)}
        for c in sorted({5.0, 10.0, 50.0, 180.0, c_ours, 1000.0}):  # 180: the c of the README's table
            p = vh(c=c)
            tr, t_vh, Xv, _ = run_vh(p, x0, quadboat_initial_horizon(p, x0))
            row[f"c{c:g}"] = {"rendezvous_samples": int(t_vh), "N_first": int(tr[0, 0]), "N_max": int(tr[:, 0].max()),
                              "mean_approach_mps": round(d / (t_vh * prob.setup.dt), 2),
                              "cruise_mps_sqrt_c_over_wv": round(float(np.sqrt(c / 5.0)), 2),
                              "overshoot_m": round(overshoot(Xv, x0), 3)}
        rows[f"dx{int(dx)}_dy{int(dy)}"] = row
        print(f"start ({dx}, {dy}) m: fixed MPC rendezvous {t_f} samples; VH " + ", ".join(
            f"c={k[1:]}: {v['rendezvous_samples']} (N {v['N_first']}->{v['N_max']}, {v['mean_approach_mps']} m/s)"
            for k, v in row.items() if k.startswith("c")))
    out["horizon_weight"] = rows
    out["c_quadboat"] = round(c_ours, 1)


def fixedwing_section(out):
    """Fixed-wing on the UGV (nonlinear models of control.fixedwing.controller): VH-MPC against the
    fixed-horizon controller of 4.3 from the same starts; horizons, touchdown time and error."""
    from control.fixedwing.controller import (FixedWingLandingController, FixedWingSetup,
                                              simulate_fixedwing_landing)
    from control.fixedwing.vhmpc import FixedWingVHConfig, FixedWingVHController
    res = {}
    for dx0 in (-40.0, -80.0, -120.0):
        uav = np.array([dx0, 3.0, 10.0, 20.0, 0, 0, 0, 0])
        ugv = np.array([0.0, 0.0, 20.0, 0, 0])
        cfg = FixedWingVHConfig(horizontal=VHConfig(N_max=100, c=50.0, t_max=1e9, t_first=1e9, max_trials=8),
                                vertical=VHConfig(N_max=120, c=10.0, t_max=1e9, t_first=1e9, max_trials=8))
        vh_ctrl = FixedWingVHController(FixedWingSetup(), cfg)
        steps, step = [], vh_ctrl.step
        vh_ctrl.step = lambda *a, **k: steps.append(step(*a, **k)) or steps[-1]
        lv = simulate_fixedwing_landing(vh_ctrl, uav, ugv, 60.0)
        lf = simulate_fixedwing_landing(FixedWingLandingController(FixedWingSetup()), uav, ugv, 60.0)
        live = [x for x in steps if x.horizontal is not None and x.vertical is not None]
        Nh = np.array([x.horizontal.extra["N"] for x in live], float)
        Nv = np.array([x.vertical.extra["N"] for x in live], float)
        j = np.array([x.vertical.extra.get("relinearized_from", 0) for x in live])
        k = int(np.argmax(Nh <= 2)) if np.any(Nh <= 2) else len(Nh)
        err = lambda lg: round(float(np.hypot(lg.dx[-1], lg.dy[-1])), 3)
        res[f"dx{int(dx0)}"] = {
            "vh_touchdown_s": None if lv.touchdown_time is None else round(lv.touchdown_time, 2),
            "fixed_touchdown_s": None if lf.touchdown_time is None else round(lf.touchdown_time, 2),
            "vh_touchdown_error_m": err(lv), "fixed_touchdown_error_m": err(lf),
            "vh_touchdown_w_mps": None if lv.touchdown_w is None else round(lv.touchdown_w, 3),
            "fixed_touchdown_w_mps": None if lf.touchdown_w is None else round(lf.touchdown_w, 3),
            "horizontal_N_first": int(Nh[0]), "vertical_N_first": int(Nv[0]),
            "horizontal_slope": round(slope(Nh[1:k + 1]), 3),
            "vertical_share_dN_minus1": round(float(np.mean(np.diff(Nv[: k + 1]) == -1)), 3),
            "vertical_relinearized_from_stage_median": float(np.median(j)),
            "vertical_samples_relinearized_from_stage0": round(float(np.mean(j == 0)), 3)}
        print(f"fixed-wing dx0={dx0}: touchdown VH {lv.touchdown_time:.1f} s (error {err(lv)} m), fixed N=50 "
              f"{lf.touchdown_time:.1f} s (error {err(lf)} m); horizons {int(Nh[0])}/{int(Nv[0])} at the start, "
              f"horizontal slope {slope(Nh[1:k + 1]):.3f}; vertical re-linearized from stage 0 in "
              f"{100 * np.mean(j == 0):.0f}% of samples")
    out["fixedwing"] = res


def main():
    t0 = time.perf_counter()
    out = {"c_per_sample": C_HORIZON, "dt_s": QuadBoatSetup().dt}
    horizon_weight_section(out)
    horizon_section(out)
    guess_section(out)
    overshoot_section(out)
    fixedwing_section(out)
    out["benchmark_s"] = round(time.perf_counter() - t0, 1)
    # timings are wall/CPU on a shared machine: the load they were taken at
    out["load_avg_1_5_15min"] = [round(v, 2) for v in os.getloadavg()]
    out["cpu_count"] = os.cpu_count()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
