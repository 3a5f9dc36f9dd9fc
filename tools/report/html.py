"""``report.html``: one self-contained page (CSS inline, figures as base64 PNG data URIs)."""

from __future__ import annotations

import base64
import datetime as _dt
from html import escape

from tools.report.plots import all_figures

_CSS = """
body{font-family:sans-serif;margin:2em;max-width:1100px;color:#222}
table{border-collapse:collapse;margin:0.5em 0 1.5em}
th,td{border:1px solid #bbb;padding:3px 8px;text-align:right}
th{background:#eee} td.l,th.l{text-align:left}
.warn{background:#fff3cd;border:1px solid #e0c36a;padding:0.5em 1em;margin:1em 0}
figure{margin:1em 0} figcaption{font-size:90%;color:#555}
code{background:#f4f4f4;padding:0 3px}
"""


def _f(v, unit: str = "", scale: float = 1.0, digits: int = 4) -> str:
    if v is None:
        return "&ndash;"
    if isinstance(v, (list, tuple)):
        return ", ".join(_f(x, "", scale, digits) for x in v) + (f" {unit}" if unit else "")
    if isinstance(v, int):
        return f"{v}{(' ' + unit) if unit else ''}"
    return f"{v * scale:.{digits}g}{(' ' + unit) if unit else ''}"


def figure_html(caption: str, png: bytes) -> str:
    """A figure embedded in the page: the PNG as a base64 data URI (the page needs no other file)."""
    b64 = base64.b64encode(png).decode("ascii")
    return (f"<figure><img alt='{escape(caption)}' src='data:image/png;base64,{b64}'>"
            f"<figcaption>{escape(caption)}</figcaption></figure>")


def _pct(v) -> str:
    return "&ndash;" if v is None else f"{100.0 * v:.2f} %"


# (label, getter on a summary section) of the side-by-side headline table.
_ROWS = [
    ("file", lambda s: escape(s["file"])),
    ("format / time scale", lambda s: f"{s['format']} / {s['time_scale']}"),
    ("truth", lambda s: escape(s["truth"]["label"])),
    ("epochs evaluated", lambda s: _f(s["epochs"])),
    ("epochs in file (not matched)", lambda s: f"{s['epochs_in_file']} ({s['epochs_unmatched']})"),
    ("malformed lines skipped", lambda s: _f(s["bad_lines"])),
    ("fix rate", lambda s: _pct(s["fix_rate"])),
    ("wrong-fix rate", lambda s: _pct(s["wrong_fix_rate"]) + (
        f" (by {s['stats']['wrong_fix_basis']})" if s["stats"]["wrong_fix_basis"] else "")),
    ("time to first fix", lambda s: _f(s["ttff_s"], "s")),
    ("fix losses", lambda s: _f(s["stats"]["fix_losses"])),
    ("gaps (missing epochs)", lambda s: f"{s['stats']['gaps']} ({s['stats']['missing_epochs']})"),
    ("RMS E, N, U of fixed epochs", lambda s: _f(s["rms_enu_m"], "mm", 1e3)),
    ("RMS E, N, U all epochs", lambda s: _f(s["stats"]["overall"]["rms_enu_m"], "m")),
    ("CEP50 / CEP95 horizontal", lambda s: f"{_f(s['stats']['overall']['cep50_h_m'], 'm')} / "
                                           f"{_f(s['cep95_h_m'], 'm')}"),
    ("CEP50 / CEP95 3-D", lambda s: f"{_f(s['stats']['overall']['cep50_3d_m'], 'm')} / "
                                    f"{_f(s['stats']['overall']['cep95_3d_m'], 'm')}"),
    ("max 3-D error", lambda s: _f(s["max_3d_m"], "m")),
    ("baseline length error (mean, fixed)", lambda s: _f(s["baseline_length_error_m"], "mm", 1e3)),
]


def _headline_table(sections: list[tuple[str, dict]]) -> str:
    head = "".join(f"<th>{escape(label)}</th>" for label, _ in sections)
    rows = []
    for name, get in _ROWS:
        cells = "".join(f"<td>{get(s)}</td>" for _, s in sections)
        rows.append(f"<tr><th class='l'>{escape(name)}</th>{cells}</tr>")
    return f"<table><tr><th class='l'>metric</th>{head}</tr>{''.join(rows)}</table>"


def _status_table(label: str, s: dict) -> str:
    cols = ["epochs", "share", "mean E,N,U [m]", "RMS E,N,U [m]", "std E,N,U [m]",
            "CEP50 h [m]", "CEP95 h [m]", "CEP50 3-D [m]", "CEP95 3-D [m]", "max h [m]", "max 3-D [m]"]
    rows = []
    groups = list(s["stats"]["by_status"].items()) + [("all", s["stats"]["overall"])]
    for name, g in groups:
        vals = [_f(g["epochs"]), _pct(g["fraction"]), _f(g["mean_enu_m"]), _f(g["rms_enu_m"]),
                _f(g["std_enu_m"]), _f(g["cep50_h_m"]), _f(g["cep95_h_m"]), _f(g["cep50_3d_m"]),
                _f(g["cep95_3d_m"]), _f(g["max_h_m"]), _f(g["max_3d_m"])]
        rows.append(f"<tr><th class='l'>{escape(name)}</th>" + "".join(f"<td>{v}</td>" for v in vals) + "</tr>")
    head = "".join(f"<th>{escape(c)}</th>" for c in cols)
    return (f"<h3>{escape(label)}: by solution status</h3>"
            f"<table><tr><th class='l'>status</th>{head}</tr>{''.join(rows)}</table>")


def _baseline_table(label: str, s: dict) -> str:
    b = s["stats"]["baseline"]
    if not b:
        return ""
    return (f"<h3>{escape(label)}: baseline length ({escape(b['epochs_used'])} epochs)</h3><table>"
            f"<tr><th class='l'>length from</th><td>{escape(b.get('length_from', ''))}</td></tr>"
            f"<tr><th class='l'>expected</th><td>{_f(b['expected_length_m'], 'm', digits=9)}</td></tr>"
            f"<tr><th class='l'>mean measured</th><td>{_f(b['mean_length_m'], 'm', digits=9)}</td></tr>"
            f"<tr><th class='l'>error mean / RMS / std</th><td>{_f(b['mean_error_m'], 'mm', 1e3)} / "
            f"{_f(b['rms_error_m'], 'mm', 1e3)} / {_f(b['std_error_m'], 'mm', 1e3)}</td></tr>"
            f"<tr><th class='l'>max |error|</th><td>{_f(b['max_abs_error_m'], 'mm', 1e3)}</td></tr></table>")


def _warnings(label: str, s: dict) -> str:
    items = []
    if s["bad_lines"]:
        lst = "".join(f"<li><code>{escape(s['file'])}:{b['line']}</code> {escape(b['reason'])}</li>"
                      for b in s["bad_line_list"])
        more = len(s["bad_line_list"]) < s["bad_lines"]
        items.append(f"{s['bad_lines']} malformed line(s) skipped{' (first listed)' if more else ''}:"
                     f"<ul>{lst}</ul>")
    if s["epochs_unmatched"]:
        items.append(f"{s['epochs_unmatched']} epoch(s) have no truth epoch and are not evaluated.")
    if s["duplicate_epochs"]:
        items.append(f"{s['duplicate_epochs']} repeated epoch(s) dropped (first kept).")
    for status, cats in s.get("reasons", {}).items():
        items.append(f"{sum(cats.values())} {escape(status)} epoch(s) by reason: "
                     + ", ".join(f"{escape(k)} {v}" for k, v in cats.items()) + ".")
    if s["precision_only"]:
        items.append("No truth given: errors are about the solution's "
                     f"{escape(s['truth']['label'])} - precision, not accuracy"
                     + ("; wrong fixes judged by the baseline length." if s["stats"]["wrong_fix_basis"]
                        else "; no wrong-fix rate."))
    if not items:
        return ""
    return f"<div class='warn'><b>{escape(label)}</b><ul>" + "".join(f"<li>{i}</li>" for i in items) + "</ul></div>"


def render_html(rep) -> str:
    """The report page of a :class:`tools.report.build.Report`."""
    series = [("solution", rep.solution)] + ([("reference", rep.ref)] if rep.ref is not None else [])
    sections = [("solution", rep.summary)] + ([("reference", rep.summary["ref"])] if rep.ref else [])
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>coopland accuracy report: {escape(rep.solution.sol.path)}</title>"
             f"<style>{_CSS}</style></head><body>",
             "<h1>Accuracy report</h1>",
             f"<p>Generated {_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')} by "
             f"<code>coopland report</code>. Errors are solution &minus; truth in the truth's local "
             f"ENU frame; wrong fix = fixed with 3-D error &gt; {rep.summary['threshold_m']:g} m.</p>"]
    for label, s in sections:
        parts.append(_warnings(label, s))
    parts.append("<h2>Summary</h2>" + _headline_table(sections))
    d = rep.summary.get("sol_minus_ref")
    if d is not None:
        parts.append("<h2>Solution &minus; reference</h2>")
        if d["stats"]:
            g = d["stats"]
            parts.append(f"<table><tr><th class='l'>common epochs</th><td>{d['common_epochs']}</td></tr>"
                         f"<tr><th class='l'>mean E,N,U</th><td>{_f(g['mean_enu_m'], 'm')}</td></tr>"
                         f"<tr><th class='l'>RMS E,N,U</th><td>{_f(g['rms_enu_m'], 'm')}</td></tr>"
                         f"<tr><th class='l'>CEP95 h / max 3-D</th><td>{_f(g['cep95_h_m'], 'm')} / "
                         f"{_f(g['max_3d_m'], 'm')}</td></tr></table>")
        else:
            parts.append(f"<p>{escape(d['note'])}</p>")
    parts.append("<h2>Statistics by status</h2>")
    for label, s in sections:
        parts.append(_status_table(label, s) + _baseline_table(label, s))
    parts.append("<h2>Figures</h2>")
    for caption, png in all_figures(series):
        parts.append(figure_html(caption, png))
    parts.append("</body></html>")
    return "\n".join(p for p in parts if p)
