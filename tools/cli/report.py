"""``coopland report``: accuracy statistics and plots of a solution against a truth or a
reference solution (summary.json, errors.csv, report.html)."""

from __future__ import annotations

from pathlib import Path



def _truth_for(a, kind: str):
    """The truth of the command line for a solution of ``kind`` ("ecef" or "enu"): with --base,
    an absolute truth becomes the baseline truth - base for ENU-baseline solutions."""
    from tools.report import truth_baseline, truth_ecef, truth_enu, truth_llh, truth_trajectory

    n_given = sum(x is not None for x in (a.truth, a.truth_llh, a.truth_enu))
    if n_given > 1:
        raise ValueError("give only one of --truth, --truth-llh, --truth-enu")
    point = None
    if a.truth is not None:
        if len(a.truth) == 1:
            return truth_trajectory(a.truth[0], max_gap_s=a.max_gap, base_ecef=a.base)
        if len(a.truth) != 3:
            raise ValueError(f"--truth takes X Y Z (ECEF m) or one trajectory file, got {a.truth}")
        try:
            point = [float(v) for v in a.truth]
        except ValueError:
            raise ValueError(f"--truth X Y Z must be numbers (ECEF m), got {a.truth}") from None
        truth = truth_ecef(point, a.base)
    elif a.truth_llh is not None:
        truth = truth_llh(*a.truth_llh, base_ecef=a.base)
    elif a.truth_enu is not None:
        return truth_enu(a.truth_enu)
    else:
        return None
    if kind == "enu" and a.base is not None:
        return truth_baseline(truth.point, a.base)
    return truth


def run(a) -> int:
    if getattr(a, "batch", None):
        if a.solution:
            raise ValueError("--batch DIR compares the jobs of a batch folder: no SOLUTION with it")
        from tools.batch.page import write_page
        print(f"batch comparison written to {write_page(a.batch, a.output)}")
        return 0
    if not a.solution or not a.output:
        raise ValueError("give SOLUTION.pos and -o REPORT_DIR (or --batch DIR)")
    from tools.fly.flightlog import is_flight_log
    if is_flight_log(a.solution):
        return _flight(a)
    # Imported here so that `coopland --help` and other commands do not load pandas/matplotlib.
    from tools.report import make_report, read_pos

    sol = read_pos(a.solution)
    ref = read_pos(a.ref) if a.ref else None
    truth = _truth_for(a, sol.kind)
    ref_truth = _truth_for(a, ref.kind) if ref is not None else None
    rep = make_report(sol, truth, ref, threshold_m=a.threshold, baseline_length_m=a.baseline_length,
                      out_dir=a.output, max_truth_distance_m=a.max_truth_distance * 1e3,
                      ref_truth=ref_truth)
    s = rep.summary
    print(_line("solution", s))
    if "ref" in s:
        print(_line("reference", s["ref"]))
    for sec in [s] + ([s["ref"]] if "ref" in s else []):
        if sec["bad_lines"]:
            first = sec["bad_line_list"][0]
            print(f"warning: {sec['file']}: {sec['bad_lines']} malformed line(s) skipped "
                  f"(first at line {first['line']}: {first['reason']})")
        if sec["epochs_unmatched"]:
            print(f"warning: {sec['file']}: {sec['epochs_unmatched']} epoch(s) without a truth "
                  "epoch were not evaluated")
        for status, cats in sec.get("reasons", {}).items():
            print(f"{sec['file']}: {sum(cats.values())} {status} epoch(s) by reason: "
                  + ", ".join(f"{k} {v}" for k, v in cats.items()))
    print(f"report written to {Path(a.output) / 'report.html'}")
    return 0


def _flight(a) -> int:
    """A `coopland fly` flight log: the landing report (tools.fly.report)."""
    if a.truth or a.truth_llh or a.truth_enu or a.ref or a.base:
        raise ValueError(f"{a.solution} is a flight log: --truth/--truth-llh/--truth-enu/--ref/--base do not apply")
    from tools.fly.report import flight_report
    s = flight_report(a.solution, a.output)
    cut = "-" if s["time_to_cut_s"] is None else f"{s['time_to_cut_s']:.1f} s"
    td = ("" if s["touchdown_err_max_m"] is None or s["touchdown_vz_min_mps"] is None else
          f"touchdown error {s['touchdown_err_max_m']:.3f} m, vz {s['touchdown_vz_min_mps']:+.2f} m/s (EKF estimate), ")
    print(f"flight: {s['result']} ({s['reason']}), attempts {s['attempts']}, motor cut-off after {cut}, {td}"
          f"{s['steps']} steps, {s['overruns']} overruns, step p99 {_ms(s['step_ms_p99'])}, "
          f"drag fit {s['drag_fit_per_s']} (model {s['model_drag_per_s']})")
    for p in s["log_problems"]:
        print(f"warning: {p}")
    print(f"report written to {Path(a.output) / 'index.html'}")
    return 0


def _ms(v) -> str:
    return "-" if v is None else f"{v:.1f} ms"


def _line(label, s) -> str:
    def mm(v):
        return "-" if v is None else f"{v * 1e3:.1f}"
    rms = s["rms_enu_m"]
    rms_txt = "-" if rms is None else "/".join(mm(v) for v in rms)
    wf = "-" if s["wrong_fix_rate"] is None else f"{100 * s['wrong_fix_rate']:.1f}%"
    ttff = "-" if s["ttff_s"] is None else f"{s['ttff_s']:g}"
    return (f"{label}: {s['epochs']} epochs, fix {100 * s['fix_rate']:.1f}%, wrong fix {wf}, "
            f"TTFF {ttff} s, fixed RMS E/N/U {rms_txt} mm, CEP95h {s['cep95_h_m']:.4g} m, "
            f"max 3-D {s['max_3d_m']:.4g} m")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "report", help="accuracy statistics and plots of a .pos solution, or the report of a flight log",
        description="Accuracy report of a .pos solution (ours or RTKLIB's: llh, ECEF or ENU "
                    "baseline; GPST/UTC; date or week/TOW time) against a truth, optionally side "
                    "by side with a reference solution. Without a truth, precision about the mean "
                    "of the fixed epochs is reported. Put SOLUTION first: --truth takes 1 or 3 values. "
                    "Given a `coopland fly` flight log (JSON lines) instead, writes the landing report "
                    "(summary.json, index.html).")
    p.add_argument("solution", nargs="?", help="solution .pos file, or a coopland fly flight log")
    p.add_argument("--truth", nargs="+", metavar="TRUTH",
                   help="truth: X Y Z (ECEF m) of a static receiver, or TRAJ.pos, a trajectory (any .pos "
                        "variant, matched by time)")
    p.add_argument("--truth-llh", nargs=3, type=float, metavar=("LAT", "LON", "H"),
                   help="static truth: latitude, longitude [deg], ellipsoidal height [m]")
    p.add_argument("--truth-enu", nargs=3, type=float, metavar=("E", "N", "U"),
                   help="static truth baseline rover - base, ENU [m] in the base frame")
    p.add_argument("--base", nargs=3, type=float, metavar=("X", "Y", "Z"),
                   help="base ECEF [m]: turns --truth into a baseline for ENU-baseline solutions "
                        "and gives the baseline length of ECEF solutions (default: the file's "
                        "'ref pos')")
    p.add_argument("--ref", metavar="REF.pos",
                   help="reference solution .pos (e.g. RTKLIB's) to compare side by side")
    p.add_argument("--threshold", type=float, default=0.10, metavar="M",
                   help="wrong-fix threshold on the 3-D error of fixed epochs [m] (default %(default)s)")
    p.add_argument("--baseline-length", type=float, metavar="L",
                   help="known baseline length [m] (default: from truth and base when known)")
    p.add_argument("--max-gap", type=float, default=1.0, metavar="S",
                   help="trajectory truth: interpolate across truth gaps up to S seconds "
                        "(default %(default)s)")
    p.add_argument("--max-truth-distance", type=float, default=10.0, metavar="KM",
                   help="refuse a truth farther than KM from the solution (median 3-D error; "
                        "default %(default)s)")
    p.add_argument("-o", "--output", metavar="REPORT_DIR",
                   help="directory for summary.json, errors.csv and report.html (required; with --batch: "
                        "where batch.html goes, default the batch folder)")
    p.add_argument("--batch", metavar="DIR",
                   help="one comparison page (batch.html) of the jobs of a coopland post --batch folder")
    p.set_defaults(func=run)
