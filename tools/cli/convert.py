"""``coopland convert LOG -o DIR``: a UBX / RTCM3 / RINEX log as RINEX 3.04 observation and
navigation files, so other tools (RTKLIB, georinex, gLAB) can read it."""

from __future__ import annotations

from pathlib import Path

from tools.cli.logargs import add_log_args, load, make_output_dir
from tools.cli.outfiles import Outputs


def register(sub) -> None:
    p = sub.add_parser("convert", help="convert a log to RINEX 3.04 observation + navigation",
                       description="Writes DIR/<name>_MO.rnx (observations) and DIR/<name>_MN.rnx "
                                   "(mixed navigation) from a UBX, RTCM3 or RINEX log.")
    add_log_args(p)
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder (created)")
    p.set_defaults(func=run)


def run(args) -> int:
    from gnss.io.rinex import RinexObsHeader, write_rinex_nav, write_rinex_obs

    d = load(args, progress=True)
    out = make_output_dir(args.out)
    stem = Path(d.path).name.split(".")[0]
    # an epoch whose every satellite record was rejected (e.g. a RINEX 3 file without SYS / # /
    # OBS TYPES lines) carries nothing: writing it would make a complete-looking empty file
    epochs = [ep for ep in d.epochs if ep.sats]
    empty = len(d.epochs) - len(epochs)
    if d.epochs and not epochs and not len(d.nav):
        first = d.problems[0].reason if d.problems else "no satellite records"
        raise ValueError(f"{d.path}: {len(d.epochs)} epochs but no satellite observations to convert "
                         f"({len(d.problems)} problems, first: {first}; see `coopland info`)")
    files = {"observations": out / f"{stem}_MO.rnx" if epochs else None,
             "navigation": out / f"{stem}_MN.rnx" if len(d.nav) else None}
    if not any(files.values()):
        raise ValueError(f"{d.path}: no observations or ephemerides to convert "
                         f"({d.rejected_bytes} bytes rejected; see `coopland info`)")
    wrote = []
    with Outputs(files, inputs=[d.path]) as o:
        if epochs:
            st = next(iter(d.stations.values()), None)
            head = RinexObsHeader(program="coopland", marker_name=stem[:60],
                                  approx_pos=d.station_ecef,
                                  antenna_type=st.antenna if st else "",
                                  receiver_type=st.receiver if st else "")
            write_rinex_obs(o.tmp("observations"), epochs, head)
            wrote.append(f"{files['observations']} ({len(epochs)} epochs)")
        if len(d.nav):
            write_rinex_nav(o.tmp("navigation"), d.nav)
            wrote.append(f"{files['navigation']} ({len(d.nav)} ephemerides)")
    for w in wrote:
        print(f"wrote {w}")
    if empty:
        print(f"note: {empty} epochs without any satellite observation not written")
    if d.rejected_bytes or d.problems:
        print(f"note: {d.rejected_bytes} bytes rejected, {len(d.problems)} problems "
              "(`coopland info` lists them)")
    return 0
