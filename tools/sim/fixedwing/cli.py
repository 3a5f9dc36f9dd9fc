"""`coopland sim --scenario fixedwing-car`: the fixed-wing branch of tools.cli.sim."""
from __future__ import annotations

import sys
from functools import partial

from tools.sim.campaign import Campaign, campaign_options, failed_note, run_campaign, summaries, write_runs
from tools.sim.fixedwing.controllers import FW_CONTROLLERS, fw_controller_note
from tools.sim.fixedwing.montecarlo import fw_run_record, summarize_fw
from tools.sim.fixedwing.plants import JSBSIM_HELP, make_plant
from tools.sim.fixedwing.report import write_fw_report
from tools.sim.fixedwing.scenario import FIXEDWING_SCENARIOS


def run_fixedwing(args, out) -> int:
    """args: scenario, controller (list or None), runs, seed, gnss, plant, jobs, cluster, resume;
    out: output folder."""
    sc = FIXEDWING_SCENARIOS[args.scenario]
    if args.gnss != "model":
        raise ValueError(f"--scenario {args.scenario} supports --gnss model only (raw GNSS is the quad-boat's)")
    ctrls = list(dict.fromkeys(args.controller or ["mpc"]))
    bad = [c for c in ctrls if c not in FW_CONTROLLERS]
    if bad:
        raise ValueError(f"--scenario {args.scenario}: controller(s) {', '.join(bad)} not available for the "
                         f"fixed-wing; choose from {', '.join(FW_CONTROLLERS)}")
    plant_choice = getattr(args, "plant", None) or sc.plant
    try:
        _, plant_name = make_plant(plant_choice)
    except (ImportError, OSError) as e:
        raise ValueError(str(e)) from None
    notes = [f"plant: {plant_name}" + ("" if plant_name == "jsbsim" else
                                        " (identified closed-loop model of C.1; for the JSBSim Rascal 110: "
                                        + JSBSIM_HELP.split(": ", 1)[1] + ")")]
    if getattr(args, "run", None) is not None:
        from tools.sim.rerun import run_alone
        return run_alone(args, out, sc, ctrls, notes, plant=plant_name)
    notes += [fw_controller_note(name, sc.ctrl_dt) for name in ctrls]
    outcome = run_campaign(Campaign(args.scenario, sc, args.gnss, args.seed, plant=plant_name), ctrls, args.runs,
                           out, **campaign_options(args))
    summary = summaries(outcome, partial(summarize_fw, sc), scenario=args.scenario, gnss=args.gnss,
                        seed=args.seed, jobs=args.jobs, cluster=getattr(args, "cluster", None))
    write_runs(out, outcome, summary, fw_run_record)
    by_ctrl = outcome.results
    page = write_fw_report(out, args.scenario, by_ctrl, summary, notes)
    for name, s in summary.items():
        if not s["runs"]:
            print(f"{args.scenario} [{plant_name}] {name}: no run finished")
            continue
        print(f"{args.scenario} [{plant_name}] {name}: {s['landed']}/{s['runs']} landed, first attempt "
              f"{s['first_attempt_rate']:.0%}, {s['safety_violations']} safety violations, {s['crashes']} crashes, "
              f"touchdown constraint met {s['touchdown_constraint_met']}/{s['landed']} (w >= "
              f"{s['touchdown_vz_required_mps']} m/s), error <= {s['touchdown_err_max_m']} m, median "
              f"{s['time_to_land_s_median']} s, x{s['realtime_factor']} real time "
              f"(CPU: x{s.get('cpu_realtime_factor')})")
    for n in notes:
        print(n)
    print(f"wrote {out / 'summary.json'} and {page}", file=sys.stdout)
    bad = failed_note(outcome)
    if bad:
        print(bad, file=sys.stderr)
    return 1 if bad else 0
