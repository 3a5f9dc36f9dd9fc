"""index.html of the fixed-wing landings (``coopland sim --scenario fixedwing-car``): the landing
page (tools.sim.report, tools.landing_report) with the UAV and the car, the side view against
dx (the approach from behind, thesis Fig 7.7), the fixed-wing touchdown requirements and rows."""
from __future__ import annotations

from pathlib import Path

from tools.landing_report.trace import Scene
from tools.sim.report import write_report

FW_WARMUP_NOTE = ("The simulation starts {w:g} s before the landing start with straight, level flight while the "
                  "relative-position filter converges; the vehicles are placed so that the drawn start offset holds "
                  "at the landing start (t = 0). The shaded part is that warm-up.")


def fw_scene(scenario: str, notes=()) -> Scene:
    from tools.sim.fixedwing.controllers import EVAL_ZONE
    from tools.sim.fixedwing.engine import WARMUP_S
    from tools.sim.fixedwing.montecarlo import touchdown_requirements
    from tools.sim.fixedwing.scenario import FIXEDWING_SCENARIOS
    w_td, _, err_max = touchdown_requirements(FIXEDWING_SCENARIOS[scenario])
    return Scene(title=f"Fixed-wing landing simulation: {scenario}", kind="fixedwing-car", zone=EVAL_ZONE,
                 vz_min=w_td, err_max=err_max, drone="UAV", platform="car", side_axis="dx", warmup_s=WARMUP_S,
                 warmup_note=FW_WARMUP_NOTE.format(w=WARMUP_S), notes=tuple(notes))


def write_fw_report(out_dir: Path, scenario: str, by_controller: dict, summary: dict, notes=()) -> Path:
    return write_report(out_dir, scenario, by_controller, summary, notes, scene=fw_scene(scenario, notes))
