"""RTK wiring for ``coopland post ROVER BASE``: options from the command line and/or a TOML
file, the post-processing run with a progress bar, and the .pos output.

The lead merges :func:`add_rtk_args` / :func:`run_rtk` into ``tools/cli/post.py``; ``main``
runs the same code standalone (``python -m tools.cli.post_rtk ROVER BASE -o OUT.pos``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections import Counter

RTK_MODES = ("kinematic", "static", "moving-base")


def add_rtk_args(parser: argparse.ArgumentParser, mode: bool = True) -> None:
    """RTK options. ``mode=False`` leaves ``--mode`` to the caller (who must then accept the
    RTK_MODES values)."""
    g = parser.add_argument_group("RTK (rover + base double differences)")
    if mode:
        g.add_argument("--mode", choices=RTK_MODES, default=None,
                       help="kinematic (default), static, or moving-base (base = its own SPP "
                            "each epoch, output = relative vector)")
    g.add_argument("--base-pos", nargs=3, type=float, metavar=("X", "Y", "Z"),
                   help="base antenna ECEF [m] (default: the base log's RTCM 1005/1006 or "
                        "RINEX header position)")
    g.add_argument("--base-llh", nargs=3, type=float, metavar=("LAT", "LON", "HGT"),
                   help="base antenna as WGS84 latitude, longitude [deg] and ellipsoidal "
                        "height [m] (RTKLIB rnx2rtkp -l), instead of --base-pos")
    g.add_argument("--ar", choices=["continuous", "instantaneous", "fix-and-hold", "off"],
                   default=None, help="integer ambiguity resolution mode (default fix-and-hold)")
    g.add_argument("--ratio", type=float, default=None, metavar="R",
                   help="ratio-test threshold (default 3)")
    g.add_argument("--glonass-ar", choices=["auto", "on", "off"], default=None,
                   help="GLONASS integer ambiguities: auto (default: at once when both logs "
                        "name the same receiver type, else after calibrating the receivers' "
                        "inter-channel biases from the data), on (same receiver make and "
                        "firmware: biases cancel), off (float)")
    g.add_argument("--enu", action="store_true",
                   help="write the ENU baseline rover - base instead of positions")
    g.add_argument("--config", metavar="FILE.toml",
                   help="RTK options file (keys = gnss.rtk.RtkOptions fields, top level or "
                        "[rtk]); command-line options override it")
    g.add_argument("--baseline-length", type=float, default=None, metavar="L",
                   help="known antenna separation [m] (moving-base constraint)")
    g.add_argument("--snr-mask", type=float, default=None, metavar="DBHZ",
                   help="leave out signals of either receiver weaker than this C/N0 [dB-Hz] "
                        "(default 0: all; RTKLIB pos1-snrmask, e.g. 35 for u-blox)")
    g.add_argument("--max-age", type=float, default=None, metavar="S",
                   help="largest age of differential [s] (default 30)")
    g.add_argument("--atx", default=None, metavar="FILE",
                   help="ANTEX file (e.g. IGS igs20.atx) of receiver antenna phase-centre "
                        "offsets/variations: positions become antenna reference points "
                        "(default: no antenna model)")
    g.add_argument("--rover-antenna", default=None, metavar="NAME",
                   help="rover antenna type + radome as in the ANTEX file, e.g. "
                        "'LEIAR25.R3 NONE' (default: the log's RTCM 1008/1033 or RINEX "
                        "ANT # / TYPE)")
    g.add_argument("--base-antenna", default=None, metavar="NAME",
                   help="base antenna type + radome (default: from the base log)")
    g.add_argument("--rover-receiver", default=None, metavar="TYPE",
                   help="rover receiver type, e.g. 'u-blox NEO-M8P-2 HPG 1.40' (default: the "
                        "log's RTCM 1033, RINEX REC # / TYPE or UBX MON-VER); the same type "
                        "on both sides lets --glonass-ar auto fix GLONASS at once")
    g.add_argument("--base-receiver", default=None, metavar="TYPE",
                   help="base receiver type (default: from the base log)")


def rtk_options(args, config=None):
    """RtkOptions from the options file (``config``: a read gnss.config.Config, else
    ``--config``) then the explicit command-line options, each range-checked with its option
    named (tools.cli.post_options)."""
    from gnss.rtk import RtkOptions, load_options

    from tools.cli.post_options import check_values, parse_systems

    check_values(args)
    if config is not None:
        opt = config.rtk
    else:
        opt = load_options(args.config) if getattr(args, "config", None) else RtkOptions()
    kw = {}
    mode = getattr(args, "mode", None)
    if mode in RTK_MODES:
        kw["mode"] = mode
    if getattr(args, "base_pos", None) is not None:
        kw["base_pos"] = tuple(args.base_pos)
    for name, field in (("ar", "ar"), ("ratio", "ratio"), ("glonass_ar", "glonass_ar"), ("baseline_length", "baseline_length_m"),
                        ("max_age", "max_age_s"), ("atx", "antex_path"), ("snr_mask", "snr_mask_dbhz"),
                        ("rover_antenna", "rover_antenna"), ("base_antenna", "base_antenna"),
                        ("rover_receiver", "rover_receiver"), ("base_receiver", "base_receiver"),
                        ("solution", "solution")):
        v = getattr(args, name, None)
        if v is not None:
            kw[field] = v
    systems = getattr(args, "systems", None)
    if systems:
        kw["systems"] = parse_systems(systems)
    elev = getattr(args, "elev_mask", None)
    if elev is not None:
        kw["elev_mask_deg"] = elev
    return opt.with_(**kw) if kw else opt


def base_position(opt, base_log, llh=None):
    """(ECEF [m] or None, where it came from, approximate?) of the base antenna the run uses:
    the options' base_pos, else the base log's station record (None in moving-base mode).
    ``llh``: the --base-llh values the base_pos was made from, if it was."""
    if opt.mode == "moving-base":
        return None, "", False
    if opt.base_pos is not None:
        if llh is not None:
            return opt.base_pos, f"given (--base-llh {' '.join(f'{v:.10g}' for v in llh)})", False
        return opt.base_pos, "given (--base-pos / base_pos)", False
    st = next((s for s in base_log.stations.values() if s.ecef is not None), None)
    if st is None:
        return None, "", False
    approx = "APPROX POSITION" in st.source
    first = base_log.base_positions()[0][2]   # where the log starts (it may switch stations)
    return first, f"{st.source} of {base_log.path}", approx


def base_moves_note(opt, base_log) -> str:
    """The note of a base log whose station position changes (a stream that switched
    stations), '' otherwise or when --base-pos fixes it."""
    import math

    from gnss.time import GPSTime

    if opt.mode == "moving-base" or opt.base_pos is not None:
        return ""
    pos = base_log.base_positions()
    if len(pos) < 2:
        return ""
    (_, _, a), (t, _, b) = pos[0], pos[1]
    when = GPSTime.from_seconds(t).iso() if t is not None else "the start"
    return (f"base moves: the base log's station position changes {len(pos) - 1} time(s) "
            f"(RTCM 1005/1006; first after {when} GPST, by {math.dist(a, b):.3f} m): each "
            "part is solved against its own position, the filter restarting where it moves "
            "farther than 0.5 m")


def given_base_far(opt, base_log) -> str:
    """:func:`gnss.rtk.limits.given_base_far` of ``opt.base_pos`` against the base log's own
    station position (RTK modes but moving-base)."""
    from gnss.rtk.limits import given_base_far as far

    if opt.mode == "moving-base" or opt.base_pos is None:
        return ""
    st = next((s for s in base_log.stations.values() if s.ecef is not None), None)
    return far(opt.base_pos, st.ecef, f"{st.source} of {base_log.path}") if st else ""


def run_rtk(args, rover_log, base_log, outputs=None, navs=(), config=None, read_notes=()) -> list:
    """Solve ``rover_log`` against ``base_log`` (both :class:`gnss.io.reader.LogData`) with the
    options in ``args``; writes ``args.output`` (if set; to ``outputs.tmp("-o")`` with a
    tools.cli.outfiles.Outputs, and --nmea / --csv likewise) and returns the solutions.
    ``navs``: the extra ephemeris files read (listed in the .pos header); ``read_notes``: what
    reading the inputs left out (tools.cli.post.read_note; header lines, already on stderr)."""
    from gnss.rtk import RtkSolver, post_process

    opt = rtk_options(args, config)
    ref, ref_src, approx = base_position(opt, base_log, getattr(args, "base_llh", None))
    far = given_base_far(opt, base_log)
    if far:
        print(f"warning: {far}", file=sys.stderr)
    if approx:
        print(f"warning: base position {' '.join(f'{v:.4f}' for v in ref)} m is the {ref_src}: a receiver's "
              "approximate position, often metres off, and every fixed solution inherits its error; give "
              "--base-pos X Y Z (the surveyed antenna position) for accurate positions", file=sys.stderr)
    solver = RtkSolver(opt)
    bar = None
    if not getattr(args, "no_progress", False):
        from tqdm import tqdm

        passes = 1 if opt.solution == "forward" else 2   # a second run, backward
        bar = tqdm(total=passes * len(rover_log.epochs), unit="epoch", desc="rtk",
                   file=sys.stderr, leave=False)
    try:
        sols = post_process(rover_log, base_log, opt, progress=bar.update if bar else None,
                            solver=solver)
    finally:
        if bar:
            bar.close()
    glo = glonass_note(solver, sols)
    notes = list(read_notes) + ([f"glonass ar: {glo}"] if glo else []) + \
        run_notes(solver, rover_log, base_log)
    far = long_baseline_note(sols, ref)
    if far:
        notes.append(far)
    moves = base_moves_note(opt, base_log)
    if moves:
        notes.append(moves)
    notes += snr_mask_notes(opt, rover_log, base_log)
    still = static_moving_note(opt, solver, sols, rover_log, base_log)
    if still:
        notes.append(still)
    if ref is not None:
        notes.append(f"ref source: {ref_src}" + (" - APPROXIMATE (a receiver's own estimate, often metres off: "
                                                 "fixed solutions inherit its error)" if approx else ""))
    if getattr(args, "config", None):
        notes.append(f"config    : {args.config}")
    dest = lambda key, path: outputs.tmp(key) if outputs is not None and key in outputs else path  # noqa: E731
    if getattr(args, "output", None):
        fmt = "enu" if getattr(args, "enu", False) else (getattr(args, "pos_format", None) or "llh")
        write_rtk_pos(dest("-o", args.output), sols, opt, inputs=[rover_log.path, base_log.path, *navs],
                      time_format=getattr(args, "time_format", "tow") or "tow", notes=notes, pos_format=fmt,
                      ref_pos=ref)
    write_extra_outputs(args, sols, dest)
    for n in notes:
        if not n.startswith(("ref source", "config", "read      :", "window    :")):
            print(n.replace("glonass ar:", "GLONASS AR:", 1), file=sys.stderr)
    summary = Counter(s.status for s in sols)
    names = {1: "fix", 2: "float", 4: "dgps", 5: "single", 0: "none"}
    print(f"{getattr(args, 'output', '') or 'rtk'}: {len(sols)} epochs, "
          + ", ".join(f"{names.get(k, k)} {v}" for k, v in sorted(summary.items())),
          file=sys.stderr)
    # why epochs have no solution, or only a single-point one, as the SPP summary says it
    # (the .pos has it per epoch): "none 60" alone left a user with nothing to go on
    from gnss.solution.model import reason_group

    for status, word in ((0, "unsolved"), (5, "single")):
        print_unsolved(Counter(reason_group(s.reason) for s in sols if s.status == status and s.reason),
                       5, word)
    return sols


def print_unsolved(reasons: Counter, limit: int | None = None, word: str = "unsolved") -> None:
    """The summary's ``  unsolved: N x REASON`` lines on stderr, most frequent first."""
    for r, n in reasons.most_common(limit):
        print(f"  {word}: {n} x {r}", file=sys.stderr)


def long_baseline_note(sols, ref) -> str:
    """:func:`gnss.rtk.limits.long_baseline_note` of the run's float and fixed solutions."""
    from gnss.rtk.limits import long_baseline_note as note

    return note([s.pos for s in sols if s.status in (1, 2)], ref)


def snr_mask_notes(opt, rover_log, base_log) -> list[str]:
    """With a C/N0 mask: a note for each log that gives no C/N0 (RINEX without S
    observations), to which the mask then does not apply."""
    import math

    if opt.snr_mask_dbhz <= 0:
        return []
    out = []
    for which, log in (("rover", rover_log), ("base", base_log)):
        if not any(math.isfinite(sig.cn0) for ep in log.epochs[:50] for so in ep.sats.values()
                   for sig in so.signals.values()):
            out.append(f"snr mask  : the {which} log gives no C/N0 (RINEX without S "
                       "observations): the mask does not apply to its signals")
    return out


# a static run this poor is worth asking whether the rover was at rest at all
STATIC_CHECK_FIXED_BELOW = 0.9   # share of the epochs fixed ...
STATIC_CHECK_RESETS_PER_EPOCH = 1.0   # ... or ambiguity resets per epoch above this


def static_moving_note(opt, solver, sols, rover_log, base_log) -> str:
    """In static mode, when few epochs fixed or the ambiguities were reset again and again:
    the note of a rover that moves (gnss.rtk.static_check), '' otherwise. Only then: the
    check solves 60 rover epochs single-point (0.1-0.3 s), which a good static run is spared."""
    if opt.mode != "static" or not sols:
        return ""
    from gnss.rtk.post import merged_nav
    from gnss.rtk.static_check import rover_motion
    from gnss.solution.model import Q_FIX

    fixed = sum(1 for s in sols if s.status == Q_FIX) / len(sols)
    resets = sum(solver.resets.values()) / len(sols)
    if fixed >= STATIC_CHECK_FIXED_BELOW and resets <= STATIC_CHECK_RESETS_PER_EPOCH:
        return ""
    why = rover_motion(rover_log.epochs, merged_nav(rover_log, base_log), opt.systems).describe()
    if not why:
        return ""
    return (f"static    : the rover moves: {why}; static mode takes it to be at rest (one "
            f"position for the whole log; {fixed:.0%} fixed, {resets:.1f} ambiguity resets per "
            "epoch): use --mode kinematic")


def run_notes(solver, rover_log, base_log) -> list[str]:
    """Header/stderr lines about a finished run: the observation source used in each log
    when it had several, slip tests switched off, and the ambiguity resets per satellite."""
    out = []
    for which, log in (("rover", rover_log), ("base", base_log)):
        src = log.source
        if len(log.sources) > 1 and src is not None:
            others = ", ".join(r.name for r in log.sources if not r.used)
            out.append(f"{which} source: {src.name} ({src.epochs} epochs; not used: {others})")
    for which, tests in solver.slip_tests_off().items():
        for test, why in tests.items():
            out.append(f"slip test : {which} {test} off ({why})")
    if solver.resets:
        top = ", ".join(f"{s} {n}" for s, n in solver.resets.most_common(8))
        more = " ..." if len(solver.resets) > 8 else ""
        out.append(f"resets    : {sum(solver.resets.values())} ambiguity resets ({top}{more})")
    if solver.stats.get("code_check_resets"):
        out.append(f"code check: {solver.stats['code_check_resets']} fixes contradicted by the "
                   "code, all ambiguities reset")
    return out


def glonass_note(solver, sols) -> str:
    """What became of GLONASS AR in a finished run of ``solver`` (an RtkSolver) that gave
    ``sols``; "" when no solution used a GLONASS satellite."""
    if not any(sat[0] == "R" for s in sols for sat in s.sats):
        return ""
    g, opt = solver.glonass, solver.opt
    if opt.glonass_ar == "off":
        return "off"
    if opt.glonass_ar == "on":
        return "on, fixed (inter-channel biases taken to cancel)"
    why = g.receiver_note()
    if not g.on:
        return (f"auto, stayed float: {why}, so the inter-channel biases had to be calibrated "
                "from the data, and the GLONASS double differences did not allow it")
    if g.icb is None:
        return (f"auto, fixed from the start: both receivers are {g.receivers[0]} (inter-"
                "channel biases cancel)")
    names = {0: "G1", 1: "G2"}
    icb = ", ".join(f"{names.get(k, k)} {v:+.4f}" for k, v in sorted(g.icb.items()))
    return (f"auto ({why}), fixed from epoch {solver.stats.get('glonass_ar_on_epoch', '?')} "
            f"with the calibrated inter-channel bias difference {icb} cycle per channel")


def write_extra_outputs(args, sols, dest=lambda key, path: path) -> None:
    """--nmea (GGA + RMC per solved epoch) and --csv (every epoch) of ``sols``, to
    ``dest(option, path)``."""
    from gnss.solution.output import nmea_gga, nmea_rmc, write_csv

    if getattr(args, "nmea", None):
        geoid = getattr(args, "geoid_grid", None)
        with open(dest("--nmea", args.nmea), "w") as f:
            for s in sols:
                f.write(nmea_gga(s, geoid=geoid) + "\r\n" + nmea_rmc(s) + "\r\n")
    if getattr(args, "csv", None):
        write_csv(dest("--csv", args.csv), sols)


def write_rtk_pos(path, sols, opt, enu: bool = False, inputs=(), time_format: str = "tow",
                  notes=(), pos_format: str | None = None, ref_pos=None) -> int:
    """RTKLIB .pos of the solutions: ``pos_format`` llh (default), xyz (ECEF) or enu (the
    baseline rover - base; also ``enu=True``); epochs without a relative vector are written as
    ``%`` comments with the reason. ``ref_pos``: the base position [ECEF m] written as
    ``% ref pos`` (so reports can compute the baseline). ``notes``: further header lines."""
    from gnss.solution.output import PosWriter

    fmt = "enu" if enu else (pos_format or "llh")
    enu = fmt == "enu"
    with open(path, "w") as out:
        w = PosWriter(out, fmt, time_format, ref_pos=ref_pos, comment_failures=True, comment_reasons=True,
                      program=f"coopland post --mode {opt.mode}", inputs=list(inputs),
                      extra=rtk_header_lines(opt) + list(notes))
        good = [s for s in sols if s.ok]
        w.write_header(good[0].time if good else None, good[-1].time if good else None)
        for s in sols:
            w.write(relative_or_none(s) if enu else s)
    return w.written


def rtk_header_lines(opt) -> list[str]:
    """The .pos header lines describing the RTK options (shared with ``coopland live``)."""
    n, ratio, success = opt.start_rule()
    extra = [f"pos mode  : {opt.mode}",
             f"ar mode   : {opt.ar} (ratio {opt.ratio:g}; a run starts from >= {n} ambiguities "
             f"at ratio >= {ratio:g}, success rate >= {success:g})",
             f"systems   : {opt.systems}, {opt.frequencies} frequencies",
             f"elev mask : {opt.elev_mask_deg:g} deg", f"max age   : {opt.max_age_s:g} s"]
    if opt.snr_mask_dbhz > 0:
        extra.insert(4, f"snr mask  : {opt.snr_mask_dbhz:g} dB-Hz (both receivers, every band)")
    if opt.solution != "forward":
        extra.insert(1, f"solution  : {opt.solution}" + (
            " (forward and backward runs per epoch: a fix where either fixed, both smoothed "
            "where both did alike, float where their fixes disagree beyond 4 sigma and 5 cm)"
            if opt.solution == "combined" else " (the filter run back in time)"))
    if opt.baseline_length_m is not None:
        extra.append(f"baseline  : {opt.baseline_length_m:g} m constraint")
    if opt.antex_path is not None:
        extra.append(f"antex     : {opt.antex_path}")
    return extra


def relative_or_none(s):
    """For ENU-baseline output: a solution without a relative vector (single, no base)
    becomes status none with the reason, as an ENU line needs a reference."""
    from gnss.solution.model import Q_NONE

    if s.ok and s.base_pos is None:
        return dataclasses.replace(s, status=Q_NONE,
                                   reason=f"no relative vector ({s.reason or 'no base'})")
    return s


def main(argv=None) -> int:
    from gnss.io.reader import read_log
    from gnss.time import parse_time_hint

    p = argparse.ArgumentParser(prog="python -m tools.cli.post_rtk",
                                description="RTK / moving-baseline post-processing of a rover "
                                            "log against a base log into an RTKLIB .pos file")
    p.add_argument("rover")
    p.add_argument("base")
    p.add_argument("--nav", action="append", default=[], metavar="FILE",
                   help="extra ephemeris source (RINEX nav or any log); repeatable")
    p.add_argument("--time-hint", metavar="YYYY-MM-DD")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("-o", "--output", required=True, metavar="OUT.pos")
    add_rtk_args(p)
    args = p.parse_args(argv)
    hint = parse_time_hint(args.time_hint) if args.time_hint else None
    try:
        rover = read_log(args.rover, time_hint=hint)
        base = read_log(args.base, time_hint=hint or rover.time_hint)
        for n in args.nav:
            rover.nav.merge(read_log(n, time_hint=hint or rover.time_hint).nav)
        sols = run_rtk(args, rover, base)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0 if any(s.ok for s in sols) else 1


if __name__ == "__main__":
    sys.exit(main())
