"""``coopland info LOG``: what a receiver log holds, and everything that was rejected."""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from typing import TYPE_CHECKING

from tools.cli.logargs import add_log_args, load


def register(sub) -> None:
    p = sub.add_parser("info", help="summarise a UBX / RTCM3 / RINEX log",
                       description="Message counts, epochs, time span, constellations and signals, "
                                   "ephemerides, station position, and every rejected byte range.")
    add_log_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--max-rejects", type=int, default=50,
                   help="rejected ranges listed in the text output (all in --json; default 50)")
    p.set_defaults(func=run)


if TYPE_CHECKING:  # gnss.io (and numba with it) is imported when the command runs
    from gnss.io.logdata import LogData


def summarise(d: LogData) -> dict:
    """The machine-readable summary printed by ``info --json``."""
    signals: dict[str, set[str]] = defaultdict(set)
    sats: dict[str, set[str]] = defaultdict(set)
    for ep in d.epochs:
        for sat, so in ep.sats.items():
            sats[sat[0]].add(sat)
            signals[sat[0]].update(so.signals)
    eph = Counter(e.sat[0] for e in d.nav.all())
    return {
        "file": d.path,
        "format": d.format,
        "bytes": d.size,
        "epochs": len(d.epochs),
        "first_epoch": d.epochs[0].time.iso() if d.epochs else None,
        "last_epoch": d.epochs[-1].time.iso() if d.epochs else None,
        "span_s": round(d.epochs[-1].time - d.epochs[0].time, 3) if d.epochs else 0.0,
        "messages": d.messages,
        "systems": {s: {"satellites": len(sats[s]), "signals": sorted(signals[s])}
                    for s in sorted(sats)},
        "ephemerides": len(d.nav),
        "ephemerides_by_system": dict(sorted(eph.items())),
        "ionosphere": d.nav.iono is not None,
        "station_ecef_m": list(d.station_ecef) if d.station_ecef else None,
        "stations": [{"id": s.station_id, "ecef_m": list(s.ecef) if s.ecef else None,
                      "antenna_height_m": s.antenna_height_m, "antenna": s.antenna,
                      "receiver": s.receiver, "source": s.source} for s in d.stations.values()],
        "receiver_solutions": len(d.pvt),
        "receiver": d.receiver.receiver if d.receiver else None,
        "sources": [r.to_dict() for r in d.sources],
        "time_hint": d.time_hint.iso() if d.time_hint else None,
        "rejected_bytes": d.rejected_bytes,
        "rejects": [{"offset": r.offset, "length": r.length, "reason": r.reason}
                    for r in d.rejects],
        "problems": [{"offset": p.offset, "reason": p.reason} for p in d.problems],
    }


def run(args) -> int:
    from gnss.obs import SYSTEM_NAMES

    d = load(args)
    s = summarise(d)
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"{s['file']}: {s['format']}, {s['bytes']} bytes")
    if s["epochs"]:
        print(f"observation epochs: {s['epochs']}  {s['first_epoch']} .. {s['last_epoch']} GPST "
              f"({s['span_s']:.0f} s)")
    else:
        print("observation epochs: 0")
    for sysl, v in s["systems"].items():
        print(f"  {SYSTEM_NAMES.get(sysl, sysl):8s} {v['satellites']:3d} satellites, signals "
              f"{' '.join(v['signals'])}")
    print("messages:")
    for k, v in s["messages"].items():
        print(f"  {k:28s} {v}")
    by = ", ".join(f"{SYSTEM_NAMES.get(k, k)} {v}" for k, v in s["ephemerides_by_system"].items())
    print(f"ephemerides: {s['ephemerides']}" + (f" ({by})" if by else ""))
    for st in s["stations"]:
        pos = ("ECEF " + " ".join(f"{x:.4f}" for x in st["ecef_m"])) if st["ecef_m"] else "no position"
        extra = " ".join(x for x in (st["antenna"], st["receiver"]) if x)
        print(f"station {st['id']}: {pos} m {extra} [{st['source']}]")
    if s["receiver"]:
        print(f"receiver: {s['receiver']} [{d.receiver.source}]")
    if len(s["sources"]) > 1 or any(r["doppler"]["verdict"] not in ("ok", "none", "too few")
                                    for r in s["sources"]):
        print("observation sources:")
        for r in s["sources"]:
            dop = r["doppler"]
            print(f"  {r['name']:28s} {r['epochs']:7d} epochs  {r['first_epoch']} .. "
                  f"{r['last_epoch']}  {'USED' if r['used'] else 'not used'}, Doppler "
                  f"{dop['verdict']} ({dop['agree']}/{dop['checks']} agree with the phase)")
    print(f"rejected: {s['rejected_bytes']} bytes in {len(s['rejects'])} ranges")
    for r in s["rejects"][:args.max_rejects]:
        print(f"  offset {r['offset']:>10d}  {r['length']:>7d} bytes  {r['reason']}")
    if len(s["rejects"]) > args.max_rejects:
        print(f"  ... {len(s['rejects']) - args.max_rejects} more (see --json)")
    if s["problems"]:
        reasons = Counter(p["reason"] for p in s["problems"])
        print(f"problems: {len(s['problems'])}")
        for reason, n in reasons.most_common(args.max_rejects):
            first = next(p["offset"] for p in s["problems"] if p["reason"] == reason)
            # offset -1: a finding about the whole log (sources, Doppler), not one frame
            print(f"  {n:6d} x {reason}" + (f" (first at {first})" if first >= 0 else ""))
    return 0
