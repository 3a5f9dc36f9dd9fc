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

from tools.cli.post_rtk import RTK_MODES, add_rtk_args, run_rtk

SYSTEM_LETTERS = "GRECJ"


def register(sub) -> None:
    p = sub.add_parser("post", help="post-process a log into positions (.pos)",
                       description="Post-process a UBX / RTCM3 / RINEX log into an RTKLIB-"
                                   "compatible .pos file (GPST; RTKLIB column layout).")
    p.add_argument("log", help="(rover) observation log: UBX, RTCM3 or RINEX observation file")
    p.add_argument("base_log", nargs="?", metavar="BASE",
                   help="base receiver log for the relative modes (UBX, RTCM3 or RINEX)")
    p.add_argument("--mode", choices=["single", "baseline", *RTK_MODES], default=None,
                   help="single = SPP (default without BASE); kinematic (default with BASE), "
                        "static, moving-base = RTK against BASE; baseline = rover minus base, "
                        "both by SPP (thesis 8.1.1)")
    p.add_argument("--base", metavar="LOG", help="the base log, as an option (same as BASE)")
    p.add_argument("--systems", default="G,R,E,C,J",
                   help="constellations to use, comma separated from G,R,E,C,J (default all)")
    p.add_argument("--elev-mask", type=float, default=None, metavar="DEG",
                   help="elevation mask [deg] (default 10 for SPP, 15 for RTK)")
    p.add_argument("--iono", choices=["auto", "iflc", "klobuchar", "off"], default="auto",
                   help="ionosphere: auto = iono-free where dual frequency, else Klobuchar")
    p.add_argument("--no-smoothing", action="store_true",
                   help="SPP without carrier smoothing of the code (default: Hatch filter, "
                        "100 s window, restarted on slips)")
    p.add_argument("--nav", action="append", default=[], metavar="FILE",
                   help="extra ephemeris source (RINEX nav or any log with ephemerides); "
                        "repeatable")
    p.add_argument("--time-hint", metavar="YYYY-MM-DD",
                   help="date of an RTCM MSM log (MSM carries no week number)")
    p.add_argument("--pos-format", choices=["llh", "xyz", "enu"], default=None,
                   help="position columns (default llh; enu baseline in --mode baseline)")
    p.add_argument("--time-format", choices=["tow", "ymd"], default="tow",
                   help="time column: GPS week + TOW (default) or YYYY/MM/DD HH:MM:SS.SSS")
    p.add_argument("--nmea", metavar="FILE", help="also write NMEA GGA+RMC sentences")
    p.add_argument("--csv", metavar="FILE", help="also write a CSV table of all epochs")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (default: shown when stderr is a terminal)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.pos", help="output .pos file")
    add_rtk_args(p, mode=False)
    p.set_defaults(func=run)


def _systems(text: str) -> str:
    letters = [s.strip().upper() for s in text.split(",") if s.strip()]
    bad = [s for s in letters if len(s) != 1 or s not in SYSTEM_LETTERS]
    if bad or not letters:
        raise ValueError(f"--systems {text!r}: expected comma-separated letters from "
                         f"{','.join(SYSTEM_LETTERS)}")
    return "".join(letters)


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


def load_inputs(log: str, navs: list[str], time_hint, progress: bool):
    """Read the observation log and all ephemeris sources; returns (LogData, nav sources)."""
    from gnss.io.reader import read_log

    p = Path(log)
    bar = None
    if progress and p.is_file():
        from tqdm import tqdm

        bar = tqdm(total=p.stat().st_size, unit="B", unit_scale=True, desc="read",
                   file=sys.stderr, leave=False)
    data = read_log(log, time_hint=time_hint, progress=bar.update if bar else None)
    if bar:
        bar.close()
    sources = list(navs)
    if not navs and _is_rinex(p):
        sources += [str(c) for c in _sibling_navs(p)]
    for nav in sources:
        extra = read_log(nav, time_hint=time_hint or data.time_hint)
        data.nav.merge(extra.nav)
    return data, sources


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
    for r, n in reasons.most_common():
        print(f"  unsolved: {n} x {r}", file=sys.stderr)


def _run_rtk(args) -> int:
    from gnss.time import parse_time_hint

    hint = parse_time_hint(args.time_hint) if args.time_hint else None
    progress = not args.no_progress and sys.stderr.isatty()
    args.no_progress = not progress
    rover, navs = load_inputs(args.log, args.nav, hint, progress)
    base, _ = load_inputs(args.base, args.nav, hint or rover.time_hint, progress)
    for name, d in ((args.log, rover), (args.base, base)):
        if not d.epochs:
            raise ValueError(f"{name}: no observation epochs found")
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    sols = run_rtk(args, rover, base)
    return 0 if any(s.ok for s in sols) else 1


def run(args) -> int:
    from gnss.spp.baseline import baseline_series, baseline_solution, baseline_stats
    from gnss.solution.output import PosWriter, nmea_gga, nmea_rmc, write_csv
    from gnss.spp.solver import SppOptions
    from gnss.time import parse_time_hint

    systems = _systems(args.systems)
    if args.base_log and args.base and args.base_log != args.base:
        raise ValueError(f"two base logs given: {args.base_log} and --base {args.base}")
    args.base = args.base or args.base_log
    if args.mode is None:
        args.mode = "kinematic" if args.base else "single"
    if args.mode != "single" and not args.base:
        raise ValueError(f"--mode {args.mode} needs a BASE log (positional or --base LOG: "
                         "the reference receiver's log)")
    if args.mode in RTK_MODES:
        return _run_rtk(args)
    if args.elev_mask is None:
        args.elev_mask = 10.0
    pos_format = args.pos_format or ("enu" if args.mode == "baseline" else "llh")
    if pos_format == "enu" and args.mode != "baseline":
        raise ValueError("--pos-format enu is an ENU baseline: use it with --mode baseline")
    hint = parse_time_hint(args.time_hint) if args.time_hint else None
    # A bar only on a terminal: redirected stderr (CI logs) would get every refresh line.
    progress = not args.no_progress and sys.stderr.isatty()
    data, navs = load_inputs(args.log, args.nav, hint, progress)
    logs = [(args.log, data)]
    if args.mode == "baseline":
        base, _ = load_inputs(args.base, args.nav, hint or data.time_hint, progress)
        # Broadcast ephemerides are the same for every receiver: both solve with the union.
        data.nav.merge(base.nav)
        base.nav.merge(data.nav)
        logs.append((args.base, base))
    for name, d in logs:
        if not d.epochs:
            raise ValueError(f"{name}: no observation epochs found")
        if len(d.nav) == 0:
            raise ValueError(f"{name}: no ephemerides in the log or in --nav sources "
                             f"({', '.join(navs) or 'none given'})")
    opts = SppOptions(systems=systems, elev_mask_deg=args.elev_mask, iono=args.iono,
                      smoothing=not getattr(args, "no_smoothing", False))
    sols = _solve_all(data, opts, progress, "solve")
    out_sols = sols
    if args.mode == "baseline":
        base_sols = _solve_all(logs[1][1], opts, progress, "solve base")
        results = baseline_series(base_sols, sols)
        out_sols = [baseline_solution(b) for b in results]
    epochs = data.epochs
    for f in (args.output, args.nmea, args.csv):
        if f:
            Path(f).parent.mkdir(parents=True, exist_ok=True)
    with open(args.output, "w") as out:
        writer = PosWriter(out, pos_format, args.time_format, comment_failures=True,
                           program=f"coopland post --mode {args.mode}",
                           inputs=[args.log] + ([args.base] if args.base else []) + navs,
                           extra=[f"systems   : {systems}", f"elev mask : {args.elev_mask:g} deg",
                                  f"iono      : {args.iono}", "tropo     : saastamoinen",
                                  "smoothing : " + ("hatch (carrier-smoothed code)"
                                                    if opts.smoothing else "off")])
        writer.write_header(epochs[0].time, epochs[-1].time)
        for s in out_sols:
            writer.write(s)
    if args.nmea:
        with open(args.nmea, "w") as f:
            for s in sols:
                f.write(nmea_gga(s) + "\r\n" + nmea_rmc(s) + "\r\n")
    if args.csv:
        write_csv(args.csv, sols)
    _summary(args.output, sols, len(epochs), writer.written)
    if args.mode == "baseline":
        st = baseline_stats(results)
        if st["epochs"]:
            print(f"  baseline: {st['epochs']} epochs paired, length {st['length_mean_m']:.3f} "
                  f"+- {st['length_std_m']:.3f} m, Haversine {st['haversine_mean_m']:.3f} +- "
                  f"{st['haversine_std_m']:.3f} m", file=sys.stderr)
    return 0 if writer.written else 1
