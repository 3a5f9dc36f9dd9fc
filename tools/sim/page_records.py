"""The simulator's side of the landing-page seam: a RunResult (quad-boat or fixed-wing) as the
page's records (tools.landing_report.trace: LandingTrace, RunOutcome), and the command that
repeats a Monte Carlo run alone."""
from __future__ import annotations

import shlex

import numpy as np

from tools.landing_report.trace import WARMUP_MODE, LandingTrace, RunOutcome, TraceEvent, Touchdown
from tools.sim.montecarlo import run_seed

SEED_STRIDE = run_seed(1, 0)  # run k of base seed S has seed S * SEED_STRIDE + k


def run_index(seed: int, base_seed: int | None) -> int | None:
    """k of the run with this seed in the Monte Carlo of base_seed (None: not one of its runs)."""
    if base_seed is None or seed is None:
        return None
    k = int(seed) - run_seed(base_seed, 0)
    return k if 0 <= k < SEED_STRIDE else None


def repeat_command(scenario: str, controller: str, base_seed: int, k: int, gnss: str = "model",
                   plant: str | None = None) -> str:
    """`coopland sim` command line that runs run k of that Monte Carlo alone (the same seed
    run_seed(base_seed, k), so the same outcome) and writes its single-run page."""
    cmd = ["coopland", "sim", "--scenario", scenario, "--controller", controller, "--seed", str(base_seed),
           "--run", str(k)]
    if gnss != "model":
        cmd += ["--gnss", gnss]
    if plant:
        cmd += ["--plant", plant]
    cmd += ["-o", f"run-{controller}-{k}"]
    return shlex.join(cmd)


def _warmup_s(r) -> float:
    from tools.sim.fixedwing.engine import WARMUP_S as FW_WARMUP, FwRunResult
    from tools.sim.engine import WARMUP_S
    return FW_WARMUP if isinstance(r, FwRunResult) else WARMUP_S


def _t0(r) -> float:
    """Offset (s) from the engine's trace times to the landing start: the quad-boat engine
    records simulation time (landing start = its warm-up), the fixed-wing one time since the start."""
    from tools.sim.fixedwing.engine import FwRunResult
    return 0.0 if isinstance(r, FwRunResult) else _warmup_s(r)


def _hold(t_from: np.ndarray, v: np.ndarray, t_to: np.ndarray, exact: bool, fill):
    """v sampled at t_from, at the times t_to: the last value at or before (zero-order hold; exact:
    only where the times coincide); fill before the first sample (or where none coincides)."""
    v = np.asarray(v)
    text = v.dtype.kind in "US"
    out = np.full((t_to.size,) + v.shape[1:], fill, dtype=object if text else float)  # object: no truncated fill
    if t_from.size:
        i = np.searchsorted(t_from, t_to + 1e-6, side="right") - 1
        ok = i >= 0
        if exact:
            ok &= np.abs(t_from[np.clip(i, 0, None)] - t_to) < 1e-6
        out[ok] = v[i[ok]]
    return out.astype(str) if text else out


def trace_of(r, label: str = "", repeat: str = "") -> LandingTrace | None:
    """The LandingTrace of a recorded run (None when its trace was not kept). Truth positions;
    controller-rate values (mode, horizon, estimate, commands) held between controller samples,
    solver times only at them; a last sample at the touchdown itself."""
    tr = r.trace or {}
    if "dx" not in tr or len(tr["dx"]) == 0:
        return None
    t0 = _t0(r)
    tc = np.asarray(tr["t"], float) - t0
    if "track_t" in tr and len(tr["track_t"]):
        t = np.asarray(tr["track_t"], float) - t0
        drone, plat = np.asarray(tr["drone_enu"], float), np.asarray(tr["platform_enu"], float)
        course, rel_vz = np.asarray(tr["platform_course"], float), np.asarray(tr["rel_vz"], float)
    else:  # a run recorded before the world track existed: relative values only
        t = tc
        drone = plat = np.full((t.size, 3), np.nan)
        course = rel_vz = np.full(t.size, np.nan)
    if t.size and tc.size and t[-1] < tc[-1] - 1e-6:  # keep every controller sample
        t = np.concatenate([t, tc[tc > t[-1] + 1e-6]])
        pad = t.size - drone.shape[0]
        drone, plat = (np.vstack([a, np.full((pad, 3), np.nan)]) for a in (drone, plat))
        course, rel_vz = (np.concatenate([a, np.full(pad, np.nan)]) for a in (course, rel_vz))
    def col(key, exact=False):  # a key this trace lacks (an older or foreign record): NaN throughout
        v = np.asarray(tr[key], float) if key in tr and len(tr[key]) == tc.size else np.full(tc.size, np.nan)
        return _hold(tc, v, t, exact, np.nan)

    def text(key, fill):
        v = np.asarray(tr[key]).astype(str) if key in tr and len(tr[key]) == tc.size else np.full(tc.size, fill)
        return _hold(tc, v.astype(str), t, False, fill)

    mode = text("mode", WARMUP_MODE)
    rel = drone - plat
    ctrl_rel = np.column_stack([col(k) for k in ("dx", "dy", "h_rel")])
    no_track = ~np.isfinite(rel).all(axis=1)
    rel[no_track] = ctrl_rel[no_track]
    est = np.column_stack([col(k) for k in ("est_dx", "est_dy")])
    sigma, horizon, solver = col("rel_sigma"), col("horizon"), col("solver_ms", exact=True)
    gnss = text("gnss", "")
    cmd, names = None, ()
    for key, nm in (("cmd_drone", ("roll cmd (rad)", "pitch cmd (rad)", "yaw rate cmd (rad/s)", "vz cmd (m/s)")),
                    ("cmd_uav", ("accel cmd (m/s^2)", "flight-path cmd (rad)", "course cmd (rad)"))):
        c = np.asarray(tr.get(key, []), float)
        if c.ndim == 2 and c.shape[0] == tc.size and c.shape[1] == len(nm):
            cmd, names = _hold(tc, c, t, False, np.nan), nm
    events = [TraceEvent(float(et) - t0, str(k), str(m), str(x)) for et, k, m, x in
              zip(tr.get("event_t", []), tr.get("event_kind", []), tr.get("event_mode", []), tr.get("event_text", []))]
    td = None
    tdd, tdp = np.asarray(tr.get("td_drone_enu", []), float), np.asarray(tr.get("td_platform_enu", []), float)
    if tdd.size == 3 and tdp.size == 3:
        t_td = float(r.touchdown_t) if r.touchdown_t is not None else float(r.sim_time) - t0
        vz = float(r.touchdown_vz) if r.touchdown_vz is not None else float(rel_vz[-1])
        err = float(r.touchdown_err) if r.touchdown_err is not None else float(np.hypot(*(tdd - tdp)[:2]))
        td = Touchdown(t_td, tdd, tdp, vz, err, bool(r.landed))
        if t_td > t[-1] + 1e-6:  # the contact between two samples: end the track on it
            t = np.append(t, t_td)
            drone, plat, rel = (np.vstack([a, b[None]]) for a, b in ((drone, tdd), (plat, tdp), (rel, tdd - tdp)))
            course, rel_vz = np.append(course, course[-1]), np.append(rel_vz, vz)
            mode = np.append(mode, "touchdown")
            est, sigma, horizon = np.vstack([est, est[-1:]]), np.append(sigma, sigma[-1]), np.append(horizon, np.nan)
            solver, gnss = np.append(solver, np.nan), np.append(gnss, gnss[-1])
            cmd = None if cmd is None else np.vstack([cmd, cmd[-1:]])
    return LandingTrace(t=t, drone_enu=drone, platform_enu=plat, rel=rel, platform_course=course, rel_vz=rel_vz,
                        est_rel=est, rel_sigma=sigma, mode=mode, horizon=horizon, solver_ms=solver, command=cmd,
                        command_names=names, gnss=gnss, events=events, touchdown=td, label=label, truth=True,
                        repeat=repeat).checked()


def outcome_of(r, k: int | None = None, repeat: str = "") -> RunOutcome:
    """The RunOutcome of a run (k: its index in the Monte Carlo, None for a single landing)."""
    def f(x):
        return None if x is None or not np.isfinite(x) else float(x)
    return RunOutcome(k=k, seed=r.seed, start=(r.start.dx, r.start.dy, r.start.h), landed=bool(r.landed),
                      attempts=int(r.attempts), aborts=int(r.aborts), touchdown_t=f(r.touchdown_t),
                      touchdown_vz=f(r.touchdown_vz), touchdown_err=f(r.touchdown_err),
                      min_margin_m=f(r.min_margin), violation_m=f(r.violation),
                      crashed=bool(getattr(r, "crashed", False)), abort_reasons=tuple(r.abort_reasons), repeat=repeat)
