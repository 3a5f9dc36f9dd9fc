"""``coopland sim``: Monte Carlo closed-loop landings on a moving boat (tools.sim)."""
from __future__ import annotations

import sys

from tools.cli.logargs import make_output_dir
from tools.cluster import add_cluster_arg, require_dask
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
    add_cluster_arg(p)
    p.add_argument("--resume", action="store_true",
                   help="continue the campaign in the output folder's runs.jsonl: run only the runs missing "
                        "(or failed) there; the scenario, --gnss, --plant and --seed must be the same")
    p.add_argument("--run", type=int, default=None, metavar="K",
                   help="run only run K (0-based) of the Monte Carlo of --seed, with its seed seed*100003+K: the "
                        "same outcome it had there; writes the single-landing page (replay, events, maps); "
                        "--runs and --jobs are not used")
    p.add_argument("-o", "--output", default="sim-out", help="output folder (default sim-out)")
    p.set_defaults(func=run)


def run(args) -> int:
    from tools.sim.controllers import controller_note
    from tools.sim.montecarlo import run_record, summarize
    from tools.sim.report import write_report
    from tools.sim.scenarios import get_scenario

    if args.runs < 1:
        raise ValueError(f"--runs must be >= 1, got {args.runs}")
    if args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    if getattr(args, "cluster", None) and args.jobs != 1:
        raise ValueError("--jobs and --cluster are alternatives: the cluster's workers share the runs")
    if getattr(args, "cluster", None):
        require_dask(args.cluster)
    if getattr(args, "run", None) is not None and args.run < 0:
        raise ValueError(f"--run must be >= 0 (a run index of the Monte Carlo), got {args.run}")
    if getattr(args, "run", None) is not None and (getattr(args, "cluster", None) or getattr(args, "resume", False)):
        raise ValueError("--run K reruns one run in this process: --cluster and --resume are for campaigns")
    from tools.jit import announce_compilation

    announce_compilation("sim")
    if args.scenario in FIXEDWING_SCENARIOS:
        from tools.sim.fixedwing.cli import run_fixedwing
        return run_fixedwing(args, make_output_dir(args.output))
    if getattr(args, "plant", None):
        raise ValueError(f"--plant applies to the fixed-wing scenarios ({', '.join(FIXEDWING_SCENARIOS)}) only")
    sc = get_scenario(args.scenario)
    out = make_output_dir(args.output)
    ctrls = args.controller or ["mpc"]
    if getattr(args, "run", None) is not None:
        from tools.sim.rerun import run_alone
        return run_alone(args, out, sc, list(dict.fromkeys(ctrls)), [])
    from tools.sim.campaign import Campaign, campaign_options, failed_note, run_campaign, summaries, write_runs

    ctrls = list(dict.fromkeys(ctrls))
    notes = [n for n in map(controller_note, ctrls) if n]
    outcome = run_campaign(Campaign(args.scenario, sc, args.gnss, args.seed), ctrls, args.runs, out,
                           **campaign_options(args))
    summary = summaries(outcome, summarize, scenario=args.scenario, gnss=args.gnss, seed=args.seed,
                        jobs=args.jobs, cluster=getattr(args, "cluster", None))
    write_runs(out, outcome, summary, run_record)
    by_ctrl = outcome.results
    page = write_report(out, args.scenario, by_ctrl, summary, notes)
    for name, s in summary.items():
        if not s["runs"]:
            print(f"{args.scenario} {name}: no run finished")
            continue
        print(f"{args.scenario} {name}: {s['landed']}/{s['runs']} landed, first attempt {s['first_attempt_rate']:.0%}, "
              f"{s['safety_violations']} safety violations, touchdown vz >= {s['touchdown_vz_min_mps']} m/s, "
              f"error <= {s['touchdown_err_max_m']} m, median {s['time_to_land_s_median']} s, "
              f"x{s['realtime_factor']} real time")
    for n in notes:
        print(n)
    print(f"wrote {out / 'summary.json'} and {page}")
    bad = failed_note(outcome)
    if bad:
        print(bad, file=sys.stderr)
    return 1 if bad else 0

