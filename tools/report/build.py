"""Assemble an accuracy report: read, evaluate against the truth, compare with a reference
solution, and write ``summary.json``, per-epoch CSVs and ``report.html``."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from tools.report.posfile import PosSolution, read_pos
from tools.report.stats import GroupStats, SolutionStats, group_stats, headline, solution_stats
from tools.report.truth import Truth, _enu_at, epoch_errors, match_epochs

MAX_BAD_LINES_LISTED = 50


@dataclass
class Evaluated:
    """One solution with its per-epoch errors and statistics against ``truth``."""

    sol: PosSolution
    errors: pd.DataFrame
    stats: SolutionStats
    truth: Truth


@dataclass
class Report:
    """The result of :func:`make_report`. ``errors`` is the per-epoch error DataFrame of the
    solution (``ref.errors`` that of the reference); ``difference`` the statistics of solution -
    reference at common epochs (ENU [m]); ``summary`` the dict written to summary.json."""

    solution: Evaluated
    ref: Evaluated | None
    difference: GroupStats | None
    common_epochs: int | None
    summary: dict
    out_dir: Path | None = None

    @property
    def errors(self) -> pd.DataFrame:
        return self.solution.errors

    @property
    def stats(self) -> SolutionStats:
        return self.solution.stats


def _as_solution(x) -> PosSolution:
    return x if isinstance(x, PosSolution) else read_pos(x)


def evaluate(sol: PosSolution, truth: Truth | None, threshold_m: float = 0.10,
             baseline_length_m: float | None = None, max_truth_distance_m: float = 10e3) -> Evaluated:
    df, used = epoch_errors(sol, truth, baseline_length_m, max_truth_distance_m)
    return Evaluated(sol, df, solution_stats(df, threshold_m, has_truth=used.mode != "mean"), used)


def difference(a: PosSolution, b: PosSolution) -> tuple[GroupStats | None, int, str]:
    """Statistics of ``a - b`` at common epochs, in the ENU frame at ``b``'s position
    (ECEF solutions) or directly (ENU baselines). Returns (stats or None, common epochs, note)."""
    if a.kind != b.kind:
        return None, 0, (f"not compared epoch by epoch: {a.path} is {a.kind}, {b.path} is {b.kind}")
    ia, ib = match_epochs(a.t, b.t)
    if len(ia) == 0:
        return None, 0, "no common epochs"
    d = a.xyz[ia] - b.xyz[ib]
    enu = _enu_at(d, b.xyz[ib]) if a.kind == "ecef" else d
    df = pd.DataFrame({"e_m": enu[:, 0], "n_m": enu[:, 1], "u_m": enu[:, 2],
                       "h_m": np.hypot(enu[:, 0], enu[:, 1]), "d3_m": np.linalg.norm(enu, axis=1)})
    return group_stats(df, len(ia)), len(ia), ""


def _clean(o):
    """JSON-safe copy: NaN/inf become null, numpy scalars plain numbers."""
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return float(o) if math.isfinite(o) else None
    return o


def _section(ev: Evaluated) -> dict:
    s = ev.sol
    d = headline(ev.stats)
    d.update({
        "file": s.path, "format": s.source_format, "time_scale": s.time_scale,
        "epochs_in_file": len(s), "epochs_unmatched": len(s) - ev.stats.epochs,
        "duplicate_epochs": s.duplicates,
        "bad_lines": len(s.bad_lines),
        "bad_line_list": [{"line": b.line, "reason": b.reason} for b in s.bad_lines[:MAX_BAD_LINES_LISTED]],
        "reasons": s.reason_counts(),
        "truth": ev.truth.describe(),
        "precision_only": ev.truth.mode == "mean",
        "stats": ev.stats.to_dict(),
    })
    if ev.stats.baseline is not None:
        if s.kind == "enu":
            src = "ENU baseline in the file"
        elif ev.truth.base_ecef is not None:
            src = f"base {[round(float(v), 4) for v in ev.truth.base_ecef]} (given)"
        else:
            src = f"base {[round(float(v), 4) for v in s.ref_pos]} (file's 'ref pos')"
        d["stats"]["baseline"]["length_from"] = src
    return d


def make_report(solution, truth: Truth | None = None, ref=None, *, threshold_m: float = 0.10,
                baseline_length_m: float | None = None, out_dir: str | Path | None = None,
                max_truth_distance_m: float = 10e3, ref_truth: Truth | None = None) -> Report:
    """Evaluate ``solution`` (path or :class:`PosSolution`) against ``truth`` (see
    :mod:`tools.report.truth`; None = precision about the mean of fixed epochs) and optionally a
    reference solution ``ref`` evaluated against the same truth (without truth, each about its
    own mean; ``ref_truth`` overrides the truth of the reference, e.g. a baseline truth for an
    ENU-baseline reference next to an ECEF solution). Writes the report files to ``out_dir``
    when given. ValueError/OSError on bad input, with the file named."""
    if not threshold_m > 0:
        raise ValueError(f"wrong-fix threshold must be > 0 m, got {threshold_m}")
    if baseline_length_m is not None and not baseline_length_m > 0:
        raise ValueError(f"baseline length must be > 0 m, got {baseline_length_m}")
    main = evaluate(_as_solution(solution), truth, threshold_m, baseline_length_m, max_truth_distance_m)
    ref_ev = diff = None
    common = None
    note = ""
    if ref is not None:
        ref_ev = evaluate(_as_solution(ref), ref_truth if ref_truth is not None else truth,
                          threshold_m, baseline_length_m, max_truth_distance_m)
        diff, common, note = difference(main.sol, ref_ev.sol)
        if common == 0 and not note.startswith("not compared"):
            raise ValueError(f"no overlapping epochs between solution {main.sol.path} and reference "
                             f"{ref_ev.sol.path}")
    summary = _section(main)
    summary["threshold_m"] = threshold_m
    if ref_ev is not None:
        summary["ref"] = _section(ref_ev)
        summary["sol_minus_ref"] = {"common_epochs": common, "note": note,
                                    "stats": asdict(diff) if diff else None}
    summary = _clean(summary)
    rep = Report(main, ref_ev, diff, common, summary)
    if out_dir is not None:
        write_report(rep, out_dir)
    return rep


def write_report(rep: Report, out_dir: str | Path) -> Path:
    """Write summary.json, errors.csv (errors_ref.csv) and report.html into ``out_dir``."""
    from tools.report.html import render_html   # matplotlib is imported only when writing

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(rep.summary, indent=2) + "\n")
        rep.solution.errors.to_csv(out / "errors.csv", index=False, float_format="%.6f")
        if rep.ref is not None:
            rep.ref.errors.to_csv(out / "errors_ref.csv", index=False, float_format="%.6f")
        (out / "report.html").write_text(render_html(rep), encoding="utf-8")
    except OSError as exc:
        raise OSError(f"{out}: cannot write report ({exc.strerror or exc})") from exc
    rep.out_dir = out
    return out
