"""``coopland sim``: Monte Carlo closed-loop landings on a moving boat (tools.sim)."""
from __future__ import annotations

import json
import sys
import time

from tools.cli.logargs import make_output_dir
from tools.sim.names import CONTROLLERS, FIXEDWING_SCENARIOS, PLANTS, QUAD_SCENARIOS as SCENARIOS


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sim", help="Monte Carlo landings: quadcopter on a moving boat, fixed-wing on a car",
        description="Closed-loop landings (nonlinear drone and boat or fixed-wing and car, waves, wind, IMU, GNSS, Wi-Fi link, estimator, "
                    "supervisor + MPC) from random initial relative positions. Writes summary.json, runs.json (one record per run) and index.html.")
    p.add_argument("--scenario", default="quad-boat", choices=sorted(SCENARIOS) + sorted(FIXEDWING_SCENARIOS),
                   help="default: quad-boat; fixedwing-car: the Rascal 110 landing on a car (thesis ch. 7)")
    p.add_argument("--controller", action="append", choices=CONTROLLERS,
                   help="mpc (centralized fixed horizon), vhmpc (variable horizon), dmpc (distributed, quad-boat), "
                        "pd (hybrid PD baseline of thesis 3.1), mpc-hold (centralized, flies through link loss "
                        "on its own boat prediction: comparison only); repeat to compare; default: mpc")
    p.add_argument("--runs", type=int, default=20, help="landings per controller (default 20; thesis Fig 7.11: 300)")
    p.add_argument("--seed", type=int, default=0, help="base seed; run k uses seed*100003+k")
    p.add_argument("--gnss", choices=("model", "raw"), default="model",
                   help="GNSS error model (default, fast) or raw observations through the RTK pipeline")
    p.add_argument("--plant", choices=PLANTS, default=None,
                   help="fixedwing-car truth plant: jsbsim (Rascal 110, needs pip install jsbsim), model (identified "
                        "C.1 model) or auto (default: jsbsim when available)")
    p.add_argument("--jobs", type=int, default=1,
                   help="worker processes sharing the runs (default 1; results are the same for any value, "
                        "realtime_factor in summary.json is then the Monte Carlo throughput)")
    p.add_argument("--run", type=int, default=None, metavar="K",
                   help="run only run K (0-based) of the Monte Carlo of --seed, with its seed seed*100003+K: the "
                        "same outcome it had there; writes the single-landing page (replay, events, maps); "
                        "--runs and --jobs are not used")
    p.add_argument("-o", "--output", default="sim-out", help="output folder (default sim-out)")
    p.set_defaults(func=run)


def _progress(total: int, desc: str):
    if sys.stderr.isatty():
        from tqdm import tqdm
        return tqdm(total=total, desc=desc, unit="run")
    return None


def run(args) -> int:
    from tools.sim.controllers import controller_note
    from tools.sim.montecarlo import run_record, run_seeds, summarize
    from tools.sim.report import write_report
    from tools.sim.scenarios import get_scenario

    if args.runs < 1:
        raise ValueError(f"--runs must be >= 1, got {args.runs}")
    if args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    if getattr(args, "run", None) is not None and args.run < 0:
        raise ValueError(f"--run must be >= 0 (a run index of the Monte Carlo), got {args.run}")
    if args.scenario in FIXEDWING_SCENARIOS:
        from tools.sim.fixedwing.cli import run_fixedwing
        return run_fixedwing(args, make_output_dir(args.output), _progress)
    if getattr(args, "plant", None):
        raise ValueError(f"--plant applies to the fixed-wing scenarios ({', '.join(FIXEDWING_SCENARIOS)}) only")
    sc = get_scenario(args.scenario)
    out = make_output_dir(args.output)
    ctrls = args.controller or ["mpc"]
    if getattr(args, "run", None) is not None:
        from tools.sim.rerun import run_alone
        return run_alone(args, out, sc, list(dict.fromkeys(ctrls)), [])
    by_ctrl, summary, notes = {}, {}, []
    for name in dict.fromkeys(ctrls):
        note = controller_note(name)
        if note:
            notes.append(note)
        bar = _progress(args.runs, f"{args.scenario} {name}")
        t0 = time.perf_counter()
        done = []

        def tick(r):
            done.append(r)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(landed=sum(x.landed for x in done), aborts=sum(x.aborts for x in done))

        res = run_seeds(sc, name, args.seed, args.runs, args.gnss, progress=tick, jobs=args.jobs)
        if bar is not None:
            bar.close()
        by_ctrl[name] = res
        summary[name] = summarize(res, time.perf_counter() - t0)
        summary[name].update(scenario=args.scenario, gnss=args.gnss, seed=args.seed, jobs=args.jobs)
    (out / "summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    (out / "runs.json").write_text(json.dumps({n: [run_record(r) for r in rs] for n, rs in by_ctrl.items()},
                                              indent=0), encoding="utf-8")
    page = write_report(out, args.scenario, by_ctrl, summary, notes)
    for name, s in summary.items():
        print(f"{args.scenario} {name}: {s['landed']}/{s['runs']} landed, first attempt {s['first_attempt_rate']:.0%}, "
              f"{s['safety_violations']} safety violations, touchdown vz >= {s['touchdown_vz_min_mps']} m/s, "
              f"error <= {s['touchdown_err_max_m']} m, median {s['time_to_land_s_median']} s, "
              f"x{s['realtime_factor']} real time")
    for n in notes:
        print(n)
    print(f"wrote {out / 'summary.json'} and {page}")
    return 0
