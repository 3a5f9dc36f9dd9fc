"""``coopland post``: post-process a receiver log (UBX, RTCM3 or RINEX) into an RTKLIB .pos file.

Modes: ``single`` (SPP, thesis Algorithm 9); ``baseline`` (thesis 8.1.1: rover and base
solved independently by SPP, their ENU difference written as an ENU-baseline .pos, and the
Haversine distance summarised); ``kinematic`` / ``static`` / ``moving-base`` (double-difference
RTK with LAMBDA, :mod:`tools.cli.post_rtk`).
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

from tools.batch.cli import add_batch_args
from tools.cli.outfiles import Outputs
from tools.cli.post_options import (GEOID_HELP, check_post_args, config_notes, nmea_geoid, parse_systems,
                                     spp_options)
from tools.cli.post_rtk import RTK_MODES, add_rtk_args, print_unsolved, run_rtk, write_extra_outputs

def register(sub) -> None:
    p = sub.add_parser("post", help="post-process a log into positions (.pos)",
                       description="Post-process a UBX / RTCM3 / RINEX log into an RTKLIB-"
                                   "compatible .pos file (GPST; RTKLIB column layout).")
    p.add_argument("log", nargs="?", help="(rover) observation log: UBX, RTCM3 or RINEX observation file")
    p.add_argument("base_log", nargs="?", metavar="BASE",
                   help="base receiver log for the relative modes (UBX, RTCM3 or RINEX)")
    p.add_argument("--mode", choices=["single", "baseline", *RTK_MODES], default=None,
                   help="single = SPP (default without BASE); kinematic (default with BASE), "
                        "static, moving-base = RTK against BASE; baseline = rover minus base, "
                        "both by SPP (thesis 8.1.1)")
    p.add_argument("--base", metavar="LOG", help="the base log, as an option (same as BASE)")
    p.add_argument("--systems", default=None,
                   help="constellations to use, comma separated from G,R,E,C,J (default all)")
    p.add_argument("--elev-mask", type=float, default=None, metavar="DEG",
                   help="elevation mask [deg] (default 10 for SPP, 15 for RTK)")
    p.add_argument("--iono", choices=["auto", "iflc", "klobuchar", "off"], default=None,
                   help="SPP ionosphere (--mode single/baseline): auto (default) = iono-free where "
                        "dual frequency, else Klobuchar")
    p.add_argument("--no-smoothing", action="store_true",
                   help="SPP (--mode single/baseline) without carrier smoothing of the code "
                        "(default: Hatch filter, 100 s window, restarted on slips)")
    p.add_argument("--nav", action="append", default=[], metavar="FILE",
                   help="extra ephemeris source (RINEX nav or any log with ephemerides); "
                        "repeatable")
    p.add_argument("--time-hint", metavar="YYYY-MM-DD",
                   help="date of an RTCM MSM log (MSM carries no week number)")
    p.add_argument("--start", metavar="TIME", default=None,
                   help="first rover epoch to process, GPST: 'YYYY/MM/DD HH:MM:SS', "
                        "YYYY-MM-DDTHH:MM:SS or WEEK:TOW (RTKLIB rnx2rtkp -ts)")
    p.add_argument("--end", metavar="TIME", default=None,
                   help="last rover epoch to process, GPST, the same forms (rnx2rtkp -te)")
    p.add_argument("--interval", type=float, default=None, metavar="S",
                   help="process only the epochs at multiples of S seconds of GPS time "
                        "(rnx2rtkp -ti; e.g. 30 for a 1 Hz log at 30 s)")
    p.add_argument("--pos-format", choices=["llh", "xyz", "enu"], default=None,
                   help="position columns (default llh; enu baseline in --mode baseline)")
    p.add_argument("--time-format", choices=["tow", "ymd", "utc"], default="tow",
                   help="time column: GPS week + TOW (default), YYYY/MM/DD HH:MM:SS.SSS GPST "
                        "(ymd) or the same in UTC (utc; RTKLIB rnx2rtkp -t -u)")
    p.add_argument("--nmea", metavar="FILE", help="also write NMEA GGA+RMC sentences (any mode)")
    p.add_argument("--geoid", default="auto", metavar="FILE|auto|none", help=GEOID_HELP)
    p.add_argument("--csv", metavar="FILE", help="also write a CSV table of all epochs (any mode)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (default: shown when stderr is a terminal)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.pos",
                   help="output .pos file (with --batch: the output folder)")
    add_rtk_args(p, mode=False)
    p.add_argument("--solution", choices=["forward", "backward", "combined"], default=None,
                   help="RTK modes: the filter forward in time (default), backward, or both "
                        "combined per epoch (RTKLIB's pos1-soltype; combined: a fix where "
                        "either direction fixed, float where their fixes disagree); not "
                        "moving-base")
    add_batch_args(p)
    p.set_defaults(func=run)


def _sibling_navs(path: Path) -> list[Path]:
    """RINEX 2 navigation files next to an observation file (``x.05o`` -> ``x.05n``/``x.05g``)."""
    if len(path.suffix) == 4 and path.suffix[-1] in "oO":
        return [c for c in (path.with_suffix(path.suffix[:-1] + ch) for ch in "nNgGpPlL")
                if c.exists() and c != path]
    return []


def _is_rinex(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return b"RINEX VERSION / TYPE" in f.read(200)
    except OSError:
        return False


def nav_sources(log: str, navs: list[str]) -> list[str]:
    """The ephemeris files read with ``log``: the --nav files, else the RINEX 2 navigation
    files beside a RINEX observation file."""
    p = Path(log)
    return list(navs) if navs or not _is_rinex(p) else [str(c) for c in _sibling_navs(p)]


def read_note(name: str, d) -> str:
    """'' or what reading the log ``name`` (a LogData) left out
    (:meth:`gnss.io.logdata.LogData.left_out`), said on stderr and in the .pos header."""
    what = d.left_out()
    return f"{name}: {what}; `coopland info` lists them" if what else ""


def load_inputs(log: str, navs: list[str], time_hint, progress: bool,
                nav_cache: dict | None = None, notes: list | None = None):
    """Read the observation log and all ephemeris sources; returns (LogData, nav sources).
    ``nav_cache``: ephemeris files read so far (by path and time hint), shared by the rover's
    and the base's call so that each --nav file is read once, not once per receiver.
    What reading a file left out (:func:`read_note`) is printed on stderr at once and appended
    to ``notes`` as a .pos header line."""
    from gnss.io.reader import read_log
    from tools.heap import collection_paused

    def told(name, d):
        n = read_note(name, d)
        if n:
            print(f"note: {n}", file=sys.stderr)
            if notes is not None:
                notes.append(f"read      : {n}")

    p = Path(log)
    bar = None
    if progress and p.is_file():
        from tqdm import tqdm

        bar = tqdm(total=p.stat().st_size, unit="B", unit_scale=True, desc="read",
                   file=sys.stderr, leave=False)
    with collection_paused():
        data = read_log(log, time_hint=time_hint, progress=bar.update if bar else None)
    if bar:
        bar.close()
    told(log, data)
    sources = nav_sources(log, navs)
    for nav in sources:
        hint = time_hint or data.time_hint
        key = (str(nav), None if hint is None else hint.seconds)
        extra = None if nav_cache is None else nav_cache.get(key)
        if extra is None:
            with collection_paused():
                extra = read_log(nav, time_hint=hint)
            told(nav, extra)
            if nav_cache is not None:
                nav_cache[key] = extra
        data.nav.merge(extra.nav)
    return data, sources


def time_window(args):
    """The gnss.io.window.TimeWindow of --start / --end / --interval (ValueError naming the
    option); the window of everything when none is given."""
    from gnss.io.window import TimeWindow, parse_gpst

    start, end = getattr(args, "start", None), getattr(args, "end", None)
    interval = getattr(args, "interval", None)
    if interval is not None and not interval > 0:   # NaN too
        raise ValueError(f"--interval {interval:g}: must be > 0 s")
    t0 = parse_gpst(start, "--start") if start else None
    t1 = parse_gpst(end, "--end") if end else None
    if t0 is not None and t1 is not None and t1 < t0:
        raise ValueError(f"--end {end!r} is before --start {start!r}")
    return TimeWindow(t0, t1, interval)


def apply_window(window, name: str, d, notes: list, role: str) -> None:
    """Keep the epochs of log ``d`` (LogData, named ``name``) in ``window``; says how many on
    stderr and ``notes`` (a .pos header line) and names the log's own span when none is
    left."""
    if window.everything or not d.epochs:
        return
    n = len(d.epochs)
    span = f"{d.epochs[0].time.iso()} .. {d.epochs[-1].time.iso()}"
    d.epochs, carried = window.select(d.epochs)
    if not d.epochs:
        raise ValueError(f"{name}: no epochs in {window.describe()} (the log runs {span} GPST)")
    note = f"window    : {window.describe()}: {len(d.epochs)} of {n} {role} epochs"
    if carried:
        note += (f"; {carried} loss-of-lock flags of left-out epochs carried to the signal's "
                 "next epoch used")
    print(note, file=sys.stderr)
    notes.append(note)


def no_epochs_error(name, d) -> ValueError:
    """The error for a log without observation epochs, with the first problem that explains
    it (an unsupported format, u-blox 6 RXM-RAW, ...)."""
    if d.problems:
        why = f" ({d.problems[0].reason}; see `coopland info`)"
    elif d.messages:
        held = ", ".join(f"{k} x{v}" for k, v in list(d.messages.items())[:6])
        why = (f" (it holds {held}{', ...' if len(d.messages) > 6 else ''}: no raw measurements "
               "such as UBX RXM-RAWX, RTCM3 MSM/1004/1012 or RINEX observations)")
    else:
        why = ""
    return ValueError(f"{name}: no observation epochs found{why}")


def _solve_all(data, opts, progress: bool, desc: str):
    from gnss.spp.solver import SppSolver

    solver = SppSolver(data.nav, opts)
    it = data.epochs
    if progress:
        from tqdm import tqdm

        it = tqdm(data.epochs, unit="epoch", desc=desc, file=sys.stderr, leave=False)
    return [solver.solve(ep) for ep in it]


def _summary(name: str, sols, n_epochs: int, written: int) -> None:
    quality = Counter(s.quality for s in sols)
    reasons = Counter(s.reason.split(" (")[0].split(":")[0] for s in sols if not s.ok)
    print(f"{name}: {written} of {n_epochs} epochs written "
          f"({', '.join(f'{k} {v}' for k, v in quality.most_common())})", file=sys.stderr)
    print_unsolved(reasons)


def spp_header_lines(opts) -> list[str]:
    """The .pos header lines describing SppOptions (shared with ``coopland live``)."""
    return [f"systems   : {opts.systems}", f"elev mask : {opts.elev_mask_deg:g} deg", f"iono      : {opts.iono}",
            "tropo     : " + ("saastamoinen" if opts.tropo else "off"),
            "smoothing : " + ("hatch (carrier-smoothed code)" if opts.smoothing else "off")]


def _run_rtk(args, cfg, out: Outputs) -> int:
    from gnss.time import parse_time_hint
    from tools.jit import announce_compilation

    announce_compilation("post")

    hint = parse_time_hint(args.time_hint) if args.time_hint else None
    progress = not args.no_progress and sys.stderr.isatty()
    args.no_progress = not progress
    read: dict = {}
    notes: list[str] = []
    rover, navs = load_inputs(args.log, args.nav, hint, progress, read, notes)
    base, base_navs = load_inputs(args.base, args.nav, hint or rover.time_hint, progress, read, notes)
    for name, d in ((args.log, rover), (args.base, base)):
        if not d.epochs:
            raise no_epochs_error(name, d)
    # the rover's epochs only: a base epoch just before --start still serves the first rover
    # epoch (and base epochs off the interval serve a rover whose clock is not on the second)
    apply_window(args.window, args.log, rover, notes, "rover")
    sols = run_rtk(args, rover, base, outputs=out, navs=list(dict.fromkeys(navs + base_navs)), config=cfg,
                   read_notes=notes)
    return 0 if any(s.ok for s in sols) else 1


def resolve_args(args) -> None:
    """The base log and the mode (``args.base``, ``args.mode``) from the command line, and every
    check of its options that needs no input file (also run on each job of a --batch manifest)."""
    if args.systems:
        parse_systems(args.systems)
    if args.base_log and args.base and args.base_log != args.base:
        raise ValueError(f"two base logs given: {args.base_log} and --base {args.base}")
    args.base = args.base or args.base_log
    if args.mode is None:
        args.mode = "kinematic" if args.base else "single"
    if args.mode != "single" and not args.base:
        raise ValueError(f"--mode {args.mode} needs a BASE log (positional or --base LOG: "
                         "the reference receiver's log)")
    check_post_args(args)
    args.window = time_window(args)
    if args.mode not in RTK_MODES and args.pos_format == "enu" and args.mode != "baseline":
        raise ValueError("--pos-format enu is an ENU baseline: use it with --mode baseline or an RTK mode")


def run(args) -> int:
    from gnss.config import load_config

    if getattr(args, "batch", None) or getattr(args, "cluster", None) or getattr(args, "jobs", None):
        from tools.batch.cli import run_batch
        return run_batch(args)
    if not args.log:
        raise ValueError("give the (rover) LOG to post-process, or --batch MANIFEST")
    resolve_args(args)
    cfg = load_config(args.config) if args.config else None
    for note in config_notes(cfg, args.mode):
        print(f"note: {note}", file=sys.stderr)
    inputs = [args.log, args.base, *nav_sources(args.log, args.nav), args.config, getattr(args, "atx", None)]
    if args.base:
        inputs += nav_sources(args.base, args.nav)
    args.geoid_grid = nmea_geoid(args.geoid, lambda t: print(f"warning: {t}", file=sys.stderr)) \
        if args.nmea else None
    # every output under a temporary name until the run succeeded; none may be an input
    with Outputs({"-o": args.output, "--nmea": args.nmea, "--csv": args.csv}, inputs) as out:
        return _run_rtk(args, cfg, out) if args.mode in RTK_MODES else _run_spp(args, cfg, out)


def _run_spp(args, cfg, out: Outputs) -> int:
    from gnss.obs import observed_systems, systems_gap
    from gnss.spp.baseline import baseline_series, baseline_solution, baseline_stats
    from gnss.solution.output import PosWriter
    from gnss.time import parse_time_hint

    opts = spp_options(args, cfg)
    pos_format = args.pos_format or ("enu" if args.mode == "baseline" else "llh")
    hint = parse_time_hint(args.time_hint) if args.time_hint else None
    # A bar only on a terminal: redirected stderr (CI logs) would get every refresh line.
    progress = not args.no_progress and sys.stderr.isatty()
    read: dict = {}
    notes: list[str] = []
    data, navs = load_inputs(args.log, args.nav, hint, progress, read, notes)
    logs = [(args.log, data)]
    if args.mode == "baseline":
        base, _ = load_inputs(args.base, args.nav, hint or data.time_hint, progress, read, notes)
        # Broadcast ephemerides are the same for every receiver: both solve with the union.
        data.nav.merge(base.nav)
        base.nav.merge(data.nav)
        logs.append((args.base, base))
    for (name, d), role in zip(logs, ("rover" if args.mode == "baseline" else "log", "base")):
        if not d.epochs:
            raise no_epochs_error(name, d)
        apply_window(args.window, name, d, notes, role)
        if len(d.nav) == 0:
            raise ValueError(f"{name}: no ephemerides in the log or in --nav sources "
                             f"({', '.join(navs) or 'none given'})")
        seen = observed_systems(d.epochs)
        why = systems_gap(opts.systems, seen)
        if why:
            raise ValueError(f"{name}: {why}")
        why = d.nav.coverage_gap(d.epochs[0].time, d.epochs[-1].time, seen)
        if why:
            raise ValueError(f"{name} and its navigation data ({', '.join(navs) or 'the log'}): {why}")
    sols = _solve_all(data, opts, progress, "solve")
    out_sols = sols
    if args.mode == "baseline":
        base_sols = _solve_all(logs[1][1], opts, progress, "solve base")
        results = baseline_series(base_sols, sols)
        out_sols = [baseline_solution(b) for b in results]
    epochs = data.epochs
    extra = spp_header_lines(opts) + notes
    if args.config:
        extra.append(f"config    : {args.config}")
    with open(out.tmp("-o"), "w") as f:
        writer = PosWriter(f, pos_format, args.time_format, comment_failures=True,
                           comment_reasons=True, program=f"coopland post --mode {args.mode}",
                           inputs=[args.log] + ([args.base] if args.base else []) + navs, extra=extra)
        writer.write_header(epochs[0].time, epochs[-1].time)
        for s in out_sols:
            writer.write(s)
    write_extra_outputs(args, sols, lambda key, path: out.tmp(key))
    _summary(args.output, sols, len(epochs), writer.written)
    if args.mode == "baseline":
        st = baseline_stats(results)
        if st["epochs"]:
            print(f"  baseline: {st['epochs']} epochs paired, length {st['length_mean_m']:.3f} "
                  f"+- {st['length_std_m']:.3f} m, Haversine {st['haversine_mean_m']:.3f} +- "
                  f"{st['haversine_std_m']:.3f} m", file=sys.stderr)
    return 0 if writer.written else 1
