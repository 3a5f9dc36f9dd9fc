"""index.html of ``coopland demo`` and ``coopland sim``: the landing page (tools.landing_report)
drawn from the runs of each controller. Truth values throughout (what really happened).
A function of the run records only (RunResult lists, as the serial Monte Carlo returns them or
a campaign reads them back), so any runner can call it."""
from __future__ import annotations

from pathlib import Path

from tools.landing_report.page import MAX_TRACES, run_label, write_landing_page
from tools.landing_report.trace import LandingSection, Scene
from tools.sim.page_records import outcome_of, repeat_command, run_index, trace_of

__all__ = ["write_report", "sections_of", "quad_scene", "MAX_TRACES"]

QUAD_WARMUP_NOTE = (
    "The simulation starts {w:g} s before the landing start. During this warm-up only the estimators run "
    "(cooperative EKF, heave estimator, RTK): the drone flies on with level attitude commands and the boat "
    "holds its course and speed, so the relative position drifts by their speed difference. The start the "
    "console prints (dx, dy, h at t = -{w:g} s) is the first point of the plots; the shaded part is the warm-up.")


def quad_scene(scenario: str, notes=(), title: str | None = None) -> Scene:
    """The quadcopter-on-a-boat Scene: the evaluation danger zone, the touchdown requirements of
    tools.sim.montecarlo, the simulator's warm-up (title default: "Landing simulation: <scenario>")."""
    from tools.sim.controllers import EVAL_ZONE
    from tools.sim.engine import WARMUP_S
    from tools.sim.montecarlo import TOUCHDOWN_ERR_MAX, TOUCHDOWN_VZ_MIN
    return Scene(title=title or f"Landing simulation: {scenario}", kind="quad-boat", zone=EVAL_ZONE, vz_min=TOUCHDOWN_VZ_MIN,
                 err_max=TOUCHDOWN_ERR_MAX, drone="drone", platform="boat", side_axis="radius", warmup_s=WARMUP_S,
                 warmup_note=QUAD_WARMUP_NOTE.format(w=WARMUP_S), notes=tuple(notes))


def sections_of(scenario: str, by_controller: dict, summary: dict, repeat=None) -> list[LandingSection]:
    """One LandingSection per controller. by_controller: name -> list of RunResult (in run
    order; runs without a kept trace are in the tables only); summary: name -> its summary.json
    object (its 'seed' and 'gnss' name the Monte Carlo the runs belong to); repeat(result, k) ->
    the command repeating a run (default: ``coopland sim ... --seed S --run k`` for runs of that
    Monte Carlo)."""
    out = []
    for name, results in by_controller.items():
        s = summary.get(name, {})
        base, gnss = s.get("seed"), s.get("gnss", "model")
        outs, traces = [], []
        for r in results:
            k = run_index(r.seed, base)
            if repeat is not None:
                cmd = repeat(r, k)
            elif k is not None:
                cmd = repeat_command(scenario, name, base, k, gnss, getattr(r, "plant", None))
            else:
                cmd = ""
            outs.append(outcome_of(r, k, cmd))
            if len(traces) < MAX_TRACES:
                t = trace_of(r, run_label(name, k, r.seed), cmd)
                if t is not None:
                    traces.append(t)
        out.append(LandingSection(name, s, outs, traces))
    return out


def write_report(out_dir: Path, scenario: str, by_controller: dict, summary: dict, notes=(), scene: Scene | None = None,
                 repeat=None, generator: str = "coopland sim") -> Path:
    """out_dir/index.html for the runs of each controller (by_controller: name -> RunResult
    list; summary: name -> summary object); returns its path. scene: the vehicles and rules
    (default: the quad-boat's); repeat: see sections_of."""
    sc = scene or quad_scene(scenario, notes)
    return write_landing_page(Path(out_dir) / "index.html", sc, sections_of(scenario, by_controller, summary, repeat),
                              generator=generator)
