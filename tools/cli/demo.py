"""``coopland demo``: one quadcopter-on-boat landing with waves and a gust, raw GNSS
in the loop (simulated observations -> RTCM3 -> moving-baseline RTK -> EKF), the
supervisor and the landing MPC; prints the outcome and writes its plots."""
from __future__ import annotations

import json
import time

from tools.cli.logargs import make_output_dir

DEMO_SCENARIO = "quad-boat-waves-gust"
DEMO_START = dict(dx=-15.0, dy=6.0, h=8.0, speed=1.0)  # tools.sim.Start; thesis Fig 6.9: dx 15, dy 6, dh 8 m
DEMO_SEED = 7


def landing_start(r) -> tuple | None:
    """(dx, dy, h) m at the first controller sample, when the supervisor took over (None: not recorded)."""
    tr = r.trace
    if not tr or not len(tr.get("dx", ())):
        return None
    return float(tr["dx"][0]), float(tr["dy"][0]), float(tr["h_rel"][0])


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "demo", help="one simulated landing on a moving boat with raw GNSS in the loop",
        description="Quadcopter landing on a boat in 0.8 m / 10 s waves with a wind gust: simulated GNSS "
                    "observations of both antennas, RTCM3 to the drone, moving-baseline RTK, cooperative EKF, "
                    "supervisor and landing MPC. Prints the outcome, writes index.html and summary.json.")
    p.add_argument("-o", "--output", default="demo-out", help="output folder (default demo-out)")
    p.add_argument("--gnss", choices=("raw", "model"), default="raw",
                   help="raw observations through the RTK pipeline (default) or the error model")
    p.set_defaults(func=run)


def run(args) -> int:
    from tools.jit import announce_compilation, start_beside_if_cold, stop_beside

    # on a cold cache, the raw-GNSS demo's LAMBDA and estimator kernels compile in a helper
    # process while this one compiles the controller's (tools.jit.BESIDE), started before this
    # one's imports so that the helper's own overlap them
    beside = "demo" if args.gnss == "raw" else None
    if beside:
        start_beside_if_cold(beside)
    from tools.sim.controllers import controller_note, preferred_controller
    from tools.sim.engine import WARMUP_S, Start, run_landing
    from tools.sim.montecarlo import summarize
    from tools.sim.report import write_report
    from tools.sim.scenarios import get_scenario

    announce_compilation("demo", beside=beside)
    start = Start(**DEMO_START)
    sc = get_scenario(DEMO_SCENARIO)
    ctrl = preferred_controller()
    note = controller_note(ctrl)
    gnss = args.gnss
    out = make_output_dir(args.output)
    t0 = time.perf_counter()
    try:
        r = run_landing(sc, ctrl, seed=DEMO_SEED, gnss=gnss, start=start)
    except ImportError as exc:  # raw GNSS pipeline not importable: fall back, and say so
        print(f"raw GNSS pipeline unavailable ({exc}); using the GNSS error model")
        gnss = "model"
        r = run_landing(sc, ctrl, seed=DEMO_SEED, gnss=gnss, start=start)
    finally:
        stop_beside()   # its work is done or no longer needed: every kernel ran here
    wall = time.perf_counter() - t0
    summary = {ctrl: summarize([r], wall)}
    summary[ctrl].update(scenario=sc.name, gnss=gnss, seed=DEMO_SEED)
    (out / "summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    notes = [sc.description, f"controller {ctrl}, GNSS {gnss}"] + ([note] if note else [])
    page = write_report(out, sc.name, {ctrl: [r]}, summary, notes, generator="coopland demo",
                        repeat=lambda res, k: "coopland demo" + (" --gnss model" if gnss == "model" else ""))
    gn = ", ".join(f"{k} {v}" for k, v in r.gnss_counts.items() if v)
    print(f"scenario {sc.name}: start dx {start.dx:+.0f} m, dy {start.dy:+.0f} m, "
          f"h {start.h:.0f} m above the deck; controller {ctrl}; GNSS {gnss} ({gn} epochs)")
    at = landing_start(r)
    if at is not None:
        print(f"after the {WARMUP_S:g} s estimator warm-up (relative drift at the speed difference) the supervisor "
              f"takes over at dx {at[0]:+.2f} m, dy {at[1]:+.2f} m, h {at[2]:.2f} m: the landing start, t = 0 "
              "on the page")
    if note:
        print(note)
    if r.landed:
        print(f"LANDED after {r.touchdown_t:.1f} s ({r.attempts} attempt{'s' if r.attempts > 1 else ''}): "
              f"touchdown relative vz {r.touchdown_vz:+.2f} m/s, horizontal error {r.touchdown_err:.3f} m, "
              f"min safety margin {r.min_margin:+.2f} m")
    else:
        print(f"NOT LANDED within {sc.t_max:.0f} s after {r.attempts} attempts")
    for reason in r.abort_reasons:
        print(f"  abort: {reason}")
    print(f"simulated {r.sim_time:.1f} s in {wall:.1f} s; wrote {page} and {out / 'summary.json'}")
    return 0 if r.landed else 1
