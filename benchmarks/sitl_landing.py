"""`coopland fly` landing ArduCopter SITL on its moving ship, against ArduCopter's own FOLLOW mode.

    COOPLAND_SITL=/path/to/sitl python benchmarks/sitl_landing.py [--runs 5] [--seed 1] [--speedup 1]

Run k (seed S·100003 + k) draws the ship's speed (1-3 m/s) and a start 10-25 m from it at 8-12 m
above the deck. From that start, each in a fresh SITL (booted at --speedup 10, then flown at
--speedup; the copter takes off from the deck, the ship sailing, and flies out to the start):

* ours: `coopland fly` (this worktree's code, MPC, on SITL's second port; wall clock at speedup 1,
  the autopilot's clock above);
* peer: ArduCopter FOLLOW (FOLL_ENABLE, FOLL_SYSID = the ship) until over the ship, then LAND —
  what the issue asks to compare against. LAND holds a ground point and does not follow the
  ship: it comes down in the water behind it;
* peer2, "FOLLOW descent": FOLLOW with its target moved 0.5 m below the deck (FOLL_OFS_Z = +0.5)
  once over the ship — the ArduCopter-native way that does land on the deck.

Touchdown from SITL's truth (SIM_STATE): the first sample within 1.5 cm of the height the copter
had standing on the deck; error = horizontal distance to the ship's reported position at that
instant; vz = the truth climb rate (m/s, up; the deck does not heave) one sample before. A run
"landed" when the touchdown is within 0.5 m of the ship's centre (the thesis' landing area dl)
and the copter still rides the deck 3 s later. time_to_land: from engaging (ours) or entering
FOLLOW (peers) to the touchdown, simulated seconds. Timing (ours): loop_overruns counts
controller steps that ended after their deadline, missed_ticks those that could not start in
time, step_ms the wall time of each controller step; the machine's load average is printed
beside them (2 cores shared with other jobs). The last line is one JSON object.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.sitl_helpers import (FlyProcess, Sitl, fly_out, follow_params, follow_then, hold_until_engaged,  # noqa: E402
                                ship_params, sim_wait, sitl_dir, sitl_skip_reason, start_watch, watch_until)

SITL_MODEL = ["--model", "arducopter-sitl", "--nav-latency", "0.03", "--landed-height", "0.08"]


def draw(seed: int, k: int) -> dict:
    rng = np.random.default_rng(seed * 100003 + k)
    r, b = rng.uniform(10.0, 25.0), rng.uniform(0.0, 2 * math.pi)
    return {"ship_speed": float(rng.uniform(1.0, 3.0)), "dn": float(r * math.cos(b)), "de": float(r * math.sin(b)),
            "alt": float(rng.uniform(8.0, 12.0)), "dist": float(r)}


def rides(w, speedup: float) -> bool:
    sim_wait(w, 3.0, speedup)
    n, e, up = w.rel_truth(w.tel.latest[("vehicle", "truth")])
    return math.hypot(n, e) <= 0.6 and abs(up) < 0.1


def run_ours(start: dict, speedup: float, controller: str, workdir: Path) -> dict:
    s = Sitl(speedup=10, params=ship_params())
    fly = None
    try:
        w = start_watch(speedup)
        fly_out(w, speedup, start["ship_speed"], start["dn"], start["de"], start["alt"])
        log = workdir / "flight.jsonl"
        clock = "wall" if speedup == 1 else "autopilot"
        fly = FlyProcess(log, extra=["--clock", clock, "--controller", controller, *SITL_MODEL, "--max-time", "120"])
        hold_until_engaged(w, fly, speedup, start["dn"], start["de"], start["alt"])
        t0 = w.boot_s()
        watch_until(w, speedup, lambda: fly.proc.poll() is not None, 150.0, fly)
        rc = fly.wait(30)
        td = w.touchdown
        recs = [json.loads(x) for x in log.read_text().splitlines()]
        end = next((r for r in recs if r["kind"] == "end"), {})
        steps = [r for r in recs if r["kind"] == "step"]
        stalls = sum(1 for r in recs if r["kind"] == "event" and r["what"] == "stall")
        ok = rc == 0 and td is not None and td.err_m <= 0.5 and rides(w, speedup)
        return {"rc": rc, "landed": ok, "attempts": end.get("attempts"), "err_m": None if td is None else td.err_m,
                "vz": None if td is None else td.vz, "time_s": None if td is None else td.t - t0,
                "overruns": end.get("overruns"), "missed_ticks": end.get("missed_ticks"), "stalls": stalls,
                "step_ms": [r["wall_ms"] for r in steps], "result": end.get("result")}
    finally:
        if fly is not None:
            fly.stop()
        s.stop()


def run_peer(start: dict, speedup: float, then: str) -> dict:
    s = Sitl(speedup=10, params={**ship_params(), **follow_params()})
    try:
        w = start_watch(speedup)
        fly_out(w, speedup, start["ship_speed"], start["dn"], start["de"], start["alt"])
        t0 = follow_then(w, speedup, start["alt"], then)
        td = w.touchdown
        ok = td is not None and td.err_m <= 0.5 and rides(w, speedup)
        return {"landed": ok, "err_m": None if td is None else td.err_m, "vz": None if td is None else td.vz,
                "time_s": None if td is None else td.t - t0}
    finally:
        s.stop()


def _agg(runs: list, prefix: str = "") -> dict:
    err = [r["err_m"] for r in runs if r["err_m"] is not None]
    vz = [r["vz"] for r in runs if r["vz"] is not None]
    tt = [r["time_s"] for r in runs if r["time_s"] is not None]
    return {f"{prefix}landed": sum(r["landed"] for r in runs),
            f"{prefix}touchdowns": len(err),
            f"{prefix}touchdown_err_max_m": max(err) if err else None,
            f"{prefix}touchdown_vz_min_mps": min(vz) if vz else None,
            f"{prefix}time_to_land_s_median": float(np.median(tt)) if tt else None}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--controller", default="mpc", choices=("mpc", "vhmpc", "pd"))
    ap.add_argument("--no-peers", action="store_true")
    a = ap.parse_args()
    if sitl_dir() is None:
        print(json.dumps({"skipped": sitl_skip_reason()}))
        return 0
    ours, peer, peer2, loads = [], [], [], []
    wall0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="coopland-bench-") as tmp:
        for k in range(a.runs):
            st = draw(a.seed, k)
            loads.append(os.getloadavg()[0])
            o = run_ours(st, a.speedup, a.controller, Path(tmp))
            ours.append(o)
            print(json.dumps({"run": k, **st, "ours": {x: v for x, v in o.items() if x != "step_ms"}}), flush=True)
            if not a.no_peers:
                p = run_peer(st, a.speedup, "land")
                p2 = run_peer(st, a.speedup, "descend")
                peer.append(p)
                peer2.append(p2)
                print(json.dumps({"run": k, "follow_land": p, "follow_descent": p2}), flush=True)
    ms = np.concatenate([np.asarray(o["step_ms"], float) for o in ours]) if ours else np.zeros(0)
    out = {"runs": a.runs, "controller": a.controller, "speedup": a.speedup, "seed": a.seed,
           **_agg(ours),
           "first_attempt_rate": sum(1 for o in ours if o["landed"] and o["attempts"] == 1) / max(a.runs, 1),
           "loop_overruns": int(sum(o["overruns"] or 0 for o in ours)),
           "missed_ticks": int(sum(o["missed_ticks"] or 0 for o in ours)),
           "stalls": int(sum(o["stalls"] for o in ours)),
           "step_ms_p50": float(np.percentile(ms, 50)) if ms.size else None,
           "step_ms_p99": float(np.percentile(ms, 99)) if ms.size else None,
           "load_avg_1min": [round(x, 2) for x in loads], "cores": os.cpu_count()}
    if not a.no_peers:
        out.update({"peer": "ArduCopter FOLLOW then LAND", **_agg(peer, "peer_"),
                    "peer2": "ArduCopter FOLLOW descent (FOLL_OFS_Z=+0.5)", **_agg(peer2, "peer2_")})
        t_ours, t_peer = out["time_to_land_s_median"], out["peer_time_to_land_s_median"]
        t_p2 = out["peer2_time_to_land_s_median"]
        out["ratio_time_vs_follow_land"] = None if not (t_ours and t_peer) else t_ours / t_peer
        out["ratio_time_vs_follow_descent"] = None if not (t_ours and t_p2) else t_ours / t_p2
    out["wall_s"] = round(time.monotonic() - wall0, 1)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
