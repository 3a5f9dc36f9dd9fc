"""A flight log (tools.fly.flightlog) judged like a simulated landing: the landing page
(tools.landing_report: summary table, aborts, replay, supervisor events, world map, relative
track, side view over the danger zone, time series, controller step times) filled from the log
by tools.fly.page_records, and summary.json with the outcome, timing, refusals and the
vehicle's drag as this flight shows it.

A real flight has no truth: positions are the autopilots' own reports, the touchdown and the
danger-zone margin the cooperative EKF's estimate (and the page says so). Times are seconds since
the supervisor was engaged (the runtime logs nothing before it: no warm-up). The drag fit
regresses the measured horizontal acceleration on the attitude and velocity of the vehicle's own
telemetry (a = g tan(angle) - k_d v, body axes, controller samples outside the touchdown), to
check the model's k_d (``coopland fly --model/--drag``).
"""
from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import numpy as np

from tools.fly.flightlog import read_flight_log
from tools.fly.page_records import (engaged_time, flight_frame, flight_outcome, flight_trace, touchdown_step,
                                    truth_touchdown)

G = 9.81


def drag_fit(steps: list[dict]) -> dict | None:
    """{'forward', 'left'} k_d (1/s) fitted over consecutive controller samples, or None."""
    rows = [r for r in steps if r.get("mode") not in ("touchdown", None) and (r.get("inputs") or {}).get("vehicle_pos")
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


def _margins(steps: list[dict]) -> tuple[float | None, float | None]:
    """(least height above the danger zone's bound, deepest entry into it: <= 0 never entered)
    in m, from the estimate (est.rel, h) of the samples before the touchdown; None without
    such samples (the entry: without a sample where the zone bounds the height)."""
    from tools.sim.controllers import EVAL_ZONE
    rows = [r for r in steps
            if r.get("mode") != "touchdown" and (r.get("est") or {}).get("rel") and r.get("h") is not None]
    if not rows:
        return None, None
    rel = np.array([r["est"]["rel"][:2] for r in rows], float)
    h = np.array([r["h"] for r in rows], float)
    fb = EVAL_ZONE.h_min(rel[:, 0], rel[:, 1])
    inside = fb > 0  # a bound above the deck: the zone proper (below it is the touchdown itself)
    return float(np.nanmin(h - fb)), float(np.nanmax((fb - h)[inside])) if inside.any() else None


def flight_summary(path, meta: dict, steps: list[dict], events: list[dict], end: dict | None,
                   problems: list[str], trace) -> dict:
    """summary.json of a flight: the end record's outcome and counters, the touchdown and the
    danger-zone margin from the estimate, step timing, refusals, the drag fit; with the keys of
    tools.sim.montecarlo.summarize that apply to one flight (runs, landed, touchdown_*_ok, ...)."""
    from tools.sim.montecarlo import TOUCHDOWN_ERR_MAX, TOUCHDOWN_VZ_MIN
    e = end or {}
    t0 = engaged_time(steps, events)
    wall = np.array([np.nan if r.get("wall_ms") is None else r["wall_ms"] for r in steps], float)
    cut = next((r for r in steps if r.get("mode") == "touchdown"), None)
    counts = e.get("counts") or {}
    landed = e.get("result") == "landed"
    td, at = trace.touchdown, touchdown_step(steps, events)
    vz = None if td is None or not math.isfinite(td.rel_vz) else td.rel_vz
    err = None if td is None else td.err_m
    margin, violation = _margins(steps)
    truth = None if at is None else truth_touchdown(flight_frame(meta), steps, at[0])
    attempts = e.get("attempts")
    gnss = Counter(str((r.get("inputs") or {}).get("gps") or "unknown") for r in steps)
    return {
        "log": str(path), "controller": meta.get("controller"), "autopilot": meta.get("autopilot"),
        "vehicle_sysid": meta.get("vehicle_sysid"), "platform": meta.get("platform"), "clock": meta.get("clock"),
        "traces": "estimate (no truth in a flight): positions as the autopilots report them, touchdown and "
                  "margins from the cooperative EKF",
        "t_engaged": t0, "result": e.get("result"), "reason": e.get("reason"),
        "runs": 1, "landed": int(landed), "failures": int(not landed),
        "first_attempt_rate": None if end is None else float(landed and attempts == 1),
        "attempts": attempts, "aborts": e.get("aborts"), "retries": None if attempts is None else attempts - 1,
        "abort_reasons": e.get("abort_reasons"),
        "touchdown_source": None if at is None else at[1], "touchdown_t_s": None if td is None else td.t,
        "touchdown_vz_min_mps": vz if landed else None, "touchdown_err_max_m": err if landed else None,
        "touchdown_vz_ok": None if not landed or vz is None else int(vz >= TOUCHDOWN_VZ_MIN),
        "touchdown_err_ok": None if not landed or err is None else int(err <= TOUCHDOWN_ERR_MAX),
        "touchdown_truth": truth,
        "time_to_land_s": e.get("time_to_land_s"),
        "time_to_cut_s": None if cut is None else cut["t"] - t0,
        "cut_radius_m": None if cut is None else float(np.hypot(*trace.est_rel[steps.index(cut)])),
        "cut_vz_mps": None if cut is None else cut.get("vz"),
        "min_safety_margin_m": margin, "max_violation_m": violation,
        "steps": len(steps), "overruns": int(sum(bool(r.get("overrun")) for r in steps)),
        "missed_ticks": e.get("missed_ticks"),
        "step_ms_p50": _pct(wall, 50), "step_ms_p99": _pct(wall, 99), "step_ms_max": _pct(wall, 100),
        "solver_ms_p50": _pct(wall, 50), "solver_ms_p99": _pct(wall, 99),
        "stalls": sum(1 for x in events if x.get("what") == "stall"),
        "refused_messages": sum((counts.get("telemetry_refused") or {}).values()) if end else None,
        "ekf_rejected": sum((counts.get("ekf_rejected") or {}).values()) if end else None,
        "estimate_not_finite": (counts.get("runtime") or {}).get("estimate_not_finite", 0) if end else None,
        "rel_sigma_max_m": float(np.nanmax(trace.rel_sigma)) if np.isfinite(trace.rel_sigma).any() else None,
        "gnss_epochs": dict(gnss),
        "model_drag_per_s": (meta.get("model") or {}).get("kd_x"), "drag_fit_per_s": drag_fit(steps),
        "counts": e.get("counts"), "log_problems": problems,
        "events": [f"{x['t'] - t0:7.2f} {x.get('what')}" + (f": {x['reason']}" if x.get("reason") else "")
                   for x in events if x.get("what") != "stall"],
    }


def _pct(v: np.ndarray, q: float) -> float | None:
    """The q-th percentile of v's finite values (None: none)."""
    v = v[np.isfinite(v)]
    return float(np.percentile(v, q)) if v.size else None


def _timed(records: list[dict], what: str, path, problems: list[str], ordered: bool) -> list[dict]:
    """The records with a finite time ``t`` (and, ordered, not before the previous one); each
    dropped one named in problems."""
    out, last = [], -math.inf
    for i, r in enumerate(records, 1):
        t = r.get("t")
        ok = isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t)
        if ok and (not ordered or t >= last):
            out.append(r)
            last = t
        else:
            problems.append(f"{path}: {what} {i} skipped: " + ("its time goes back" if ok else f"no time (t = {t!r})"))
    return out


def flight_scene(path, meta: dict):
    """The page's Scene of a quadcopter flight: the simulator's danger zone and touchdown
    requirements, no warm-up, titled by the vehicle, autopilot, platform and log file."""
    from dataclasses import replace

    from tools.sim.report import quad_scene
    who = f"{meta.get('autopilot') or 'autopilot'}" + (f" (sysid {meta['vehicle_sysid']})"
                                                        if meta.get("vehicle_sysid") is not None else "")
    title = (f"Landing flight: coopland fly, {who} onto {meta.get('platform') or 'the platform'}, "
             f"controller {meta.get('controller')} ({Path(path).name})")
    note = ("A real flight has no truth. Positions are what the autopilots report (the drone's and the "
            "platform's GLOBAL_POSITION_INT); the dashed relative position is the cooperative EKF's estimate "
            "the controller flew on; the touchdown error and speed and the danger-zone margin are that "
            "EKF estimate too. Times count from the supervisor being engaged.")
    return replace(quad_scene(Path(path).name, title=title), flight=True, warmup_s=0.0, warmup_note="",
                   notes=(note,))


def flight_report(path: str | Path, out_dir: str | Path) -> dict:
    """summary.json and index.html of one flight log in out_dir; returns the summary."""
    from tools.landing_report.page import write_landing_page
    from tools.landing_report.trace import LandingSection

    meta, steps, events, end, problems = read_flight_log(path)
    steps = _timed(steps, "controller sample", path, problems, ordered=True)
    events = _timed(events, "event", path, problems, ordered=False)
    if len(steps) < 2:
        raise ValueError(f"{path}: the flight log has {len(steps)} usable controller sample(s); a report needs 2")
    out_dir = Path(out_dir)
    try:
        trace = flight_trace(meta, steps, events, end, f"flight {Path(path).name}")
        summary = flight_summary(path, meta, steps, events, end, problems, trace)
    except (KeyError, TypeError, ValueError, IndexError) as exc:  # a field of the wrong kind
        raise ValueError(f"{path}: a record has a malformed field ({type(exc).__name__}: {exc})") from None
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    notes = [f"Flight log problem: {p}" for p in problems[:20]]
    if end is None:
        notes.append("The log has no end record (the flight was cut short): outcome and counters unknown.")
    sec = LandingSection(f"{summary['controller']} flight", summary, [flight_outcome(trace, summary)], [trace], notes)
    write_landing_page(out_dir / "index.html", flight_scene(path, meta), [sec],
                       generator=f"coopland report {Path(path).name}")
    return summary
