"""Plots of a set of fixed-wing landings on one HTML page: height vs dx with the danger
zone (thesis Fig 7.7), dx/dy vs time, horizon and controller step time (Figs 7.12/7.13),
time to land over the initial offsets (Fig 7.11). Truth values throughout."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..report import MAX_TRACES, _png, fig_dxdy, fig_horizon_solver, plt, write_report
from .controllers import EVAL_ZONE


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
    fig, ax = plt.subplots(figsize=(6, 4.5))
    x = np.array([r.start.dx for r in results])
    y = np.array([r.start.dy for r in results])
    t = np.array([np.nan if r.touchdown_t is None else r.touchdown_t for r in results])
    ok = np.isfinite(t)
    sc = ax.scatter(x[ok], y[ok], c=t[ok], cmap="viridis", s=25)
    retry = np.array([r.aborts > 0 for r in results])
    ax.scatter(x[retry & ok], y[retry & ok], facecolors="none", edgecolors="tab:orange", s=70, label="retried")
    ax.scatter(x[~ok], y[~ok], marker="x", color="tab:red", s=40, label="not landed")
    ax.plot(0, 0, marker=">", color="k", ms=10, label="car (along the runway)")
    if ok.any():
        fig.colorbar(sc, ax=ax, label="time to land (s)")
    ax.set(xlabel="initial dx (m)", ylabel="initial dy (m)", title=title)
    ax.legend(fontsize=8, loc="best", framealpha=0.6)
    return _png(fig)


FW_FIGURES = ((fig_h_vs_dx, "Height above the roof vs dx, with the danger zone (thesis Fig 7.7)"),
              (fig_dxdy, "Relative position vs time"),
              (fig_horizon_solver, "Horizon and controller step time vs time (thesis Figs 7.12, 7.13)"),
              (fig_landing_map, "Time to land over the initial relative positions (thesis Fig 7.11)"))


def write_fw_report(out_dir: Path, scenario: str, by_controller: dict, summary: dict, notes=()) -> Path:
    return write_report(out_dir, scenario, by_controller, summary, notes, figures=FW_FIGURES)
