"""`coopland sim --scenario fixedwing-car`: the fixed-wing branch of tools.cli.sim."""
from __future__ import annotations

import json
import sys
import time

from tools.sim.fixedwing.controllers import FW_CONTROLLERS, fw_controller_note
from tools.sim.fixedwing.montecarlo import fw_run_record, run_fw_seeds, summarize_fw
from tools.sim.fixedwing.plants import JSBSIM_HELP, make_plant
from tools.sim.fixedwing.report import write_fw_report
from tools.sim.fixedwing.scenario import FIXEDWING_SCENARIOS


def run_fixedwing(args, out, progress=None) -> int:
    """args: scenario, controller (list or None), runs, seed, gnss, plant; out: output folder."""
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
    by_ctrl, summary = {}, {}
    for name in ctrls:
        notes.append(fw_controller_note(name, sc.ctrl_dt))
        bar = progress(args.runs, f"{args.scenario} {name}") if progress else None
        t0 = time.perf_counter()

        def tick(r):
            if bar is not None:
                bar.update(1)

        res = run_fw_seeds(sc, name, args.seed, args.runs, plant=plant_name, progress=tick,
                           jobs=getattr(args, "jobs", 1))
        if bar is not None:
            bar.close()
        by_ctrl[name] = res
        summary[name] = summarize_fw(sc, res, time.perf_counter() - t0)
        summary[name].update(scenario=args.scenario, gnss=args.gnss, seed=args.seed)
    (out / "summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    (out / "runs.json").write_text(json.dumps({n: [fw_run_record(r) for r in rs] for n, rs in by_ctrl.items()},
                                              indent=0), encoding="utf-8")
    page = write_fw_report(out, args.scenario, by_ctrl, summary, notes)
    for name, s in summary.items():
        print(f"{args.scenario} [{plant_name}] {name}: {s['landed']}/{s['runs']} landed, first attempt "
              f"{s['first_attempt_rate']:.0%}, {s['safety_violations']} safety violations, {s['crashes']} crashes, "
              f"touchdown constraint met {s['touchdown_constraint_met']}/{s['landed']} (w >= "
              f"{s['touchdown_vz_required_mps']} m/s), error <= {s['touchdown_err_max_m']} m, median "
              f"{s['time_to_land_s_median']} s, x{s['realtime_factor']} real time "
              f"(CPU: x{s.get('cpu_realtime_factor')})")
    for n in notes:
        print(n)
    print(f"wrote {out / 'summary.json'} and {page}", file=sys.stdout)
    return 0
