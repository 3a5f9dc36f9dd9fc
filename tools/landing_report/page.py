"""The landing page (``index.html`` of ``coopland demo`` / ``coopland sim``): one self-contained
HTML file (inline CSS and script, figures as base64 PNG, the replay as inline SVG; no network
access) drawn from LandingSection records (tools.landing_report.trace). A function of the list
of runs only, so any runner (the serial Monte Carlo, a cluster campaign read back from
runs.jsonl, a flight log) can call it."""
from __future__ import annotations

import datetime as _dt
from html import escape
from pathlib import Path

from tools.landing_report import figures as F
from tools.landing_report.mc_figures import distributions, start_map
from tools.landing_report.replay import replay_html, replay_picker, replay_script
from tools.landing_report.tables import (abort_table, events_table, summary_table, violation_tol, worst_runs,
                                         worst_table)
from tools.landing_report.trace import LandingSection, Scene
from tools.report.html import _CSS, figure_html

MAX_TRACES = 60   # more lines only blur a figure
MAX_REPLAYS = 6   # replays per controller of a Monte Carlo (the worst recorded runs)

_EXTRA_CSS = """
body{max-width:1200px}
nav{font-size:90%;margin:0 0 1em} nav a{margin-right:1em}
table.summary td{min-width:9em}
code.cmd{user-select:all;font-size:88%}
tr.cmd td{border-top:none;background:#fafafa}
td.ex{font-size:85%;color:#555}
.note{color:#555;font-size:92%}
.replay{border:1px solid #ccc;padding:6px 8px;margin:0.5em 0 1.5em;background:#fff}
.replay-controls{font-size:90%;margin-top:4px}
figure img{max-width:100%}
"""


def _anchor(name: str) -> str:
    return "c-" + "".join(ch if ch.isalnum() else "-" for ch in name)


def _fig(caption: str, png) -> str:
    return figure_html(caption, png) if png is not None else ""


def _traced(sec: LandingSection) -> list:
    return [t.checked() for t in sec.traces[:MAX_TRACES]]


def _replay_choice(sec: LandingSection, scene: Scene, traces: list) -> list:
    """The traces to replay: the worst recorded runs (by the worst-runs ranking), else the first."""
    by_label = {t.label: t for t in traces}
    picked = []
    for o, why in worst_runs(sec.outcomes, scene, violation_tol([sec])):
        lab = run_label(sec.name, o.k, o.seed)
        if lab in by_label and all(p is not by_label[lab] for p, _ in picked):
            picked.append((by_label[lab], "; ".join(why)))
    if not picked and traces:
        picked.append((traces[0], "first run"))
    return picked[:MAX_REPLAYS]


def run_label(controller: str, k, seed) -> str:
    """How a run is named on the page (and LandingTrace.label of a Monte Carlo run)."""
    return f"{controller} run {k}" if k is not None else f"{controller} seed {seed}"


def _single_section(sec: LandingSection, scene: Scene, key: str) -> list[str]:
    tr = _traced(sec)
    if not tr:
        return ["<p>No trace recorded for this landing.</p>"]
    t = tr[0]
    out = [f"<h3>Replay: {escape(t.label)}</h3><p class='note'>Drag the slider or press play; the drone's colour is the "
           "supervisor's mode. The tick box switches the relative view to a close-up over the "
           f"{scene.deck}.</p>", replay_html(t, scene, f"{key}-0")]
    out.append("<h3>Supervisor events</h3>" + events_table(t))
    out.append(_fig("Top-down map of both tracks in the world frame: dotted lines join simultaneous positions "
                    "(labelled with the time since the landing start); X: abort, triangle: retry, star: touchdown",
                    F.world_map(t, scene)))
    out.append(_fig("The drone's track relative to the platform, seen from above, coloured by the supervisor's mode",
                    F.relative_track(tr, scene)))
    out.append(_fig("Side view of the descent with the danger zone (the drone must stay above the red area outside "
                    "the landing area)", F.side_view(tr, scene)))
    out.append(_warmup_note(scene, t))
    solid = "the autopilots' reported positions" if not t.truth else "truth"
    out.append(_fig(f"Relative position, height and mode against time ({solid} solid, the estimate the controller "
                    "flew on dashed; dotted lines: the landing area)", F.time_series(tr, scene)))
    out.append(_fig("Controller horizon and step times", F.solver_figure(tr, scene)))
    return out


def _warmup_note(scene: Scene, t) -> str:
    if not scene.warmup_note or t.t[0] >= 0:
        return ""
    return f"<p class='note'>{escape(scene.warmup_note)}</p>"


def _mc_section(sec: LandingSection, scene: Scene, key: str) -> list[str]:
    tr = _traced(sec)
    n, shown = len(sec.outcomes), len(tr)
    out = []
    wt = worst_table(sec, scene, violation_tol([sec]))
    if wt:
        out.append("<h3>Runs worth a look</h3><p class='note'>Each command repeats that run alone, with the same "
                   "seed and hence the same outcome, and writes its own page with a replay"
                   + (f" ({escape(scene.repeat_hint)})" if scene.repeat_hint else "") + ".</p>" + wt)
    picks = _replay_choice(sec, scene, tr)
    if picks:
        group = f"{key}-replays"
        keys = [(f"{key}-r{i}", f"{p.label} ({why})") for i, (p, why) in enumerate(picks)]
        out.append("<h3>Replay</h3>" + (replay_picker(group, keys) if len(picks) > 1 else
                                        f"<p>{escape(keys[0][1])}</p>"))
        out += [replay_html(p, scene, k, group=group, hidden=i > 0) for i, ((p, _), (k, _)) in
                enumerate(zip(picks, keys))]
        out.append(_fig(f"Top-down map of both tracks in the world frame, {picks[0][0].label}: dotted lines join "
                        "simultaneous positions; X: abort, triangle: retry, star: touchdown",
                        F.world_map(picks[0][0], scene)))
    if not tr:
        out.append(f"<p>No traces recorded for {escape(sec.name)}: only the tables and distributions.</p>")
    else:
        cap = f" ({shown} of {n} runs drawn)" if shown < n else ""
        out.append(_fig("Relative tracks over the platform" + cap, F.relative_track(tr, scene)))
        out.append(_fig("Side view of the descents with the danger zone" + cap, F.side_view(tr, scene)))
        out.append(_warmup_note(scene, tr[0]))
        out.append(_fig("Relative position and height against time" + cap, F.time_series(tr, scene)))
        out.append(_fig("Controller horizon and step times" + cap, F.solver_figure(tr, scene)))
    out.append(_fig("Time to land over the start positions", start_map(sec, scene)))
    return out


def landing_page(scene: Scene, sections: list[LandingSection], generator: str = "coopland") -> str:
    """The page's HTML. One landing per section: its replay, events and figures; more (a Monte
    Carlo): distributions side by side, the worst runs with the commands repeating them,
    replays of the worst recorded ones and the figures of up to MAX_TRACES runs."""
    single = all(len(s.outcomes) <= 1 for s in sections)
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{escape(scene.title)}</title>"
             f"<style>{_CSS}{_EXTRA_CSS}</style></head><body>", f"<h1>{escape(scene.title)}</h1>",
             f"<p class='note'>Generated {now} by <code>{escape(generator)}</code>. Positions in metres in a local "
             f"east-north-up frame; dx, dy: {escape(scene.drone)} minus {escape(scene.platform)}; times in seconds "
             "since the landing start (the supervisor taking over).</p>"]
    parts += [f"<p>{escape(n)}</p>" for n in scene.notes]
    for s in sections:
        parts += [f"<p>{escape(n)}</p>" for n in s.notes]
    if len(sections) > 1:
        parts.append("<nav>" + " ".join(f"<a href='#{_anchor(s.name)}'>{escape(s.name)}</a>" for s in sections)
                     + "</nav>")
    parts.append("<h2>Summary</h2>" + summary_table(sections, scene))
    parts.append("<h2>Aborts</h2>" + abort_table(sections))
    if not single:
        parts.append("<h2>Distributions</h2>" + _fig("Touchdown error, touchdown vertical speed and time to land "
                                                    "per controller", distributions(sections, scene)))
    for i, s in enumerate(sections):
        parts.append(f"<h2 id='{_anchor(s.name)}'>{escape(s.name)}"
                     + (f" ({len(s.outcomes)} runs)" if not single else "") + "</h2>")
        parts += (_single_section if len(s.outcomes) <= 1 else _mc_section)(s, scene, f"s{i}")
    parts.append(replay_script())
    parts.append("</body></html>")
    return "\n".join(p for p in parts if p)


def write_landing_page(path, scene: Scene, sections: list[LandingSection], generator: str = "coopland") -> Path:
    """Write landing_page(...) to path (its folder made if missing); returns the path."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(landing_page(scene, sections, generator), encoding="utf-8")
    except OSError as exc:
        raise OSError(f"{path}: cannot write the landing page ({exc.strerror or exc})") from exc
    return path
