"""``coopland sim ... --seed S --run K``: run K of the Monte Carlo of base seed S alone (seed
run_seed(S, K), hence the outcome that run had in the Monte Carlo, whatever --runs or --jobs
were), with the single-landing page: replay, events, maps. The worst-runs table of a Monte
Carlo page prints these commands (tools.sim.page_records.repeat_command)."""
from __future__ import annotations

import json
import time

from tools.sim.montecarlo import run_seed


def run_alone(args, out, sc, controllers: list[str], notes: list[str], plant: str | None = None) -> int:
    """Run args.run of each controller on scenario sc (a quad-boat Scenario, or with plant the
    FixedWingScenario); writes summary.json, runs.json and index.html into out. Returns the exit
    status (0: landed with every controller)."""
    k = int(args.run)  # checked >= 0 by tools.cli.sim
    seed = run_seed(args.seed, k)
    fixedwing = plant is not None
    if fixedwing:
        from tools.sim.fixedwing.controllers import fw_controller_note as note_of
        from tools.sim.fixedwing.engine import run_fixedwing_landing
        from tools.sim.fixedwing.montecarlo import fw_run_record as record_of, summarize_fw
        from tools.sim.fixedwing.report import fw_scene

        def land(name):
            return run_fixedwing_landing(sc, name, seed=seed, plant=plant)

        def summarize_one(rs, wall):
            return summarize_fw(sc, rs, wall)
        notes = list(notes) + [note_of(n, sc.ctrl_dt) for n in controllers]
        scene = fw_scene(args.scenario, notes)
    else:
        from tools.sim.controllers import controller_note
        from tools.sim.engine import run_landing
        from tools.sim.montecarlo import run_record as record_of, summarize as summarize_one
        from tools.sim.report import quad_scene

        def land(name):
            return run_landing(sc, name, seed=seed, gnss=args.gnss)
        notes = list(notes) + [n for n in map(controller_note, controllers) if n]
        scene = quad_scene(args.scenario, notes)
    from tools.sim.report import write_report

    by_ctrl, summary = {}, {}
    for name in controllers:
        t0 = time.perf_counter()
        r = land(name)
        by_ctrl[name] = [r]
        summary[name] = summarize_one([r], time.perf_counter() - t0)
        summary[name].update(scenario=args.scenario, gnss=args.gnss, seed=args.seed, run=k, run_seed=seed)
    (out / "summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    (out / "runs.json").write_text(json.dumps({n: [record_of(r) for r in rs] for n, rs in by_ctrl.items()},
                                              indent=0), encoding="utf-8")
    page = write_report(out, args.scenario, by_ctrl, summary, scene=scene)
    for name, (r,) in by_ctrl.items():
        s = r.start
        what = (f"LANDED after {r.touchdown_t:.1f} s ({r.attempts} attempt{'s' if r.attempts > 1 else ''}): touchdown "
                f"vz {r.touchdown_vz:+.2f} m/s, error {r.touchdown_err:.3f} m" if r.landed else
                f"NOT LANDED ({r.attempts} attempts)")
        print(f"{args.scenario} {name} run {k} (seed {seed}): start dx {s.dx:+.2f} m, dy {s.dy:+.2f} m, "
              f"h {s.h:.2f} m; {what}; min safety margin {r.min_margin:+.2f} m")
        for reason in r.abort_reasons:
            print(f"  abort: {reason}")
    print(f"wrote {out / 'summary.json'} and {page}")
    return 0 if all(rs[0].landed for rs in by_ctrl.values()) else 1
