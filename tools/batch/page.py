"""``coopland report --batch DIR``: one self-contained comparison page (``batch.html``, inline
CSS, figures as base64 PNG) of the jobs of a ``coopland post --batch`` folder: the table of
batch.csv, solution-status shares per job, horizontal error CDFs, and each job's status along
its time span. Reads DIR/batch.csv and each job's NAME/errors.csv."""
from __future__ import annotations

import base64
import csv
import datetime as _dt
from html import escape
from pathlib import Path

MAX_JOBS_DRAWN = 40   # more rows or lines only blur a figure; the table lists every job


def _num(v: str):
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def read_batch(folder) -> tuple[list[dict], dict]:
    """(rows of batch.csv, {name: errors DataFrame} of the jobs that have one)."""
    import pandas as pd

    d = Path(folder)
    table = d / "batch.csv"
    if not table.is_file():
        raise ValueError(f"{d}: no batch.csv (make the folder with coopland post --batch MANIFEST -o {d})")
    with open(table, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or "status" not in rows[0]:
        raise ValueError(f"{table}: no job rows (an interrupted batch?)")
    errors = {}
    for r in rows:
        f = d / r["name"] / "errors.csv"
        if r["status"] == "ok" and f.is_file():
            try:
                errors[r["name"]] = pd.read_csv(f)
            except (OSError, ValueError) as exc:
                raise ValueError(f"{f}: cannot read the job's errors ({exc})") from None
    return rows, errors


def _fig_status_shares(rows, errors) -> bytes:
    import numpy as np

    from tools.report.plots import STATUS_COLOURS, _png, plt
    from tools.report.posfile import STATUS_NAMES

    names = [r["name"] for r in rows][:MAX_JOBS_DRAWN]
    fig, ax = plt.subplots(figsize=(9, 0.35 * len(names) + 1.5))
    left = np.zeros(len(names))
    for s, label in STATUS_NAMES.items():
        share = np.array([float(np.mean(errors[n]["status"] == s)) if n in errors else 0.0 for n in names])
        if share.any():
            ax.barh(names, share, left=left, color=STATUS_COLOURS[s], label=label)
        left += share
    for i, n in enumerate(names):
        if n not in errors:
            ax.text(0.01, i, "no solution (see the table)", va="center", fontsize=8, color="tab:red")
    ax.invert_yaxis()
    ax.set(xlim=(0, 1), xlabel="share of the job's epochs", title="Solution status per job")
    ax.legend(fontsize=8, loc="lower right", ncol=3)
    return _png(fig)


def _fig_cdf(rows, errors) -> bytes:
    import numpy as np

    from tools.report.plots import _png, plt

    fig, ax = plt.subplots(figsize=(9, 5))
    for r in rows[:MAX_JOBS_DRAWN]:
        df = errors.get(r["name"])
        if df is None:
            continue
        v = np.sort(df["h_m"].to_numpy())
        style = "-" if r["truth"] == "given" else ":"
        ax.step(np.maximum(v, 1e-6), np.arange(1, len(v) + 1) / len(v), style, where="post", label=r["name"])
    ax.set_xscale("log")
    for p in (0.5, 0.95):
        ax.axhline(p, color="k", lw=0.5, alpha=0.5)
    ax.set(xlabel="horizontal error [m] (dotted: no truth, about the solution's mean)", ylabel="fraction of epochs",
           ylim=(0, 1.01), title="Horizontal error CDF per job")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return _png(fig)


def _fig_timeline(rows, errors) -> bytes:
    from tools.report.plots import STATUS_COLOURS, _png, plt

    names = [r["name"] for r in rows if r["name"] in errors][:MAX_JOBS_DRAWN]
    fig, ax = plt.subplots(figsize=(10, 0.35 * len(names) + 1.5))
    for i, n in enumerate(names):
        df = errors[n]
        t = df["t_gpst_s"].to_numpy()
        q = df["status"].to_numpy()
        for s in sorted(set(q.tolist())):
            m = q == s
            ax.plot(t[m] - t[0], [i] * int(m.sum()), "|", ms=8, color=STATUS_COLOURS.get(int(s), "k"))
    ax.set_yticks(range(len(names)), names)
    ax.invert_yaxis()
    ax.set(xlabel="time since the job's first epoch [s]", title="Solution status along each job (colours as above)")
    return _png(fig)


def _cell(v, scale: float = 1.0, digits: int = 4) -> str:
    x = _num(v)
    if x is None:
        return escape(v or "") or "&ndash;"
    return f"{x * scale:.{digits}g}"


def _pct(v: str) -> str:
    return "&ndash;" if _num(v) is None else f"{_num(v) * 100:.4g} %"


# (heading, cell of a batch.csv row, left-aligned)
_COLUMNS = (("job", lambda r: escape(r["name"]), True), ("status", lambda r: escape(r["status"]), True),
            ("mode", lambda r: escape(r.get("mode") or ""), True), ("epochs", lambda r: _cell(r["epochs"]), False),
            ("fix rate", lambda r: _pct(r["fix_rate"]), False),
            ("wrong fix", lambda r: _pct(r["wrong_fix_rate"]), False),
            ("TTFF [s]", lambda r: _cell(r["ttff_s"]), False),
            ("fixed RMS E/N/U [mm]",
             lambda r: " / ".join(_cell(r[k], 1e3, 3) for k in ("rms_e_m", "rms_n_m", "rms_u_m")), False),
            ("CEP95 h [m]", lambda r: _cell(r["cep95_h_m"]), False),
            ("max 3-D [m]", lambda r: _cell(r["max_3d_m"]), False),
            ("truth", lambda r: escape(r["truth"] or ""), True),
            ("wall [s]", lambda r: _cell(r["wall_s"], digits=3), False),
            ("error", lambda r: escape(r.get("error") or ""), True))


def render(folder) -> str:
    from tools.report.html import _CSS

    rows, errors = read_batch(folder)
    head = "".join(f"<th>{escape(c)}</th>" for c, _, _ in _COLUMNS)
    body = "".join(f"<tr{'' if r['status'] == 'ok' else ' class=warn'}>" + "".join(
        f"<td{' class=l' if left else ''}>{get(r)}</td>" for _, get, left in _COLUMNS) + "</tr>" for r in rows)
    n_ok = sum(r["status"] == "ok" for r in rows)
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>coopland batch: "
             f"{escape(str(folder))}</title><style>{_CSS} tr.warn td{{background:#fff3cd}}</style></head><body>",
             f"<h1>Batch comparison: {escape(str(folder))}</h1>",
             f"<p>{len(rows)} jobs, {n_ok} ok. Generated "
             f"{_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')} by <code>coopland report --batch"
             "</code> from batch.csv and each job's errors.csv (solution &minus; truth in the truth's local ENU "
             "frame; jobs without a truth: about the mean of their fixed epochs - precision, not accuracy).</p>",
             f"<table><tr>{head}</tr>{body}</table>"]
    if len(rows) > MAX_JOBS_DRAWN:
        parts.append(f"<p>The figures show the first {MAX_JOBS_DRAWN} jobs.</p>")
    figures = [("Share of fix / float / DGPS / single epochs per job", _fig_status_shares(rows, errors))]
    if errors:
        figures += [("Cumulative distribution of the horizontal error per job", _fig_cdf(rows, errors)),
                    ("Solution status along each job's time span", _fig_timeline(rows, errors))]
    for caption, png in figures:
        parts.append(f"<figure><img alt='{escape(caption)}' src='data:image/png;base64,"
                     f"{base64.b64encode(png).decode('ascii')}'><figcaption>{escape(caption)}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_page(folder, out_dir=None) -> Path:
    """Write batch.html into ``out_dir`` (default: the batch folder); returns its path."""
    out = Path(out_dir or folder)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "batch.html"
    path.write_text(render(folder), encoding="utf-8")
    return path
