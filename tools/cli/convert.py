"""``coopland convert LOG -o DIR``: a UBX / RTCM3 / RINEX log as RINEX 3.04 observation and
navigation files, so other tools (RTKLIB, georinex, gLAB) can read it."""

from __future__ import annotations

from pathlib import Path

from tools.cli.logargs import add_log_args, load, make_output_dir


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
    wrote = []
    if d.epochs:
        st = next(iter(d.stations.values()), None)
        head = RinexObsHeader(program="coopland", marker_name=stem[:60],
                              approx_pos=d.station_ecef,
                              antenna_type=st.antenna if st else "",
                              receiver_type=st.receiver if st else "")
        obs = out / f"{stem}_MO.rnx"
        write_rinex_obs(obs, d.epochs, head)
        wrote.append(f"{obs} ({len(d.epochs)} epochs)")
    if len(d.nav):
        nav = out / f"{stem}_MN.rnx"
        write_rinex_nav(nav, d.nav)
        wrote.append(f"{nav} ({len(d.nav)} ephemerides)")
    if not wrote:
        raise ValueError(f"{d.path}: no observations or ephemerides to convert "
                         f"({d.rejected_bytes} bytes rejected; see `coopland info`)")
    for w in wrote:
        print(f"wrote {w}")
    if d.rejected_bytes or d.problems:
        print(f"note: {d.rejected_bytes} bytes rejected, {len(d.problems)} problems "
              "(`coopland info` lists them)")
    return 0
