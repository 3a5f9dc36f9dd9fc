"""Plots of a set of fixed-wing landings on one HTML page: height vs dx with the danger
zone (thesis Fig 7.7), dx/dy vs time, horizon and controller step time (Figs 7.12/7.13),
time to land over the initial offsets (Fig 7.11). Truth values throughout."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from tools.sim.report import MAX_TRACES, _png, fig_dxdy, fig_horizon_solver, plt, write_report
from tools.sim.report import fig_landing_map as _fig_landing_map
from tools.sim.fixedwing.controllers import EVAL_ZONE


def fig_h_vs_dx(results, title: str) -> str:
    fig, ax = plt.subplots(figsize=(7, 4))
    x = np.linspace(-60, 20, 800)
    ax.fill_between(x, 0, np.maximum(EVAL_ZONE.h_min(x, 0 * x), 0), color="tab:red", alpha=0.2,
                    label="danger zone at dy = 0 (ds 2, hs 4, dl 0.5 m)")
    for res in results[:MAX_TRACES]:
        tr = res.trace
        ax.plot(tr["dx"], tr["h_rel"], lw=0.8, alpha=0.7)
    ax.set(xlim=(-60, 20), ylim=(0, 22), xlabel="dx UAV - car (m)", ylabel="height above the roof (m)", title=title)
    ax.legend(loc="upper right", fontsize=8)
    return _png(fig)


def fig_landing_map(results, title: str) -> str:
    return _fig_landing_map(results, title, other="car (along the runway)", equal_aspect=False)


fig_landing_map.every_run = True


FW_FIGURES = ((fig_h_vs_dx, "Height above the roof vs dx, with the danger zone (thesis Fig 7.7)"),
              (fig_dxdy, "Relative position vs time"),
              (fig_horizon_solver, "Horizon and controller step time vs time (thesis Figs 7.12, 7.13)"),
              (fig_landing_map, "Time to land over the initial relative positions (thesis Fig 7.11)"))


def write_fw_report(out_dir: Path, scenario: str, by_controller: dict, summary: dict, notes=()) -> Path:
    return write_report(out_dir, scenario, by_controller, summary, notes, figures=FW_FIGURES)
