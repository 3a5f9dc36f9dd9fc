"""A RINEX observation or navigation file read into the same :class:`LogData` as binary logs."""

from __future__ import annotations

from pathlib import Path

from gnss.io.events import Problem, StationInfo
from gnss.io.logdata import LogData
from gnss.io.rinex import read_rinex_nav, read_rinex_obs, sniff


def read_rinex_log(path: Path):
    """Read ``path`` (RINEX 2.1x/3.0x observation or navigation) into a ``LogData``.

    Line-level problems are reported as ``Problem(offset=line number, reason)``."""
    kind = sniff(path)
    data = LogData(str(path), f"RINEX {kind.version:.2f} {kind.file_type}", path.stat().st_size)
    if kind.file_type == "O":
        f = read_rinex_obs(path)
        data.epochs = f.epochs
        if f.header.approx_pos is not None:
            data.stations[0] = StationInfo(0, tuple(f.header.approx_pos),
                                           f.header.antenna_delta_hen[0], f.header.antenna_type,
                                           f.header.receiver_type, "RINEX APPROX POSITION XYZ")
        data.messages = {"RINEX observation epochs": len(f.epochs)}
        if f.events:
            data.messages["RINEX special events skipped"] = f.events
        rejects = f.rejects
    else:
        f = read_rinex_nav(path)
        data.nav = f.store
        data.messages = {f"RINEX nav {s}": n for s, n in sorted(f.records.items())}
        if f.duplicates:
            data.problems.append(Problem(0, f"{f.duplicates} navigation records repeat one "
                                            "already read (same satellite and issue): not counted"))
        for reason, n in f.skipped.items():
            data.problems.append(Problem(0, f"{n} navigation records skipped: {reason}"))
        rejects = f.rejects
    data.problems += [Problem(r.line, f"line {r.line}: {r.reason}") for r in rejects]
    return data
