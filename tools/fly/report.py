"""A flight log (tools.fly.flightlog) judged like a simulated landing: the simulator's report
figures (tools.sim.report: height over distance with the danger zone, relative position over
time, controller step time) drawn from the logged estimate, and summary.json with the outcome,
timing, refusals and the vehicle's drag as this flight shows it.

A real flight has no truth: the traces are the cooperative EKF's estimate (and the summary says
so). The drag fit regresses the measured horizontal acceleration on the attitude and velocity of
the vehicle's own telemetry (a = g tan(angle) - k_d v, body axes, controller samples outside
the touchdown), to check the model's k_d (``coopland fly --model/--drag``).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from tools.fly.flightlog import read_flight_log

G = 9.81


def drag_fit(steps: list[dict]) -> dict | None:
    """{'forward', 'left'} k_d (1/s) fitted over consecutive controller samples, or None."""
    rows = [r for r in steps if r.get("mode") not in ("touchdown", None) and r["inputs"].get("vehicle_pos")
            and r["inputs"].get("vehicle_att")]
    if len(rows) < 20:
        return None
    t = np.array([r["t"] for r in rows])
    v_en = np.array([[r["inputs"]["vehicle_pos"][4], r["inputs"]["vehicle_pos"][3]] for r in rows])
    att = np.array([r["inputs"]["vehicle_att"] for r in rows], float)
    yaw = math.pi / 2 - att[:, 2]
    fwd = v_en[:, 0] * np.cos(yaw) + v_en[:, 1] * np.sin(yaw)
    left = -v_en[:, 0] * np.sin(yaw) + v_en[:, 1] * np.cos(yaw)
    dt = np.diff(t)
    ok = (dt > 0.05) & (dt < 0.15)
    out = {}
    # FRD pitch < 0 (nose down) accelerates forward; FRD roll > 0 accelerates right (-left)
    for name, v, ang in (("forward", fwd, -att[:, 1]), ("left", left, -att[:, 0])):
        a = np.diff(v)[ok] / dt[ok]
        vm, am = (0.5 * (v[1:] + v[:-1]))[ok], (0.5 * (ang[1:] + ang[:-1]))[ok]
        if np.sum(vm * vm) < 1.0:
            continue  # flown too slowly for the drag to show
        out[name] = float(np.sum(vm * (G * np.tan(am) - a)) / np.sum(vm * vm))
    return out or None


def _trace(steps: list[dict]) -> dict:
    rel = np.array([r["est"]["rel"] for r in steps], float)
    plan_ms = [r["plan"]["solve_ms"] if r.get("plan") and r["plan"].get("solve_ms") is not None else np.nan
               for r in steps]
    horizon = [r["plan"]["N"] if r.get("plan") and r["plan"].get("N") is not None else np.nan for r in steps]
    return {"t": np.array([r["t"] for r in steps]), "dx": rel[:, 0], "dy": rel[:, 1],
            "h_rel": np.array([r["h"] for r in steps], float), "mode": np.array([r["mode"] for r in steps]),
            "horizon": np.array(horizon, float), "solver_ms": np.array(plan_ms, float),
            "rel_sigma": np.array([r["est"]["sigma"] for r in steps], float)}


def flight_report(path: str | Path, out_dir: str | Path) -> dict:
    """summary.json and index.html of one flight log in out_dir; returns the summary."""
    from tools.sim.engine import RunResult, Start
    from tools.sim.report import write_report

    meta, steps, events, end, problems = read_flight_log(path)
    if not steps:
        raise ValueError(f"{path}: the flight log has no controller samples")
    out_dir = Path(out_dir)
    tr = _trace(steps)
    wall = np.array([r["wall_ms"] for r in steps], float)
    cut = next((r for r in steps if r["mode"] == "touchdown"), None)
    t0 = steps[0]["t"]
    start = Start(float(tr["dx"][0]), float(tr["dy"][0]), float(tr["h_rel"][0]),
                  float(np.hypot(*steps[0]["est"]["drone_vel"][:2])))
    summary = {
        "log": str(path), "controller": meta.get("controller"), "autopilot": meta.get("autopilot"),
        "platform": meta.get("platform"), "clock": meta.get("clock"), "traces": "estimate (no truth in a flight)",
        "result": None if end is None else end.get("result"), "reason": None if end is None else end.get("reason"),
        "attempts": None if end is None else end.get("attempts"), "aborts": None if end is None else end.get("aborts"),
        "abort_reasons": None if end is None else end.get("abort_reasons"),
        "time_to_cut_s": None if cut is None else cut["t"] - t0,
        "cut_radius_m": None if cut is None else float(np.hypot(*cut["est"]["rel"][:2])),
        "cut_vz_mps": None if cut is None else cut["vz"],
        "steps": len(steps), "overruns": int(sum(bool(r["overrun"]) for r in steps)),
        "missed_ticks": None if end is None else end.get("missed_ticks"),
        "step_ms_p50": float(np.percentile(wall, 50)), "step_ms_p99": float(np.percentile(wall, 99)),
        "step_ms_max": float(wall.max()),
        "stalls": sum(1 for e in events if e.get("what") == "stall"),
        "rel_sigma_max_m": float(np.nanmax(tr["rel_sigma"])),
        "model_drag_per_s": (meta.get("model") or {}).get("kd_x"), "drag_fit_per_s": drag_fit(steps),
        "counts": None if end is None else end.get("counts"), "log_problems": problems,
        "events": [f"{e['t'] - t0:7.2f} {e['what']}" + (f": {e['reason']}" if e.get("reason") else "")
                   for e in events if e.get("what") != "stall"],
    }
    res = RunResult(seed=0, start=start, controller=str(meta.get("controller")), gnss_mode="mavlink",
                    landed=summary["result"] == "landed", attempts=summary["attempts"] or 1,
                    aborts=summary["aborts"] or 0, abort_reasons=summary["abort_reasons"] or [],
                    touchdown_t=summary["time_to_cut_s"], touchdown_vz=summary["cut_vz_mps"],
                    touchdown_err=summary["cut_radius_m"], min_margin=math.nan, violation=math.nan,
                    sim_time=steps[-1]["t"] - t0, wall_time=math.nan, contact_before_cutoff=False, trace=tr)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    write_report(out_dir, f"flight {Path(path).name}", {summary["controller"]: [res]},
                 {summary["controller"]: {k: v for k, v in summary.items() if k not in ("events", "counts")}},
                 notes=["Traces are coopland's own estimate; a flight has no truth."] + summary["events"])
    return summary
