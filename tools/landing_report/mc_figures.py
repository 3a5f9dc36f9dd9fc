"""Monte Carlo figures drawn from RunOutcome records: the touchdown error, touchdown vertical
speed and time to land of each controller side by side, and the time to land over the start
positions."""
from __future__ import annotations

import numpy as np

from tools.landing_report.trace import LandingSection, Scene
from tools.report.plots import _png, plt


def distributions(sections: list[LandingSection], scene: Scene) -> bytes | None:
    """Box plots with every landed run as a dot, one box per controller, per quantity; the
    requirement drawn as a red line. None when no run landed."""
    qty = (("touchdown_err", "touchdown horizontal error (m)", scene.err_max, "max"),
           ("touchdown_vz", f"touchdown vertical speed rel. {scene.deck} (m/s)", scene.vz_min, "min"),
           ("touchdown_t", "time to land (s)", None, ""))
    data = {q: [np.array([getattr(o, q) for o in s.outcomes if o.landed and getattr(o, q) is not None], float)
                for s in sections] for q, *_ in qty}
    if not any(v.size for v in data["touchdown_t"]):
        return None
    fig, axs = plt.subplots(1, 3, figsize=(13, 4.4))
    rng = np.random.default_rng(0)  # jitter only: the dots' horizontal spread
    names = [f"{s.name}\n{int(sum(o.landed for o in s.outcomes))}/{len(s.outcomes)} landed" for s in sections]
    for ax, (q, label, req, kind) in zip(axs, qty):
        vals = data[q]
        pos = np.arange(1, len(vals) + 1)
        ok = [i for i, v in enumerate(vals) if v.size]
        if ok:
            ax.boxplot([vals[i] for i in ok], positions=pos[ok], widths=0.5, showfliers=False,
                       medianprops={"color": "k"})
        for i, v in enumerate(vals):
            ax.plot(pos[i] + rng.uniform(-0.18, 0.18, v.size), v, ".", ms=4, alpha=0.55, color=f"C{i}")
        if req is not None:
            ax.axhline(req, color="#d62728", lw=1.2, ls="--", label=f"requirement: {kind} {req:.3g}")
            ax.legend(fontsize=8, loc="lower right" if kind == "min" else "upper right")
        ax.set_xticks(pos, names, fontsize=8)
        ax.set_xlim(0.4, len(vals) + 0.6)
        ax.set_ylabel(label)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle("Distributions over the landed runs (box: quartiles and median, whiskers 1.5 IQR; dots: runs)")
    fig.tight_layout()
    return _png(fig)


def start_map(section: LandingSection, scene: Scene) -> bytes | None:
    """Time to land over the start offsets (None for fewer than 2 runs: one dot says nothing)."""
    outs = section.outcomes
    if len(outs) < 2:
        return None
    x = np.array([o.start[0] for o in outs], float)
    y = np.array([o.start[1] for o in outs], float)
    t = np.array([np.nan if o.touchdown_t is None else o.touchdown_t for o in outs], float)
    ok = np.isfinite(t)
    retried = np.array([o.aborts > 0 for o in outs])
    equal = scene.kind == "quad-boat"
    fig, ax = plt.subplots(figsize=(7.5, 6) if equal else (9, 4.5))
    if ok.any():
        sc = ax.scatter(x[ok], y[ok], c=t[ok], cmap="viridis", s=28, zorder=3)
        fig.colorbar(sc, ax=ax, label="time to land (s)", shrink=0.8, fraction=0.05)
    if (retried & ok).any():
        ax.scatter(x[retried & ok], y[retried & ok], facecolors="none", edgecolors="#ff7f0e", s=90, lw=1.5,
                   label="landed after a retry", zorder=4)
    if (~ok).any():
        ax.scatter(x[~ok], y[~ok], marker="x", color="#d62728", s=50, label="not landed", zorder=4)
    ax.plot(0, 0, marker=">", color="k", ms=11, ls="none", label=f"{scene.platform} (heading east)")
    ax.set(xlabel="start dx (m)", ylabel="start dy (m)",
           title=f"{section.name}: time to land over the start positions ({len(outs)} runs)")
    if equal:
        ax.set_aspect("equal", adjustable="box")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best", framealpha=0.8)
    return _png(fig)
