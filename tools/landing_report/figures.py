"""Figures of landings drawn from LandingTrace records, as PNG bytes: the world-frame map of
both tracks, the relative track over the deck, the side view over the danger zone, the time
series and the controller's horizon and step times. Every axis is scaled to its data, the
start included; the warm-up (t < 0) is drawn dashed or shaded. One trace: coloured by the
supervisor's mode; several (a Monte Carlo): one thin line each."""
from __future__ import annotations

import math

import numpy as np

from matplotlib.ticker import MaxNLocator

from tools.landing_report.trace import WARMUP_MODE, LandingTrace, Scene
from tools.report.plots import _png, plt

MODE_COLOURS = {WARMUP_MODE: "#999999", "align": "#1f77b4", "descend": "#2ca02c", "pause": "#9467bd",
                "touchdown": "#000000", "abort": "#d62728", "hold": "#ff7f0e", "failed": "#8c0000"}
DRONE_COLOUR, PLATFORM_COLOUR = "#1f77b4", "#7f7f7f"
PLATFORM_SIZE = {"quad-boat": (6.0, 2.5), "fixedwing-car": (4.6, 1.9)}  # length, width (m) as drawn


def mode_colour(m: str) -> str:
    return MODE_COLOURS.get(m, "#17becf")


def nice_step(span: float, n: int = 6) -> float:
    """A round step (1, 2 or 5 times a power of ten) giving about n ticks over span."""
    raw = max(span, 1e-9) / n
    p = 10.0 ** math.floor(math.log10(raw))
    return next(m * p for m in (1, 2, 5, 10) if m * p >= raw)


def abort_retry_times(tr: LandingTrace) -> tuple[list, list]:
    """Times (s) of the aborts (transitions to "abort") and retries (to "align" after one)."""
    ab = [e.t for e in tr.events if e.kind == "mode" and e.mode == "abort"]
    re_ = [e.t for e in tr.events if e.kind == "mode" and e.mode == "align" and e.text.startswith("retry")]
    return ab, re_


def at(tr: LandingTrace, arr: np.ndarray, times) -> np.ndarray:
    """arr (n, k) interpolated at times (s)."""
    times = np.atleast_1d(np.asarray(times, float))
    return np.column_stack([np.interp(times, tr.t, arr[:, j]) for j in range(arr.shape[1])]).reshape(-1, arr.shape[1])


def _mode_line(ax, x, y, modes, lw=1.6, alpha=1.0):
    """x, y drawn in segments coloured by the mode of their first sample; returns the modes drawn."""
    seen = []
    if len(x) < 2:
        return seen
    cut = np.flatnonzero(modes[1:] != modes[:-1]) + 1
    for a, b in zip(np.r_[0, cut], np.r_[cut, len(x)]):
        m = str(modes[a])
        ax.plot(x[a:min(b + 1, len(x))], y[a:min(b + 1, len(x))], color=mode_colour(m), lw=lw, alpha=alpha,
                ls="--" if m == WARMUP_MODE else "-", solid_capstyle="butt")
        if m not in seen:
            seen.append(m)
    return seen


def _mode_legend(ax, modes, loc="best", extra=()):
    from matplotlib.lines import Line2D
    handles = [Line2D([], [], color=mode_colour(m), lw=2, ls="--" if m == WARMUP_MODE else "-",
                      label="warm-up" if m == WARMUP_MODE else m) for m in modes] + list(extra)
    if handles:
        ax.legend(handles=handles, fontsize=8, loc=loc, framealpha=0.8)


def _platform_outline(ax, centre, course, kind, **kw):
    length, width = PLATFORM_SIZE.get(kind, (5.0, 2.0))
    c, s = math.cos(course), math.sin(course)
    pts = np.array([[-0.5, -0.5], [0.35, -0.5], [0.5, 0.0], [0.35, 0.5], [-0.5, 0.5]]) * [length, width]
    xy = np.column_stack([centre[0] + c * pts[:, 0] - s * pts[:, 1], centre[1] + s * pts[:, 0] + c * pts[:, 1]])
    ax.fill(xy[:, 0], xy[:, 1], **kw)


def data_limits(*arrays, pad=0.06, min_span=1.0) -> tuple[float, float]:
    """(lo, hi) of every finite value of the arrays, widened to min_span and padded by pad of
    the span on each side: an axis scaled to its data."""
    v = np.concatenate([np.ravel(a) for a in arrays])
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (-1.0, 1.0)
    lo, hi = float(v.min()), float(v.max())
    span = max(hi - lo, min_span)
    mid = 0.5 * (lo + hi)
    return (mid - 0.5 * span * (1 + 2 * pad), mid + 0.5 * span * (1 + 2 * pad))


def stretched_map(xlim, ylim) -> bool:
    """A world map too long for one scale (the fixed-wing's runway): north is then stretched."""
    return (xlim[1] - xlim[0]) > 8 * (ylim[1] - ylim[0])


def equal_axes(ax, xlim, ylim) -> None:
    """Limits covering xlim and ylim at one metre per metre on both axes, the shorter range widened
    about its centre so that the data fill the axes box (instead of the box shrinking)."""
    fig = ax.figure
    pos = ax.get_position()
    box = (pos.height * fig.get_figheight()) / max(pos.width * fig.get_figwidth(), 1e-9)  # height / width
    (x0, x1), (y0, y1) = xlim, ylim
    if (y1 - y0) < box * (x1 - x0):
        c, h = 0.5 * (y0 + y1), 0.5 * box * (x1 - x0)
        y0, y1 = c - h, c + h
    else:
        c, h = 0.5 * (x0 + x1), 0.5 * (y1 - y0) / box
        x0, x1 = c - h, c + h
    ax.set(xlim=(x0, x1), ylim=(y0, y1))
    ax.set_aspect("equal", adjustable="box")


def world_map(tr: LandingTrace, scene: Scene) -> bytes | None:
    """Top-down map of both tracks in the world frame (None without world positions)."""
    D, P = tr.drone_enu, tr.platform_enu
    if not (np.isfinite(D[:, :2]).any() and np.isfinite(P[:, :2]).any()):
        return None
    xlim, ylim = data_limits(D[:, 0], P[:, 0]), data_limits(D[:, 1], P[:, 1], min_span=10.0)
    stretched = stretched_map(xlim, ylim)
    fig, ax = plt.subplots(figsize=(10, 5.2 if not stretched else 4.2))
    w = tr.t < 0
    last_w = int(np.flatnonzero(w)[-1]) + 1 if w.any() else 0
    for arr, col, name, lw in ((P, PLATFORM_COLOUR, scene.platform, 3.0), (D, DRONE_COLOUR, scene.drone, 1.6)):
        if last_w:
            ax.plot(arr[:last_w + 1, 0], arr[:last_w + 1, 1], ls="--", color=col, lw=lw, alpha=0.6)
        ax.plot(arr[last_w:, 0], arr[last_w:, 1], color=col, lw=lw, alpha=0.8 if col == DRONE_COLOUR else 0.5,
                label=f"{name} track" + (" (dashed: warm-up)" if last_w and col == DRONE_COLOUR else ""))
    # simultaneous positions every few seconds, joined: which drone point goes with which platform point
    step = nice_step(tr.t[-1] - tr.t[0], 7)
    for tk in np.arange(math.ceil(tr.t[0] / step) * step, tr.t[-1] + 1e-9, step):
        d, p = at(tr, D, tk)[0], at(tr, P, tk)[0]
        ax.plot([d[0], p[0]], [d[1], p[1]], ":", color="#555555", lw=0.7)
        ax.plot(*d[:2], ".", color=DRONE_COLOUR, ms=5)
        ax.plot(*p[:2], ".", color=PLATFORM_COLOUR, ms=5)
        ax.annotate(f"{tk:g} s", d[:2], textcoords="offset points", xytext=(3, 4), fontsize=7, color="#333333")
    ax.plot(*D[0, :2], "o", color=DRONE_COLOUR, ms=7, label=f"{scene.drone} at t = {tr.t[0]:g} s")
    if tr.t[0] < 0 <= tr.t[-1]:
        ax.plot(*at(tr, D, 0.0)[0, :2], "D", color="#1f77b4", mfc="white", ms=7, label="landing start (t = 0)")
    ab, re_ = abort_retry_times(tr)
    if ab:
        xy = at(tr, D, ab)
        ax.plot(xy[:, 0], xy[:, 1], "X", color=MODE_COLOURS["abort"], ms=10, label=f"abort ({len(ab)})")
    if re_:
        xy = at(tr, D, re_)
        ax.plot(xy[:, 0], xy[:, 1], "^", color=MODE_COLOURS["hold"], ms=9, label=f"retry ({len(re_)})")
    td = tr.touchdown
    if not stretched:  # to scale: a stretched axis would draw a bar
        _platform_outline(ax, P[-1] if td is None else td.platform_enu, float(tr.platform_course[-1]), scene.kind,
                          color=PLATFORM_COLOUR, alpha=0.45, zorder=2)
    if td is not None:
        ax.plot(*td.drone_enu[:2], "*", color="#2ca02c" if td.landed else "#d62728", ms=15, mec="k", zorder=5,
                label=f"touchdown at t = {td.t:.1f} s ({td.err_m:.2f} m from the centre)" if td.landed
                else f"contact at t = {td.t:.1f} s: not a landing")
    else:
        ax.plot(*D[-1, :2], "s", color="#d62728", ms=8, label=f"end at t = {tr.t[-1]:.1f} s: not landed")
    ax.set(xlabel="east (m)", ylabel="north (m)")
    if stretched:
        ax.set(xlim=xlim, ylim=ylim)
    else:
        equal_axes(ax, xlim, ylim)
    ax.set_title(f"World frame, top-down: {tr.label}" + ("  (north axis stretched)" if stretched else ""))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best", framealpha=0.85)
    return _png(fig)


def _deck_squares(ax, zone, labels=True):
    for r, ls, name in ((zone.dl, "-", f"landing area (±{zone.dl:g} m)"), (zone.ds, "--", f"descent area (±{zone.ds:g} m)")):
        if zone.shape == "square":
            ax.plot([-r, r, r, -r, -r], [-r, -r, r, r, -r], ls, color="k", lw=1, label=name if labels else None)
        else:
            a = np.linspace(0, 2 * np.pi, 121)
            ax.plot(r * np.cos(a), r * np.sin(a), ls, color="k", lw=1, label=name if labels else None)


def relative_track(traces: list[LandingTrace], scene: Scene) -> bytes:
    """dx vs dy over the deck: the whole approach, and a close-up of the descent area."""
    zone = scene.zone
    fig, axs = plt.subplots(1, 2, figsize=(11, 5))
    one = len(traces) == 1
    for k, ax in enumerate(axs):
        seen = []
        for tr in traces:
            x, y = tr.rel[:, 0], tr.rel[:, 1]
            if one:
                seen = _mode_line(ax, x, y, tr.mode)
            else:
                ax.plot(x, y, lw=0.7, alpha=0.6)
            ax.plot(x[0], y[0], "o", color="#444444", ms=4 if not one else 7)
            ab, _ = abort_retry_times(tr)
            if ab:
                xy = at(tr, tr.rel, ab)
                ax.plot(xy[:, 0], xy[:, 1], "X", color=MODE_COLOURS["abort"], ms=8)
            if tr.touchdown is not None:
                d = tr.touchdown.drone_enu - tr.touchdown.platform_enu
                ax.plot(d[0], d[1], "*", color="#2ca02c" if tr.touchdown.landed else "#d62728", ms=12 if one else 8,
                        mec="k", mew=0.5, zorder=5)
        _deck_squares(ax, zone, labels=k == 1)
        ax.plot(0, 0, "+", color="k", ms=10)
        if k == 0:
            xs = np.concatenate([t.rel[:, 0] for t in traces] + [[-zone.ds, zone.ds]])
            ys = np.concatenate([t.rel[:, 1] for t in traces] + [[-zone.ds, zone.ds]])
            xl, yl = data_limits(xs), data_limits(ys)
            if max(xl[1] - xl[0], yl[1] - yl[0]) > 3 * min(xl[1] - xl[0], yl[1] - yl[0]):
                ax.set(xlim=xl, ylim=yl, title="whole approach (o: start; axes not to scale)")
            else:
                ax.set(title="whole approach (o: start)")
                equal_axes(ax, xl, yl)
            ax.xaxis.set_major_locator(MaxNLocator(7))
            if one:
                _mode_legend(ax, seen)
        else:
            lim = 1.5 * zone.ds
            ax.set(xlim=(-lim, lim), ylim=(-lim, lim), title=f"over the {scene.deck} (*: touchdown, X: abort)")
            ax.set_aspect("equal")
            ax.legend(fontsize=8, loc="upper right")
        ax.set(xlabel=f"dx {scene.drone} - {scene.platform}, east (m)",
               ylabel=f"dy {scene.drone} - {scene.platform}, north (m)")
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"Relative track over the {scene.deck}"
                 + (f": {traces[0].label}" if one else f" ({len(traces)} runs)"))
    return _png(fig)


def side_x(tr: LandingTrace, scene: Scene) -> np.ndarray:
    if scene.side_axis == "dx":
        return tr.rel[:, 0]
    return np.asarray(scene.zone.radius(tr.rel[:, 0], tr.rel[:, 1]), float)


def side_view(traces: list[LandingTrace], scene: Scene) -> bytes:
    """Height above the deck or roof against the side axis, with the danger zone: the whole
    descent and a close-up over the zone. Red dots: samples inside the zone."""
    zone, signed = scene.zone, scene.side_axis == "dx"
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.6), gridspec_kw={"width_ratios": [1.4, 1]})
    one = len(traces) == 1
    xs = [side_x(t, scene) for t in traces]
    xlab = (f"dx {scene.drone} - {scene.platform} (m)" if signed else
            "horizontal distance max(|dx|, |dy|) (m)" if zone.shape == "square" else "horizontal distance (m)")
    for k, ax in enumerate(axs):
        if k == 0:
            xlim = data_limits(*xs, [0.0])
            if not signed:
                xlim = (0.0, xlim[1])
            ylim = (min(0.0, data_limits(*[t.rel[:, 2] for t in traces])[0]), data_limits(*[t.rel[:, 2] for t in traces],
                                                                                 [zone.hs])[1])
        else:
            xlim = (-1.6 * zone.ds, 1.6 * zone.ds) if signed else (0.0, 1.6 * zone.ds)
            ylim = (-0.2, 1.4 * zone.hs)
        g = np.linspace(xlim[0], xlim[1], 600)
        ax.fill_between(g, 0, np.maximum(zone.h_min(g, 0 * g), 0), color="#d62728", alpha=0.18,
                        label=f"danger zone (ds {zone.ds:g}, hs {zone.hs:g}, dl {zone.dl:g} m)"
                              + (" at dy = 0" if signed else ""))
        ax.axhline(0, color="k", lw=1)
        seen = []
        for tr, x in zip(traces, xs):
            h = tr.rel[:, 2]
            if one:
                seen = _mode_line(ax, x, h, tr.mode)
            else:
                ax.plot(x, h, lw=0.7, alpha=0.6)
            inside = (h < zone.h_min(tr.rel[:, 0], tr.rel[:, 1]) - 0.05) & (h > 0) & (tr.mode != "touchdown")
            if inside.any():
                ax.plot(x[inside], h[inside], ".", color="#d62728", ms=4)
            ax.plot(x[0], h[0], "o", color="#444444", ms=6 if one else 3)
            if tr.touchdown is not None:
                ax.plot(x[-1], h[-1], "*", color="#2ca02c" if tr.touchdown.landed else "#d62728", ms=12 if one else 7,
                        mec="k", mew=0.5, zorder=5)
        ax.set(xlim=xlim, ylim=ylim, xlabel=xlab, ylabel=f"height above the {scene.deck} (m)",
               title="whole descent (o: start)" if k == 0 else "over the danger zone")
        ax.grid(True, alpha=0.3)
        if k == 1:
            ax.legend(fontsize=8, loc="upper right")
        elif one:
            _mode_legend(ax, seen, loc="best")
    fig.suptitle("Side view of the descent" + (f": {traces[0].label}" if one else f" ({len(traces)} runs)"))
    return _png(fig)


def _shade_warmup(ax, traces, scene, label=True):
    t0 = min(float(t.t[0]) for t in traces)
    if t0 < 0:
        ax.axvspan(t0, 0.0, color="#bbbbbb", alpha=0.35, lw=0,
                   label="warm-up (estimators only, supervisor not engaged)" if label else None)


def time_series(traces: list[LandingTrace], scene: Scene) -> bytes:
    """dx, dy (truth solid, estimate dashed), height above the deck and relative vertical speed
    against time, the warm-up shaded; one trace adds a band of the supervisor's mode."""
    one = len(traces) == 1
    rows = 4 if one else 3
    fig, axs = plt.subplots(rows, 1, figsize=(10, 2.0 * rows + 1), sharex=True,
                            gridspec_kw={"height_ratios": [3, 3, 3, 0.6] if one else [3, 3, 3]})
    labels = [f"dx {scene.drone} - {scene.platform} (m)", f"dy {scene.drone} - {scene.platform} (m)",
              f"height above the {scene.deck} (m)"]
    for j in range(3):
        ax = axs[j]
        _shade_warmup(ax, traces, scene, label=j == 0)
        for tr in traces:
            ax.plot(tr.t, tr.rel[:, j], lw=1.3 if one else 0.7, color=DRONE_COLOUR if one else None,
                    alpha=1 if one else 0.6,
                    label=(("truth" if tr.truth else "autopilots' positions") if one and j == 0 else None))
            if one and j < 2 and np.isfinite(tr.est_rel[:, j]).any():
                ax.plot(tr.t, tr.est_rel[:, j], "--", lw=0.9, color="#ff7f0e", alpha=0.9,
                        label="estimate flown on" if j == 0 else None)
        if j < 2:
            for s in (-scene.zone.dl, scene.zone.dl):
                ax.axhline(s, color="k", ls=":", lw=0.8)
        else:
            ax.axhline(0, color="k", lw=0.8)
        if one:
            tr = traces[0]
            ab, re_ = abort_retry_times(tr)
            for ta in ab:
                ax.axvline(ta, color=MODE_COLOURS["abort"], lw=1, label="abort" if j == 0 and ta == ab[0] else None)
            for ta in re_:
                ax.axvline(ta, color=MODE_COLOURS["hold"], lw=1, ls="--",
                           label="retry" if j == 0 and ta == re_[0] else None)
            if tr.touchdown is not None:
                ax.axvline(tr.touchdown.t, color="k", lw=1, ls="-.", label="touchdown" if j == 0 else None)
        if one and traces[0].t[0] < 0 and traces[0].t[-1] >= 0:  # the warm-up drift, in numbers
            tr = traces[0]
            v0, v1 = tr.rel[0, j], tr.rel[int(np.searchsorted(tr.t, 0.0)), j]
            lo, hi = np.nanmin(tr.rel[:, j]), np.nanmax(tr.rel[:, j])
            low = 0.5 * (v0 + v1) < 0.5 * (lo + hi)  # the warm-up runs low: its label at the top, off the line
            ax.text(0.01, 0.94 if low else 0.06, f"warm-up: {v0:+.2f} → {v1:+.2f} m", transform=ax.transAxes,
                    fontsize=8, va="top" if low else "bottom", bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
        ax.set_ylabel(labels[j], fontsize=9)
        ax.grid(True, alpha=0.3)
    axs[0].legend(fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=5, frameon=False)
    if one:
        tr = traces[0]
        ax = axs[3]
        cut = np.flatnonzero(tr.mode[1:] != tr.mode[:-1]) + 1
        for a, b in zip(np.r_[0, cut], np.r_[cut, len(tr.t)]):
            t1 = tr.t[b] if b < len(tr.t) else tr.t[-1] + 0.015 * (tr.t[-1] - tr.t[0])  # the last: to the frame
            ax.axvspan(tr.t[a], t1, color=mode_colour(str(tr.mode[a])), lw=0)
            if t1 - tr.t[a] > 0.06 * (tr.t[-1] - tr.t[0]):
                ax.text(0.5 * (tr.t[a] + t1), 0.5, "warm-up" if tr.mode[a] == WARMUP_MODE else str(tr.mode[a]),
                        ha="center", va="center", fontsize=8, color="white")
        ax.set_yticks([])
        ax.set_ylabel("mode", fontsize=9)
    axs[-1].set_xlabel("time since the landing start (s)")
    t_lo, t_hi = min(t.t[0] for t in traces), max(t.t[-1] for t in traces)
    axs[0].set_xlim(t_lo, t_hi + 0.015 * (t_hi - t_lo))  # the touchdown line clear of the frame
    fig.suptitle("Relative position vs time" + (f": {traces[0].label}" if one else f" ({len(traces)} runs)"), y=1.0)
    fig.tight_layout()
    return _png(fig)


def solver_figure(traces: list[LandingTrace], scene: Scene) -> bytes | None:
    """The controller's horizon against time (where it varies; a fixed one is named in the
    title), and the distribution of its step times with p50 and p99 (None when no step time
    was recorded)."""
    ms = np.concatenate([t.solver_ms for t in traces])
    ms = ms[np.isfinite(ms)]
    if ms.size == 0:
        return None
    hs = np.concatenate([t.horizon for t in traces])
    hs = hs[np.isfinite(hs)]
    fixed_n = hs.size > 0 and np.ptp(hs) == 0  # a fixed horizon: a flat line tells nothing, its value goes in the title
    have_n = hs.size > 0 and not fixed_n
    if have_n:
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.8), gridspec_kw={"width_ratios": [1.5, 1]})
    else:  # no horizon (the PD) or a fixed one: the step times alone
        fig, a2 = plt.subplots(figsize=(6.5, 3.8))
    one = len(traces) == 1
    if have_n:
        for tr in traces[:20]:
            ok = np.isfinite(tr.horizon)
            a1.plot(tr.t[ok], tr.horizon[ok], lw=1.2 if one else 0.7, color=DRONE_COLOUR if one else None)
        _shade_warmup(a1, traces, scene)
        a1.set(xlabel="time since the landing start (s)", ylabel="horizon N (samples)",
               title="controller horizon" + ("" if one else f" (first {min(len(traces), 20)} runs)"))
        a1.grid(True, alpha=0.3)
    p50, p99 = np.percentile(ms, [50, 99])
    top = max(np.percentile(ms, 99.5) * 1.3, p99 * 1.1)
    bins = np.linspace(0, top, 40)
    a2.hist(np.minimum(ms, top), bins=bins, color="#1f77b4", alpha=0.8)
    for v, ls, name in ((p50, "-", "p50"), (p99, "--", "p99")):
        a2.axvline(v, color="k", ls=ls, lw=1, label=f"{name} {v:.1f} ms")
    a2.set_yscale("log")
    a2.set(xlabel="controller step (ms, wall clock; the last bin holds the slower ones)", ylabel="steps",
           title=f"step times ({ms.size} steps" + (f", fixed horizon N = {hs[0]:g})" if fixed_n else ")"))
    a2.legend(fontsize=8)
    a2.grid(True, alpha=0.3)
    return _png(fig)
