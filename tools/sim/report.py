"""Plots of a set of landings (thesis Figs 6.6-6.9 and 7.11 style) on one HTML
page with embedded PNGs. Truth values throughout (what really happened)."""
from __future__ import annotations

import base64
import html
import io
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tools.sim.controllers import EVAL_ZONE  # noqa: E402
from tools.sim.engine import RunResult  # noqa: E402

MAX_TRACES = 60  # more lines only blur the figure


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def fig_h_vs_distance(results: list[RunResult], title: str) -> str:
    fig, ax = plt.subplots(figsize=(6.5, 4))
    r = np.linspace(0, 6, 300)
    bound = np.maximum(EVAL_ZONE.h_min(r, 0 * r), 0)
    ax.fill_between(r, 0, bound, color="tab:red", alpha=0.2, label="danger zone (ds 2, hs 4, dl 0.5 m)")
    for res in results[:MAX_TRACES]:
        tr = res.trace
        ax.plot(EVAL_ZONE.radius(tr["dx"], tr["dy"]), tr["h_rel"], lw=0.8, alpha=0.7)
    ax.set(xlim=(0, 6), ylim=(0, 12), xlabel="horizontal distance max(|dx|,|dy|) (m)", ylabel="h above deck (m)",
           title=title)
    ax.legend(loc="upper right", fontsize=8)
    return _png(fig)


def fig_dxdy(results: list[RunResult], title: str) -> str:
    fig, axs = plt.subplots(2, 1, figsize=(6.5, 4.5), sharex=True)
    for res in results[:MAX_TRACES]:
        tr = res.trace
        t = tr["t"] - tr["t"][0]
        axs[0].plot(t, tr["dx"], lw=0.8)
        axs[1].plot(t, tr["dy"], lw=0.8)
    for ax, n in zip(axs, ("dx", "dy")):
        ax.axhline(0.5, color="k", ls=":", lw=0.8)
        ax.axhline(-0.5, color="k", ls=":", lw=0.8)
        ax.set_ylabel(f"{n} drone - boat (m)")
    axs[1].set_xlabel("time (s)")
    axs[0].set_title(title)
    return _png(fig)


def fig_horizon_solver(results: list[RunResult], title: str) -> str:
    fig, ax = plt.subplots(figsize=(6.5, 3.5))
    ax2 = ax.twinx()
    for res in results[:min(10, MAX_TRACES)]:
        tr = res.trace
        t = tr["t"] - tr["t"][0]
        ax.plot(t, tr["horizon"], lw=1.0)
        ax2.plot(t, tr["solver_ms"], lw=0.6, ls="--", alpha=0.7)
    ax.set(xlabel="time (s)", ylabel="horizon N (samples, solid)", title=title)
    ms = np.concatenate([r.trace["solver_ms"] for r in results[:10]])
    ms = ms[np.isfinite(ms)]
    if ms.size:  # the first call of a process may include numba compilation: keep the axis readable
        ax2.set_ylim(0, 1.5 * np.percentile(ms, 99) if ms.size > 20 else 1.2 * ms.max())
    ax2.set_ylabel("controller step (ms, dashed)")
    return _png(fig)


def fig_landing_map(results: list[RunResult], title: str, other: str = "boat (heading east)",
                    equal_aspect: bool = True) -> str:
    """Time to land over the initial relative positions; `other` labels the landing platform."""
    fig, ax = plt.subplots(figsize=(5.5, 5) if equal_aspect else (6, 4.5))
    x = np.array([r.start.dx for r in results])
    y = np.array([r.start.dy for r in results])
    t = np.array([np.nan if r.touchdown_t is None else r.touchdown_t for r in results])
    ok = np.isfinite(t)
    sc = ax.scatter(x[ok], y[ok], c=t[ok], cmap="viridis", s=25)
    retry = np.array([r.aborts > 0 for r in results])
    ax.scatter(x[retry & ok], y[retry & ok], facecolors="none", edgecolors="tab:orange", s=70, label="retried")
    ax.scatter(x[~ok], y[~ok], marker="x", color="tab:red", s=40, label="not landed")
    ax.plot(0, 0, marker=">", color="k", ms=10, label=other)
    if ok.any():
        fig.colorbar(sc, ax=ax, label="time to land (s)")
    ax.set(xlabel="initial dx (m)", ylabel="initial dy (m)", title=title)
    if equal_aspect:
        ax.set_aspect("equal")
    ax.legend(fontsize=8, loc="best", framealpha=0.6)
    return _png(fig)


fig_landing_map.every_run = True


QUAD_FIGURES = ((fig_h_vs_distance, "Height above the deck vs horizontal distance, with the danger zone"),
                (fig_dxdy, "Relative position vs time (thesis Fig 6.7)"),
                (fig_horizon_solver, "Horizon and controller step time vs time (thesis Fig 6.9)"),
                (fig_landing_map, "Time to land over the initial relative positions"))


def write_report(out_dir: Path, scenario: str, by_controller: dict, summary: dict, notes: list[str] = (),
                 figures=None) -> Path:
    """index.html with one section per controller; returns its path. figures: (fig(results, title) ->
    base64 PNG, caption) pairs drawn for each controller (default: the quad-boat figures)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    parts = [f"<html><head><meta charset='utf-8'><title>coopland sim: {html.escape(scenario)}</title></head>"
             f"<body style='font-family:sans-serif'><h1>Landing simulation: {html.escape(scenario)}</h1>"]
    for n in notes:
        parts.append(f"<p>{html.escape(n)}</p>")
    for name, results in by_controller.items():
        recorded = [r for r in results if "dx" in r.trace]   # campaigns keep the traces of the first runs
        lab = f"{name} ({len(results)} runs)"
        parts.append(f"<h2>{html.escape(lab)}</h2><pre>{html.escape(json.dumps(summary[name], indent=1))}</pre>")
        if not recorded:
            continue
        for fn, cap in figures or QUAD_FIGURES:
            # the map needs no traces: it shows every run of a campaign, not only the recorded ones
            runs = results if getattr(fn, "every_run", False) else recorded
            parts.append(f"<h3>{html.escape(cap)}</h3><img src='data:image/png;base64,{fn(runs, lab)}'/>")
    parts.append("</body></html>")
    path = out_dir / "index.html"
    path.write_text("\n".join(parts), encoding="utf-8")
    return path
