"""``coopland fly``: the landing flown on a real autopilot over MAVLink (tools.fly)."""
from __future__ import annotations

import json
import math
import sys

EXIT_LANDED, EXIT_REFUSED, EXIT_HANDED_BACK, EXIT_NOT_LANDED = 0, 2, 3, 4


def run(a) -> int:
    # pymavlink and the controllers are loaded only for this command
    from tools.fly.estimator import EstimatorConfig
    from tools.fly.flightlog import FlightLog
    from tools.fly.live_platform import LivePlatform, parse_live_spec
    from tools.fly.platform import MavlinkPlatform, parse_platform
    from tools.fly.preflight import FlyRefused, takeoff
    from tools.fly.runtime import FlightRuntime, FlyOptions, make_clock
    from tools.fly.session import open_session
    from tools.fly.vehicle import MavlinkVehicle
    from tools.fly.mapping import ArduCopterMapping, Px4Mapping
    from tools.fly.models import load_model

    spec = parse_platform(a.platform)  # ValueError: named by tools.cli.main
    clock = make_clock(a.clock)
    if spec.kind == "live" and clock.name != "wall":
        print("coopland fly: error: --platform live: needs --clock wall (GNSS time runs at the wall clock's rate)",
              file=sys.stderr)
        return EXIT_REFUSED
    say = (lambda s: print(s, flush=True)) if not a.quiet else (lambda s: None)
    try:
        ses = open_session(a.vehicle, clock, spec.sysid, a.vehicle_sysid, truth=a.truth)
    except FlyRefused as exc:
        print(f"coopland fly: refused: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    except TimeoutError as exc:
        print(f"coopland fly: error: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    link, tel = ses.link, ses.tel
    if ses.refused_streams:
        say("warning: autopilot refused streams: " + "; ".join(ses.refused_streams))
    log = FlightLog(a.log)
    rt = platform = None
    try:
        landed_height = a.landed_height
        if a.takeoff is not None:
            if spec.kind == "live":
                platform = LivePlatform(parse_live_spec(spec.rest), tel, clock, deck_height_m=a.deck_height)
                if landed_height is None and tel.st("vehicle").landed_state == 1:
                    landed_height = platform.measure_landed_height(link)
            elif landed_height is None:
                link.wait(lambda: ("vehicle", "position") in tel.latest and ("platform", "position") in tel.latest,
                          10.0, "vehicle and platform positions")
                vp, pp = tel.latest[("vehicle", "position")], tel.latest[("platform", "position")]
                if tel.st("vehicle").landed_state == 1:
                    landed_height = vp.alt - pp.alt  # standing on the deck: what it reads there
            if landed_height is not None and a.landed_height is None:
                say(f"landed height measured on the deck: {landed_height:.3f} m")
            takeoff(link, tel, ses.sysid, ses.profile, a.takeoff)
            say(f"took off to {a.takeoff:g} m")
        if spec.kind == "live":
            if platform is None:
                platform = LivePlatform(parse_live_spec(spec.rest), tel, clock, deck_height_m=a.deck_height)
            platform.set_landed_height(landed_height or 0.0)
        else:
            platform = MavlinkPlatform(link, tel, spec.sysid, spec.commandable, pos_sigma_m=a.platform_sigma,
                                       vel_sigma_mps=a.platform_sigma, deck_height_m=a.deck_height)
        opts = FlyOptions(controller=a.controller, max_time_s=a.max_time, guid_timeout_s=a.guid_timeout,
                          model=load_model(a.model), drag=a.drag, cut_height_m=a.cut_height,
                          psi0=None if a.psi0 is None else math.radians(a.psi0),
                          estimator=EstimatorConfig(landed_height_m=landed_height or 0.0, nav_latency_s=a.nav_latency))
        mapping = ArduCopterMapping() if ses.profile.name == "arducopter" else Px4Mapping()
        vehicle = MavlinkVehicle(link, tel, ses.sysid, ses.profile, mapping, platform, dt=1.0 / opts.ctrl_hz)
        rt = FlightRuntime(link, tel, clock, vehicle, platform, opts, log, printer=say,
                           meta={"argv": sys.argv[1:], "vehicle_url": a.vehicle})
        rt.prepare()
        rt.engage(set_guided=a.guided)
        out = rt.run()
    except FlyRefused as exc:
        print(f"coopland fly: refused: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    finally:
        if rt is not None:
            rt.close()
        else:
            log.close()
        if platform is not None and hasattr(platform, "close"):
            platform.close()
        link.close()
    s = out.summary()
    say(json.dumps({k: s[k] for k in ("result", "reason", "attempts", "aborts", "time_to_land_s", "steps",
                                       "overruns", "missed_ticks", "step_ms_p50", "step_ms_p99")}))
    if out.landed:
        return EXIT_LANDED
    return EXIT_HANDED_BACK if out.result in ("handed_back", "interrupted") else EXIT_NOT_LANDED


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "fly", help="land on a moving platform with a real autopilot over MAVLink",
        description="Fly the landing on an ArduCopter (GUIDED; PX4 OFFBOARD untested) over MAVLink: the "
                    "cooperative EKF, the supervisor and the landing controller in a 10 Hz real-time loop. "
                    "The vehicle must be armed, flying and in GUIDED (or use --takeoff / --guided). Leaving "
                    "GUIDED hands control back at once. Exit status: 0 landed, 2 refused, 3 handed back, "
                    "4 not landed (gave up, timeout).")
    p.add_argument("--vehicle", required=True, metavar="URL",
                   help="pymavlink connection string: tcp:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT, "
                        "/dev/ttyACM0,BAUD ...")
    p.add_argument("--platform", required=True, metavar="SPEC",
                   help="mavlink:SYSID (the platform as a MAVLink system on the same link, predicted), "
                        "mavlink:SYSID,commandable (boat commands sent to it as velocity targets), "
                        "live:udp://[HOST]:PORT or live:tcp://HOST:PORT (coopland live --mode moving-base "
                        "--out json+udp://... / json+tcpsrv://...: the fixed baselines, predicted; needs --clock wall)")
    p.add_argument("--controller", choices=("mpc", "vhmpc", "pd"), default="mpc",
                   help="landing controller (default %(default)s)")
    p.add_argument("--clock", choices=("wall", "autopilot"), default="wall",
                   help="runtime clock: wall (monotonic; real flights) or autopilot (the vehicle's time_boot_ms; "
                        "SITL with --speedup > 1) (default %(default)s)")
    p.add_argument("--log", metavar="FLIGHT.jsonl", help="flight log (JSON lines; coopland report reads it)")
    p.add_argument("--takeoff", type=float, metavar="ALT",
                   help="arm and take off to ALT m first (GUIDED; measures --landed-height on the deck)")
    p.add_argument("--guided", action="store_true", help="switch the autopilot to GUIDED before engaging")
    p.add_argument("--landed-height", type=float, metavar="M",
                   help="vehicle's reported altitude minus the deck's when standing on it (default 0, "
                        "or measured by --takeoff)")
    p.add_argument("--deck-height", type=float, default=0.0, metavar="M",
                   help="deck above the platform's reported altitude (default %(default)s)")
    p.add_argument("--platform-sigma", type=float, default=0.05, metavar="M",
                   help="1-sigma of the platform's reported position (m) and velocity (m/s) (default %(default)s)")
    p.add_argument("--model", default="m100", metavar="NAME|FILE.toml",
                   help="vehicle's closed-loop model for the controller: m100 (thesis Table C.1, default), "
                        "arducopter-sitl (identified on ArduCopter SITL), or a TOML file of QuadParams fields")
    p.add_argument("--drag", type=float, metavar="K",
                   help="override the model's horizontal drag k_d (1/s); the flight report prints the value "
                        "each flight fits")
    p.add_argument("--nav-latency", type=float, default=0.0, metavar="S",
                   help="how much the autopilot's reported position lags its time stamp (default %(default)s; "
                        "ArduCopter SITL: 0.03)")
    p.add_argument("--cut-height", type=float, default=0.2, metavar="M",
                   help="height above the deck where the controller hands the last of the descent to the "
                        "autopilot at the touchdown rate (default %(default)s)")
    p.add_argument("--psi0", type=float, metavar="DEG",
                   help="controller's reference course, degrees from east CCW (default: the platform's)")
    p.add_argument("--max-time", type=float, default=300.0, metavar="S",
                   help="hand control back if not landed after S s (default %(default)s)")
    p.add_argument("--guid-timeout", type=float, default=0.5, metavar="S",
                   help="ArduCopter GUID_TIMEOUT for the flight, restored after (default %(default)s)")
    p.add_argument("--vehicle-sysid", type=int, metavar="N", help="vehicle's MAVLink system id (default: the first "
                                                                   "autopilot heard)")
    p.add_argument("--truth", action="store_true", help="log SITL's SIM_STATE truth beside the estimate")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=run)
