"""The flight's side of the landing-page seam (tools.landing_report.trace): a `coopland fly`
flight log (tools.fly.flightlog: meta, step, event and end records) as one LandingTrace and one
RunOutcome.

Times: seconds since the supervisor was engaged (the ``engaged`` event; the runtime logs no
samples before it, so a flight has no warm-up). Positions: the autopilots' own reports (the
step's ``inputs.vehicle_pos`` and ``inputs.platform_pos``, lat/lon/alt) in the ENU frame about
the meta record's origin, heights above the deck (drone minus platform altitude minus the
drone's reported height standing on the deck); ``est_rel`` is the cooperative EKF's estimate the
controller flew on. A real flight has no truth (``truth`` False), and the touchdown is judged on
the estimate: where the drone was over the deck and how fast it sank, by the EKF.
"""
from __future__ import annotations

import numpy as np

from tools.fly.frames import LocalFrame
from tools.landing_report.trace import LandingTrace, RunOutcome, TraceEvent, Touchdown

COMMAND_NAMES = ("roll cmd (rad)", "pitch cmd (rad)", "yaw rate cmd (rad/s)", "vz cmd (m/s)")
SINK_WINDOW_S = 1.0  # the touchdown speed: the fastest estimated sink over this long before contact
CONTACT_H_M = 0.02   # estimated height above the deck (m) taken as contact after the motor cut-off
ON_GROUND = 1        # MAV_LANDED_STATE_ON_GROUND


def flight_frame(meta: dict) -> LocalFrame | None:
    """The flight's local ENU frame (the meta record's frame_origin: lat, lon deg, alt m)."""
    origin = meta.get("frame_origin")
    return LocalFrame(*origin) if origin and len(origin) == 3 and None not in origin else None


def engaged_time(steps: list[dict], events: list[dict]) -> float:
    """Runtime s of the landing start: the ``engaged`` event, else (a log cut before it) the
    first controller sample."""
    return next((float(e["t"]) for e in events if e.get("what") == "engaged"), float(steps[0]["t"]))


def _positions(frame: LocalFrame | None, steps: list[dict], key: str, age_key: str | None = None) -> np.ndarray:
    """(n, 3) ENU m of the steps' inputs[key] (lat, lon, alt, vn, ve, vd), carried forward by its
    velocity over inputs[age_key] (s) when given, so that the platform is drawn at the sample's
    time and not at its last report's (a ship reports at a few Hz; the log's vehicle_age is that
    of any vehicle message, not of its position); NaN where missing."""
    llh, vel = np.full((len(steps), 3), np.nan), np.zeros((len(steps), 3))
    for i, r in enumerate(steps):
        inp = r.get("inputs") or {}
        p, age = inp.get(key), inp.get(age_key)
        if p and all(v is not None for v in p[:3]):
            llh[i] = p[:3]
            if age_key and len(p) >= 6 and None not in p[3:6] and age is not None and 0.0 <= age < 1.0:
                vel[i] = np.array([p[4], p[3], -p[5]]) * age
    if frame is None:
        return llh * np.nan
    return frame.enu_many(llh) + vel


def _event(e: dict, t0: float, mode_at) -> TraceEvent:
    """A flight-log event as the page's: ``supervisor KIND: MODE`` lines are the supervisor's own
    (an abort is the mode "abort"); the runtime's keep their name, with the mode they happened in."""
    what, t = str(e.get("what", "")), float(e["t"]) - t0
    if what.startswith("supervisor ") and ": " in what:
        kind, mode = what[len("supervisor "):].split(": ", 1)
        return TraceEvent(t, kind, mode, str(e.get("reason") or ""))
    return TraceEvent(t, what, mode_at(t), str(e.get("reason") or ""))


def touchdown_step(steps: list[dict], events: list[dict]) -> tuple[int, str] | None:
    """(index of the step, how it was told) of the touchdown, from the estimate: the first sample
    from the supervisor's motor cut-off on whose estimated height above the deck is at most
    CONTACT_H_M (the autopilot's land detector reports ON_GROUND seconds later: 2 s on SITL),
    else the autopilot's ON_GROUND (``contact`` event, or a sample's landed_state), else the
    cut-off itself; None when the drone never got there."""
    cut = next((i for i, r in enumerate(steps) if r.get("mode") == "touchdown"), None)
    contact = next((e for e in events if e.get("what") == "contact"), None)
    if cut is not None:
        k = next((i for i in range(cut, len(steps)) if steps[i].get("h") is not None
                  and steps[i]["h"] <= CONTACT_H_M), None)
        if k is not None:
            return k, f"estimated height above the deck {CONTACT_H_M:g} m or less after the motor cut-off"
    if contact is not None:
        ts = np.array([r["t"] for r in steps], float)
        return min(int(np.searchsorted(ts, float(contact["t"]) - 1e-6)), len(ts) - 1), "autopilot ON_GROUND"
    if cut is not None:
        k = next((i for i in range(cut, len(steps)) if steps[i].get("landed_state") == ON_GROUND), None)
        return (k, "autopilot ON_GROUND") if k is not None else (cut, "motor cut-off (no contact seen)")
    return None


def truth_touchdown(frame: LocalFrame | None, steps: list[dict], k: int) -> dict | None:
    """SITL's truth at touchdown step k (``coopland fly --truth`` logs SIM_STATE beside each
    sample): {'err_m': drone to platform centre, horizontal; 'vz_mps': fastest sink relative to
    the platform over SINK_WINDOW_S before it}; the platform as it reports itself (SITL's ship:
    its own truth). Both are carried by their velocities to the sample's time: SIM_STATE and the
    ship's position arrive at different instants, and on a 2 m/s deck 0.15 s apart is 0.3 m.
    None without truth in the log."""
    def rel(r):
        inp = r.get("inputs") or {}
        tr, pp = r.get("truth"), inp.get("platform_pos")
        if not tr or not pp or len(tr) < 7 or len(pp) < 6 or None in tr[:7] or None in pp[:6]:
            return None
        d = frame.enu_many([tr[1:4], pp[:3]])
        ages = (float(r["t"]) - float(tr[0]), float(inp.get("platform_age") or 0.0))
        for i, (v, age) in enumerate(((tr[4:7], ages[0]), (pp[3:6], ages[1]))):
            d[i] += age * np.array([v[1], v[0], -v[2]], float)  # NED velocity -> ENU
        return float(np.hypot(*(d[0] - d[1])[:2])), float(-tr[6] + pp[5])
    if frame is None or rel(steps[k]) is None:
        return None
    tk = steps[k]["t"]
    vz = [v[1] for v in (rel(r) for r in steps[:k + 1] if r["t"] >= tk - SINK_WINDOW_S) if v is not None]
    return {"err_m": rel(steps[k])[0], "vz_mps": min(vz)}


def flight_trace(meta: dict, steps: list[dict], events: list[dict], end: dict | None, label: str) -> LandingTrace:
    """The LandingTrace of a flight log (module docstring for the frames)."""
    t0 = engaged_time(steps, events)
    t = np.array([r["t"] for r in steps], float) - t0
    frame = flight_frame(meta)
    drone = _positions(frame, steps, "vehicle_pos")
    plat = _positions(frame, steps, "platform_pos", "platform_age")
    deck = float(meta.get("landed_height_m") or 0.0)
    rel = drone - plat
    rel[:, 2] -= deck
    est = np.array([(r.get("est") or {}).get("rel") or [np.nan] * 3 for r in steps], float)
    h_est = np.array([np.nan if r.get("h") is None else r["h"] for r in steps], float)
    missing = ~np.isfinite(rel).all(axis=1)
    rel[missing] = np.column_stack([est[:, :2], h_est])[missing]
    mode = np.array([str(r.get("mode") or "") for r in steps])
    plan = [r.get("plan") or {} for r in steps]
    cmd = np.array([(r.get("cmd") or [np.nan] * 4)[:4] for r in steps], float)
    ev = [_event(e, t0, lambda x: str(mode[max(int(np.searchsorted(t, x, side="right")) - 1, 0)]))
          for e in events if e.get("what") not in ("stall", "engaged")]
    td = None
    at = touchdown_step(steps, events)
    if at is not None:
        k, _ = at
        td = Touchdown(float(t[k]), drone[k], plat[k], touchdown_vz(steps, k), float(np.hypot(*est[k, :2])),
                       landed=end is not None and end.get("result") == "landed")
    return LandingTrace(
        t=t, drone_enu=drone, platform_enu=plat, rel=rel,
        rel_vz=np.array([_rel_vz(r) for r in steps], float),
        est_rel=est[:, :2], rel_sigma=np.array([(r.get("est") or {}).get("sigma") for r in steps], float),
        mode=mode, horizon=np.array([np.nan if p.get("N") is None else p["N"] for p in plan], float),
        solver_ms=np.array([r.get("wall_ms") for r in steps], float), command=cmd, command_names=COMMAND_NAMES,
        gnss=np.array([str((r.get("inputs") or {}).get("gps") or "") for r in steps]), events=ev, touchdown=td,
        label=label, truth=False).checked()


def _rel_vz(r: dict) -> float:
    """The EKF's vertical speed of the drone relative to the platform (m/s; NaN: not logged)."""
    v = (r.get("est") or {}).get("rel_vel")
    return float(v[2]) if v and len(v) > 2 and v[2] is not None else float("nan")


def touchdown_vz(steps: list[dict], k: int) -> float:
    """Estimated vertical speed relative to the deck (m/s) the drone met it with: the fastest
    sink in the SINK_WINDOW_S before step k (the land detector reports a drone already at rest)."""
    tk = steps[k]["t"]
    vz = [_rel_vz(r) for r in steps[:k + 1] if r["t"] >= tk - SINK_WINDOW_S]
    vz = [v for v in vz if np.isfinite(v)]
    return float(min(vz)) if vz else float("nan")


def flight_outcome(trace: LandingTrace, summary: dict) -> RunOutcome:
    """The RunOutcome of a flight: its start (the first sample's relative position), the end
    record's result and counters, the touchdown and the least margin over the danger zone
    (EVAL_ZONE) from the estimate."""
    td = trace.touchdown
    return RunOutcome(k=None, seed=None, start=tuple(float(v) for v in trace.rel[0]),
                      landed=summary.get("result") == "landed", attempts=int(summary.get("attempts") or 1),
                      aborts=int(summary.get("aborts") or 0), touchdown_t=None if td is None else td.t,
                      touchdown_vz=None if td is None or not np.isfinite(td.rel_vz) else td.rel_vz,
                      touchdown_err=None if td is None else td.err_m,
                      min_margin_m=summary.get("min_safety_margin_m"), violation_m=summary.get("max_violation_m"),
                      abort_reasons=tuple(summary.get("abort_reasons") or ()))
