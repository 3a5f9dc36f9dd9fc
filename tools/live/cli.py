"""``coopland live``: RTK / moving-baseline / single positioning from live streams.

Registration is light (argparse and the SPEC grammar); the session, the decoders and the
solver are imported only when the command runs.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys

from tools.cli.post_options import GEOID_HELP
from tools.cli.post_rtk import RTK_MODES, add_rtk_args
from tools.live.spec import forms_text

EPILOG = f"""input SPECs (--rover, --base):
{forms_text(False)}

output SPECs (--out, repeatable; FORMAT pos = RTKLIB .pos lines, nmea = GGA+RMC(+HDT),
json = one object per line):
{forms_text(True)}

examples:
  coopland live --rover serial:/dev/ttyACM0:115200 \\
      --base ntrip://user:pass@caster.example:2101/MOUNT?gga=10 --out file:rover.pos
  coopland live --rover file:rover.rtcm3?speed=10 --base file:base.rtcm3?speed=10 \\
      --out json+udp://127.0.0.1:5600 --log-raw raw/
"""


def register(sub) -> None:
    p = sub.add_parser(
        "live", help="real-time positioning from serial / TCP / NTRIP / file streams",
        description="Live RTK, moving-baseline or single positioning: rover (and base) "
                    "streams in, solutions out each epoch. Same solver, options and TOML "
                    "keys as `coopland post`.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rover", required=True, metavar="SPEC", help="rover input stream")
    p.add_argument("--base", metavar="SPEC",
                   help="base (reference / moving base) input stream; without it: single")
    p.add_argument("--mode", choices=["single", *RTK_MODES], default=None,
                   help="single (default without --base), kinematic (default with --base), "
                        "static, moving-base")
    p.add_argument("--out", action="append", default=[], metavar="SPEC",
                   help="solution output (repeatable; default: stdout .pos lines)")
    p.add_argument("--log-raw", metavar="DIR",
                   help="write every input's bytes to DIR/<stream>_<UTC start>.raw, a new "
                        "file each UTC hour, before decoding")
    p.add_argument("--max-retries", type=int, default=None, metavar="N",
                   help="give a stream up after N failed reconnection attempts in a row "
                        "(backoff 1, 2, 4 ... 30 s; default: retry forever)")
    p.add_argument("--base-wait", type=float, default=0.1, metavar="S",
                   help="longest wait [s] of a rover epoch for the base epoch of its time "
                        "(a base epoch that comes with the rover's ends it at once); when the "
                        "base's epochs typically come more than S after the rover's, no wait: "
                        "solved at once with the newest base epoch, as rtkrcv does "
                        "(default 0.1)")
    p.add_argument("--nav", action="append", default=[], metavar="FILE",
                   help="broadcast ephemerides to start with (RINEX nav or any log); "
                        "repeatable")
    p.add_argument("--systems", default=None,
                   help="constellations, comma separated from G,R,E,C,J (default all)")
    p.add_argument("--elev-mask", type=float, default=None, metavar="DEG",
                   help="elevation mask [deg] (default 10 single, 15 RTK)")
    p.add_argument("--time-hint", metavar="YYYY-MM-DD",
                   help="date of RTCM MSM streams (MSM carries no week number)")
    p.add_argument("--time-format", choices=["tow", "ymd", "utc"], default="tow",
                   help=".pos time column: GPS week + TOW (default), date and time GPST (ymd) "
                        "or UTC (utc)")
    p.add_argument("--iono", choices=["auto", "iflc", "klobuchar", "off"], default=None,
                   help="SPP ionosphere (--mode single): auto (default) = iono-free where "
                        "dual frequency, else Klobuchar")
    p.add_argument("--no-smoothing", action="store_true",
                   help="SPP (--mode single) without carrier smoothing of the code")
    p.add_argument("--geoid", default="auto", metavar="FILE|auto|none",
                   help=GEOID_HELP + "; also for the GGA sent upstream to a caster")
    p.add_argument("--quiet", action="store_true", help="no status line on stderr")
    p.add_argument("--json", action="store_true",
                   help="status each second and the final summary as one JSON object per "
                        "line on stderr instead of text")
    add_rtk_args(p, mode=False)
    p.set_defaults(func=run)


def check_live_args(args) -> None:
    """The checks of ``coopland post`` (every value range-checked naming its option, RTK-only
    options refused in single mode, SPP-only ones in the RTK modes) plus the live-only
    options; ValueError naming the option."""
    import math

    from gnss.option_checks import Range

    from tools.cli.post_options import check_mode_options, check_values, parse_systems

    live_values = {"base_wait": ("--base-wait", Range(0.0, 60.0, unit="s")),
                   "max_retries": ("--max-retries", Range(0, math.inf))}
    for name, (flag, rng) in live_values.items():
        v = getattr(args, name, None)
        if v is not None:
            why = rng.problem(v) if v == v else "must be a finite number"
            if why:
                raise ValueError(f"{flag} {v:g}: {why}")
    if args.systems:
        parse_systems(args.systems)
    check_values(args)
    check_mode_options(args)


def _session(args):
    from gnss.time import parse_time_hint

    from tools.cli.post_options import config_notes, nmea_geoid, spp_options
    from tools.cli.post_rtk import rtk_options
    from tools.live.session import LiveSession
    from tools.live.spec import parse_input, parse_output

    rover = parse_input(args.rover)
    base = parse_input(args.base) if args.base else None
    outs = [parse_output(o) for o in (args.out or ["stdout"])]
    mode = args.mode or ("kinematic" if base else "single")
    if mode != "single" and base is None:
        raise ValueError(f"--mode {mode} needs --base SPEC (the reference receiver's stream)")
    if mode == "single" and base is not None:
        raise ValueError("--mode single takes no --base (drop --base, or pick an RTK mode)")
    args.mode = mode
    check_live_args(args)
    cfg = None
    if args.config:
        from gnss.config import load_config

        cfg = load_config(args.config)
    for note in config_notes(cfg, mode):
        print(f"note: {note}", file=sys.stderr)
    hint = parse_time_hint(args.time_hint) if args.time_hint else None
    # told of a missing grid only where it matters: an NMEA output an autopilot may read
    nmea = any(o.fmt == "nmea" for o in outs)
    geoid = nmea_geoid(args.geoid, (lambda t: print(f"coopland live: warning: {t}", file=sys.stderr))
                       if nmea else (lambda t: None))
    opts = spp = None
    if mode == "single":
        spp = spp_options(args, cfg)
    else:
        opts = rtk_options(args, cfg)
        if opts.solution != "forward":
            raise ValueError(f"{args.config}: solution = {opts.solution!r}: coopland live "
                             "solves forward in time, as the data comes; backward and "
                             "combined are for coopland post")
    return LiveSession(rover, base, opts, outs, base_wait_s=args.base_wait,
                       max_retries=args.max_retries, log_raw=args.log_raw, time_hint=hint,
                       nav=args.nav, spp_options=spp, enu=bool(args.enu),
                       time_format=args.time_format, idle_gc=True, geoid=geoid)


class _JsonLog:
    """--json: log messages as objects too, so that stderr stays one JSON object a line."""

    def format(self, record) -> str:
        return json.dumps({"log": record.levelname.lower(), "message": record.getMessage()})


def summary_text(st) -> str:
    """The last lines of a session on stderr: epochs per status, latency over the whole
    session, rejects, reconnects, late base epochs, each stream's observation source, and
    the most frequent reasons of the unsolved and single epochs."""
    counts = ", ".join(f"{k} {st.counts[k]}" for k in ("fix", "float", "dgps", "single",
                                                       "none") if st.counts.get(k))
    lat = (f"latency p50 {st.latency_ms_p50:.1f} ms, max {st.latency_ms_max:.1f} ms"
           if math.isfinite(st.latency_ms_p50) else "no latency (no solution written)")
    if math.isfinite(st.latency_ms_p50) and not all(s.realtime for s in st.streams if s.role == "rover"):
        # the whole file is in at once, so an epoch's latency is mostly its wait behind the
        # epochs before it: a figure a user would take for the engine's is not one
        lat += " (a speed=max replay: time queued behind earlier epochs; speed=1 or 10 for real-time latency)"
    text = (f"coopland live: {st.epochs} epochs ({counts or 'none solved'}); {lat}; rejects "
            f"{st.rejects} B; reconnects {st.reconnects}"
            + (f"; base late {st.counts['base_late']}" if st.counts.get("base_late") else ""))
    for s in st.streams:
        if s.source:
            other = ", ".join(f"{k} ({n} epochs)" for k, n in s.dropped.items())
            text += (f"\n  {s.role} source: {s.source} ({s.epochs} epochs"
                     + (f"; not used: {other})" if other else ")"))
    # why epochs had no solution or only a single-point one, as post's summary says it
    for status, word in (("none", "unsolved"), ("single", "single")):
        for why, n in list(st.reasons.get(status, {}).items())[:5]:
            text += f"\n  {word}: {n} x {why}"
    return text


def run(args) -> int:
    import logging

    log = logging.getLogger("coopland.live")
    # the handler lives for this run only: one left behind would keep writing to the stderr
    # (and in the format) of a run that has ended when run() is called again in one process
    h = None
    if not log.handlers:
        h = logging.StreamHandler(sys.stderr)
        h.setFormatter(_JsonLog() if args.json else
                       logging.Formatter("coopland live: %(message)s"))
        log.addHandler(h)
        saved = log.level, log.propagate
        log.setLevel(logging.INFO)
        log.propagate = False
    try:
        return _run(args)
    finally:
        if h is not None:
            log.removeHandler(h)
            log.setLevel(saved[0])
            log.propagate = saved[1]


def _run(args) -> int:
    session = _session(args)
    stopped = []

    def on_signal(signum, _frame):
        stopped.append(signum)
        session.stop()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    tty = sys.stderr.isatty() and not args.json
    try:
        session.start()
        while not session.wait(1.0):
            if not args.quiet:
                st = session.status()
                line = json.dumps(st.to_dict()) if args.json else st.line()
                sys.stderr.write(("\r\033[K" + line) if tty else line + "\n")
                sys.stderr.flush()
    finally:
        session.close()
        for s, h in old.items():
            signal.signal(s, h)
    st = session.status(window_s=float("inf"))
    if tty and not args.quiet:
        sys.stderr.write("\n")
    if args.json:
        print(json.dumps({"summary": True, **st.to_dict()}), file=sys.stderr)
    else:
        print(summary_text(st), file=sys.stderr)
    if stopped:
        return 0
    if session.error:
        print(f"coopland live: error: {session.error}", file=sys.stderr)
        return 2
    return 0 if st.epochs else 1
