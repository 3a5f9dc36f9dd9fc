"""Report figures as PNG bytes (matplotlib, headless Agg backend).

Each function takes a list of (label, Evaluated) - the solution first, then the optional
reference - and draws them on the same axes: the solution coloured by status, the reference in
grey.
"""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")  # headless: reports are made on servers and in CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tools.report.posfile import STATUS_NAMES  # noqa: E402

# RTKLIB rtkplot's colours, which users already know: fix green, float orange, single red.
STATUS_COLOURS = {1: "#00aa00", 2: "#ff9900", 3: "#cc00cc", 4: "#0000ff", 5: "#ff0000", 6: "#00aaaa"}
REF_COLOUR = "#555555"


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _t0(series) -> float:
    return min(ev.errors["t_gpst_s"].iloc[0] for _, ev in series)


def _robust_limit(v: np.ndarray) -> float | None:
    """A y half-range that keeps the bulk readable when a few float/single epochs are far off,
    or None when the full range is fine."""
    a = np.abs(v[np.isfinite(v)])
    if len(a) == 0:
        return None
    bulk = float(np.percentile(a, 90))
    if bulk > 0 and a.max() > 20 * bulk:
        return 5.0 * bulk
    return None


def enu_vs_time(series) -> bytes:
    """E/N/U error [m] vs time, solution coloured by status, reference as a grey line. Epochs
    beyond a robust range are drawn as triangles on the edge (and counted) rather than hidden."""
    t0 = _t0(series)
    fig, axes = plt.subplots(3, 1, figsize=(10, 7.5), sharex=True)
    for ax, col, name in zip(axes, ("e_m", "n_m", "u_m"), ("East", "North", "Up")):
        lim = _robust_limit(np.concatenate([ev.errors[col].to_numpy() for _, ev in series]))
        off = 0
        for k, (label, ev) in enumerate(series):
            df = ev.errors
            t = df["t_gpst_s"].to_numpy() - t0
            v = df[col].to_numpy()
            if k == 0:
                q = df["status"].to_numpy()
                for s in sorted(set(q.tolist())):
                    m = q == s
                    vin = v if lim is None else np.clip(v, -lim, lim)
                    inside = m if lim is None else m & (np.abs(v) <= lim)
                    ax.plot(t[inside], vin[inside], ".", ms=3, color=STATUS_COLOURS[s],
                            label=STATUS_NAMES[s])
                    if lim is not None:
                        for sign, mk in ((1, "^"), (-1, "v")):
                            o = m & (sign * v > lim)
                            ax.plot(t[o], np.full(o.sum(), sign * lim), mk, ms=4, color=STATUS_COLOURS[s])
            else:
                ax.plot(t, v, "-", lw=0.8, color=REF_COLOUR, label=label)
            if lim is not None:
                off += int(np.sum(np.abs(v) > lim))
        if lim is not None:
            ax.set_ylim(-lim * 1.05, lim * 1.05)
            ax.text(0.01, 0.95, f"{off} value(s) beyond +/-{lim:.3g} m shown on the edge",
                    transform=ax.transAxes, fontsize=7, va="top")
        ax.set_ylabel(f"{name} error [m]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=4)
    axes[-1].set_xlabel("time since first epoch [s]")
    fig.suptitle("ENU error vs time")
    return _png(fig)


def _circle(ax, r, style, colour, label):
    a = np.linspace(0, 2 * np.pi, 181)
    ax.plot(r * np.cos(a), r * np.sin(a), style, color=colour, lw=1.2, label=label)


def horizontal(series) -> bytes:
    """North vs east error [m] with CEP50/CEP95 circles of every series."""
    fig, ax = plt.subplots(figsize=(7, 7))
    for k, (label, ev) in enumerate(series):
        df, st = ev.errors, ev.stats.overall
        if k == 0:
            q = df["status"].to_numpy()
            for s in sorted(set(q.tolist())):
                m = q == s
                ax.plot(df["e_m"].to_numpy()[m], df["n_m"].to_numpy()[m], ".", ms=3,
                        color=STATUS_COLOURS[s], label=STATUS_NAMES[s])
            _circle(ax, st.cep50_h_m, "-", "k", f"{label} CEP50 {st.cep50_h_m:.4g} m")
            _circle(ax, st.cep95_h_m, "--", "k", f"{label} CEP95 {st.cep95_h_m:.4g} m")
        else:
            ax.plot(df["e_m"], df["n_m"], "x", ms=3, color=REF_COLOUR, alpha=0.6, label=label)
            _circle(ax, st.cep50_h_m, "-", REF_COLOUR, f"{label} CEP50 {st.cep50_h_m:.4g} m")
            _circle(ax, st.cep95_h_m, "--", REF_COLOUR, f"{label} CEP95 {st.cep95_h_m:.4g} m")
    # View the CEP95 circles; far outliers would shrink them to a dot. Say what is off-view.
    lim = 2.0 * max(ev.stats.overall.cep95_h_m for _, ev in series)
    outside = sum(int(np.sum((np.abs(ev.errors["e_m"]) > lim) | (np.abs(ev.errors["n_m"]) > lim)))
                  for _, ev in series)
    if lim > 0 and outside:
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
    else:
        ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("East error [m]")
    ax.set_ylabel("North error [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title("Horizontal error (all epochs)" +
                 (f"; {outside} epoch(s) beyond the view of 2 x CEP95" if lim > 0 and outside else ""))
    return _png(fig)


def error_cdf(series) -> bytes:
    """Empirical CDF of the horizontal and 3-D error magnitudes [m], log x axis."""
    fig, ax = plt.subplots(figsize=(8, 5))
    for k, (label, ev) in enumerate(series):
        colour = "C0" if k == 0 else REF_COLOUR
        for col, style, name in (("h_m", "-", "horizontal"), ("d3_m", "--", "3-D")):
            v = np.sort(ev.errors[col].to_numpy())
            p = np.arange(1, len(v) + 1) / len(v)
            ax.step(np.maximum(v, 1e-6), p, style, where="post", color=colour, label=f"{label} {name}")
    ax.set_xscale("log")
    ax.axhline(0.5, color="k", lw=0.5, alpha=0.5)
    ax.axhline(0.95, color="k", lw=0.5, alpha=0.5)
    ax.set_xlabel("error [m]")
    ax.set_ylabel("fraction of epochs")
    ax.set_ylim(0, 1.01)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Error CDF")
    return _png(fig)


def sats_and_ratio(series) -> bytes:
    """Satellites used and ambiguity-resolution ratio vs time."""
    t0 = _t0(series)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
    for k, (label, ev) in enumerate(series):
        df = ev.errors
        colour = "C0" if k == 0 else REF_COLOUR
        style = "-" if k == 0 else "--"
        t = df["t_gpst_s"] - t0
        a1.step(t, df["ns"], style, where="post", color=colour, lw=1, label=label)
        a2.plot(t, df["ratio"], style, color=colour, lw=1, label=label)
    a1.set_ylabel("satellites used")
    a2.set_ylabel("AR ratio")
    a2.set_xlabel("time since first epoch [s]")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8, loc="upper right")
    fig.suptitle("Satellites and AR ratio")
    return _png(fig)


def all_figures(series) -> list[tuple[str, bytes]]:
    """(caption, PNG bytes) of every report figure."""
    return [("E/N/U error vs time, coloured by solution status", enu_vs_time(series)),
            ("Horizontal error with CEP50/CEP95 circles", horizontal(series)),
            ("Cumulative distribution of horizontal and 3-D errors", error_cdf(series)),
            ("Satellites used and ambiguity ratio", sats_and_ratio(series))]
