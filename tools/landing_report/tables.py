"""The landing page's tables: the summary per controller (with units), the abort reasons, a
single landing's supervisor events and the worst runs of a Monte Carlo with the command that
repeats each."""
from __future__ import annotations

import re
from html import escape

import numpy as np

from tools.landing_report.trace import LandingSection, LandingTrace, RunOutcome, Scene
from tools.report.html import _f, _pct

MAX_EVENTS_LISTED = 60
WORST_PER_CRITERION = 3
MAX_WORST = 12


def _get(s: dict, k: str):
    return s.get(k)


def _of(n, m) -> str:
    return "&ndash;" if n is None or m is None else f"{n} / {m}"


def _times(sec: LandingSection) -> np.ndarray:
    return np.array([o.touchdown_t for o in sec.outcomes if o.landed and o.touchdown_t is not None], float)


def _times_of(v) -> str:
    """A factor as "12.3×" (a dash when unknown)."""
    return _f(v) if v is None else f"{_f(v)}&times;"


def _time_cell(sec: LandingSection) -> str:
    t = _times(sec)
    if t.size == 0:
        return "&ndash;"
    if t.size == 1:
        return _f(float(t[0]), "s")
    return f"{_f(float(np.median(t)), 's')} (max {_f(float(t.max()), 's')})"


def _rows(scene: Scene, single: bool, tol: float) -> list:
    """(label, cell(summary, section)) of the summary table; single: one landing (values, not extremes)."""
    lo, hi = ("", "") if single else (" (lowest)", " (largest)")
    rows = [
        ("runs", lambda s, c: _f(_get(s, "runs"))),
        ("landed", lambda s, c: _of(_get(s, "landed"), _get(s, "runs"))),
        ("landed on the first attempt", lambda s, c: _pct(_get(s, "first_attempt_rate"))),
        ("aborts / retries", lambda s, c: _of(_get(s, "aborts"), _get(s, "retries"))),
        ("not landed", lambda s, c: _f(_get(s, "failures"))),
        (f"safety violations (deeper than {tol:g} m into the danger zone)",
         lambda s, c: _f(_get(s, "safety_violations"))),
        ("deepest entry into the danger zone (&le; 0: never entered)", lambda s, c: _f(_get(s, "max_violation_m"), "m")),
        ("least height above the danger zone's bound", lambda s, c: _f(_get(s, "min_safety_margin_m"), "m")),
        (f"touchdown vertical speed relative to the {scene.deck}{lo}",
         lambda s, c: _f(_get(s, "touchdown_vz_min_mps"), "m/s")),
        (f"&nbsp;&nbsp;meeting &ge; {scene.vz_min:.3g} m/s",
         lambda s, c: _of(_get(s, "touchdown_vz_ok"), _get(s, "landed"))),
        (f"touchdown horizontal error{hi}", lambda s, c: _f(_get(s, "touchdown_err_max_m"), "m")),
        (f"&nbsp;&nbsp;meeting &le; {scene.err_max:g} m",
         lambda s, c: _of(_get(s, "touchdown_err_ok"), _get(s, "landed"))),
        ("time to land" + ("" if single else " (median)"), lambda s, c: _time_cell(c)),
        ("controller step p50 / p99 (wall clock)",
         lambda s, c: f"{_f(_get(s, 'solver_ms_p50'), 'ms')} / {_f(_get(s, 'solver_ms_p99'), 'ms')}"),
        ("controller step p50 / p99 (CPU time)",
         lambda s, c: f"{_f(_get(s, 'solver_cpu_ms_p50'), 'ms')} / {_f(_get(s, 'solver_cpu_ms_p99'), 'ms')}"),
        ("real-time factor (simulated s per wall-clock s / per CPU s)",
         lambda s, c: f"{_times_of(_get(s, 'realtime_factor'))} / {_times_of(_get(s, 'cpu_realtime_factor'))}"),
        ("descents paused / climb samples",
         lambda s, c: _of(_get(s, "paused_runs"), _get(s, "climb_samples"))),
        ("GNSS epochs", lambda s, c: ", ".join(f"{escape(str(k))} {v}" for k, v in (_get(s, "gnss_epochs") or {}).items()
                                               if v) or "&ndash;"),
    ]
    if scene.kind == "fixedwing-car":
        rows[10:10] = [(f"&nbsp;&nbsp;touchdown constraint w &ge; v0&middot;&gamma;_td met",
                      lambda s, c: _of(_get(s, "touchdown_constraint_met"), _get(s, "landed"))),
                     (f"touchdown flight-path angle{lo}", lambda s, c: _f(_get(s, "touchdown_gamma_min_deg"), "deg"))]
        rows += [("crashes (roof contact outside the landing area)", lambda s, c: _f(_get(s, "crashes"))),
                 ("runway violations / runway used (max)",
                  lambda s, c: f"{_f(_get(s, 'runway_violations'))} / {_f(_get(s, 'runway_used_m_max'), 'm')}"),
                 ("car offset from the centre line (max)", lambda s, c: _f(_get(s, "car_offset_m_max"), "m")),
                 ("plant", lambda s, c: escape(", ".join(_get(s, "plant") or [])) or "&ndash;")]
    return rows


# The summary keys of a flight (Scene.flight: tools.fly.report fills them) beyond summarize's
FLIGHT_KEYS = ("result", "reason", "attempts", "touchdown_source", "touchdown_truth", "time_to_cut_s",
               "cut_radius_m", "steps", "overruns", "missed_ticks", "stalls", "step_ms_p50", "step_ms_p99",
               "step_ms_max", "refused_messages", "ekf_rejected", "estimate_not_finite", "rel_sigma_max_m",
               "drag_fit_per_s", "model_drag_per_s", "log_problems", "gnss_epochs", "min_safety_margin_m")
EST = "EKF estimate, not truth"


def _flight_rows(scene: Scene) -> list:
    """The summary rows of one flight: its outcome, the touchdown as the EKF saw it, timing,
    refusals and the drag fit (FLIGHT_KEYS)."""
    def drag(s, c):
        fit = _get(s, "drag_fit_per_s") or {}
        txt = " / ".join(f"{_f(fit.get(k), '1/s', digits=3)}" for k in ("forward", "left"))
        return f"{txt} (model {_f(_get(s, 'model_drag_per_s'), '1/s', digits=3)})" if fit else \
            f"&ndash; (flown too slowly or too short; model {_f(_get(s, 'model_drag_per_s'), '1/s', digits=3)})"
    return [
        ("outcome",
         lambda s, c: escape(f"{_get(s, 'result')}: {_get(s, 'reason')}") if _get(s, "result") else "&ndash;"),
        ("landed", lambda s, c: _of(_get(s, "landed"), _get(s, "runs"))),
        ("attempts; aborts / retries",
         lambda s, c: f"{_f(_get(s, 'attempts'))}; {_of(_get(s, 'aborts'), _get(s, 'retries'))}"),
        (f"touchdown vertical speed relative to the {scene.deck} ({EST})",
         lambda s, c: _f(_get(s, "touchdown_vz_min_mps"), "m/s")),
        (f"&nbsp;&nbsp;meeting &ge; {scene.vz_min:.3g} m/s",
         lambda s, c: _of(_get(s, "touchdown_vz_ok"), _get(s, "landed"))),
        (f"touchdown horizontal error ({EST})", lambda s, c: _f(_get(s, "touchdown_err_max_m"), "m")),
        (f"&nbsp;&nbsp;meeting &le; {scene.err_max:g} m",
         lambda s, c: _of(_get(s, "touchdown_err_ok"), _get(s, "landed"))),
        ("touchdown told by", lambda s, c: escape(str(_get(s, "touchdown_source") or "")) or "&ndash;"),
        ("touchdown error / vertical speed (simulator truth, where the log has it)",
         lambda s, c: f"{_f((_get(s, 'touchdown_truth') or {}).get('err_m'), 'm')} / "
                      f"{_f((_get(s, 'touchdown_truth') or {}).get('vz_mps'), 'm/s')}"),
        ("time to land (engaged to contact with the deck, estimate)", lambda s, c: _time_cell(c)),
        ("motor cut-off: time / radius", lambda s, c: f"{_f(_get(s, 'time_to_cut_s'), 's')} / "
                                                      f"{_f(_get(s, 'cut_radius_m'), 'm', digits=3)}"),
        (f"least height above the danger zone's bound ({EST})", lambda s, c: _f(_get(s, "min_safety_margin_m"), "m")),
        ("controller step p50 / p99 / max (wall clock)",
         lambda s, c: " / ".join(_f(_get(s, k), "ms") for k in ("step_ms_p50", "step_ms_p99", "step_ms_max"))),
        ("overruns / controller steps; missed ticks",
         lambda s, c: f"{_of(_get(s, 'overruns'), _get(s, 'steps'))}; {_f(_get(s, 'missed_ticks'))}"),
        ("stalls (a part of the loop held &gt; 0.1 s)", lambda s, c: _f(_get(s, "stalls"))),
        ("telemetry messages refused / EKF measurements rejected",
         lambda s, c: _of(_get(s, "refused_messages"), _get(s, "ekf_rejected"))),
        ("samples skipped on a non-finite estimate", lambda s, c: _f(_get(s, "estimate_not_finite"))),
        ("relative position 1-sigma (max)", lambda s, c: _f(_get(s, "rel_sigma_max_m"), "m", digits=3)),
        ("drag k_d fitted forward / left", drag),
        ("GNSS quality (controller samples)",
         lambda s, c: ", ".join(f"{escape(str(k))} {v}" for k, v in (_get(s, "gnss_epochs") or {}).items() if v)
         or "&ndash;"),
        ("flight log lines / records skipped", lambda s, c: _f(len(_get(s, "log_problems") or []))),
    ]


def violation_tol(sections: list[LandingSection]) -> float:
    """Depth (m) into the danger zone counted as a safety violation (the summaries' own)."""
    return next((float(s.summary["safety_violation_tol_m"]) for s in sections
                 if s.summary.get("safety_violation_tol_m") is not None), 0.05)


def summary_table(sections: list[LandingSection], scene: Scene) -> str:
    """One column per controller, one row per quantity with its unit."""
    single = all(len(s.outcomes) <= 1 for s in sections)
    tol = violation_tol(sections)
    rows = _flight_rows(scene) if scene.flight else _rows(scene, single, tol)
    head = "".join(f"<th>{escape(s.name)}</th>" for s in sections)
    body = []
    for label, cell in rows:
        tds = "".join(f"<td>{cell(s.summary, s)}</td>" for s in sections)
        body.append(f"<tr><th class='l'>{label}</th>{tds}</tr>")
    return f"<table class='summary'><tr><th class='l'>quantity</th>{head}</tr>{''.join(body)}</table>"


def reason_category(text: str) -> str:
    """An abort reason without its numbers and details ("inside the danger zone by 0.23 m (dx
    ...)" -> "inside the danger zone"), so that the aborts of many runs can be counted together."""
    head = re.split(r"[:;(]| by | for ", text, maxsplit=1)[0]
    return re.sub(r"-?\d+(\.\d+)?", "#", head).strip() or text


def abort_table(sections: list[LandingSection]) -> str:
    """Abort reasons (rows, by category) counted per controller (columns), with one full example."""
    counts: dict[str, dict[str, int]] = {}
    example: dict[str, str] = {}
    for s in sections:
        for o in s.outcomes:
            for r in o.abort_reasons:
                c = reason_category(r)
                counts.setdefault(c, {}).setdefault(s.name, 0)
                counts[c][s.name] += 1
                example.setdefault(c, r)
    if not counts:
        return "<p>No aborts: every attempt went on to its touchdown.</p>"
    head = "".join(f"<th>{escape(s.name)}</th>" for s in sections)
    rows = "".join(f"<tr><td class='l'>{escape(c)}</td>" + "".join(f"<td>{counts[c].get(s.name, 0)}</td>"
                                                                   for s in sections)
                   + f"<td class='l ex'>{escape(example[c])}</td></tr>" for c in counts)
    return (f"<table class='aborts'><tr><th class='l'>abort reason</th>{head}<th class='l'>example</th></tr>"
            f"{rows}</table>")


def events_table(tr: LandingTrace) -> str:
    """The supervisor's transitions and bridged samples of one landing, in time order (replayed
    plan samples counted, not listed)."""
    ev = [e for e in tr.events if e.kind != "replay"]
    n_replay = sum(e.kind == "replay" for e in tr.events)
    rows = "".join(f"<tr><td>{e.t:.1f}</td><td class='l'>{escape(e.kind)}</td><td class='l'>{escape(e.mode)}</td>"
                   f"<td class='l'>{escape(e.text)}</td></tr>" for e in ev[:MAX_EVENTS_LISTED])
    more = f"<p>{len(ev) - MAX_EVENTS_LISTED} more events not listed.</p>" if len(ev) > MAX_EVENTS_LISTED else ""
    rep = (f"<p>{n_replay} sample(s) bridged by replaying the last plan (stale or refused inputs).</p>"
           if n_replay else "")
    if not ev:
        return "<p>No supervisor events.</p>" + rep
    return ("<table class='events'><tr><th>t (s)</th><th class='l'>event</th><th class='l'>mode after</th>"
            f"<th class='l'>why</th></tr>{rows}</table>{more}{rep}")


def worst_runs(outcomes: list[RunOutcome], scene: Scene, tol: float = 0.05) -> list[tuple[RunOutcome, list[str]]]:
    """The runs worth repeating, worst first: every failure, crash and safety violation (depth
    > tol m), then every touchdown outside the requirements, then the WORST_PER_CRITERION
    largest touchdown errors, hardest touchdowns, longest times to land and first retried runs;
    at most MAX_WORST. Returns (run, why it is listed)."""
    why: dict[int, list[str]] = {}
    rank: dict[int, int] = {}   # 0: failed or unsafe, 1: a requirement missed, 2: an extreme

    def add(i, text, r):
        why.setdefault(i, []).append(text)
        rank[i] = min(rank.get(i, r), r)

    for i, o in enumerate(outcomes):
        if not o.landed:
            add(i, "crashed" if o.crashed else "not landed", 0)
        if o.violation_m is not None and o.violation_m > tol:
            add(i, f"entered the danger zone by {o.violation_m:.2f} m", 0)
        if o.landed and o.touchdown_err is not None and o.touchdown_err > scene.err_max:
            add(i, f"touchdown error above {scene.err_max:g} m", 1)
        if o.landed and o.touchdown_vz is not None and o.touchdown_vz < scene.vz_min:
            add(i, f"touchdown speed below {scene.vz_min:.3g} m/s", 1)
    landed = [i for i, o in enumerate(outcomes) if o.landed]
    for key, rev, text in (("touchdown_err", True, "largest touchdown error"),
                           ("touchdown_vz", False, "hardest touchdown"),
                           ("touchdown_t", True, "longest time to land")):
        ok = [i for i in landed if getattr(outcomes[i], key) is not None]
        for i in sorted(ok, key=lambda j: getattr(outcomes[j], key), reverse=rev)[:WORST_PER_CRITERION]:
            add(i, text, 2)
    for i in [i for i, o in enumerate(outcomes) if o.aborts > 0 and o.landed][:WORST_PER_CRITERION]:
        add(i, f"landed after {outcomes[i].aborts} abort(s)", 2)
    order = sorted(why, key=lambda i: rank[i])  # stable: within a rank, in the order found
    return [(outcomes[i], why[i]) for i in order[:MAX_WORST]]


def worst_table(section: LandingSection, scene: Scene, tol: float = 0.05) -> str:
    """The worst runs, each with the command that repeats it on the row below."""
    rows = []
    for o, why in worst_runs(section.outcomes, scene, tol):
        res = ("crashed" if o.crashed else "landed" if o.landed else "not landed") + \
              (f", {o.attempts} attempts" if o.attempts > 1 else "")
        start = ", ".join(_f(v, digits=3) for v in o.start)
        rows.append(f"<tr><td>{'' if o.k is None else o.k}</td><td>{'' if o.seed is None else o.seed}</td>"
                    f"<td>{start}</td><td class='l'>{res}</td><td>{_f(o.touchdown_err, digits=3)}</td>"
                    f"<td>{_f(o.touchdown_vz, digits=3)}</td><td>{_f(o.touchdown_t, digits=3)}</td>"
                    f"<td>{_f(o.min_margin_m, digits=3)}</td><td class='l'>{escape('; '.join(why))}</td></tr>")
        if o.repeat:
            rows.append(f"<tr class='cmd'><td></td><td colspan='8' class='l'>repeat it: "
                        f"<code class='cmd'>{escape(o.repeat)}</code></td></tr>")
    if not rows:
        return ""
    return ("<table class='worst'><tr><th>run</th><th>seed</th><th>start dx, dy, h (m)</th><th class='l'>outcome</th>"
            "<th>touchdown error (m)</th><th>touchdown vz (m/s)</th><th>time to land (s)</th>"
            "<th>least margin (m)</th><th class='l'>listed for</th></tr>" + "".join(rows) + "</table>")
