"""Shared helper of the tests that solve a simulated u-blox pair (gnss.sim.ublox_logs): the
pair written and both logs read, each with the pair's navigation file merged in."""

from __future__ import annotations

from pathlib import Path

from gnss.io.reader import read_log


def read_sim_pair(folder: Path, kind: str, seconds: int):
    """(the UbloxPair, rover LogData, base LogData) of a ``kind`` ("static", "drive") pair of
    ``seconds`` written into ``folder``."""
    from gnss.sim.ublox_logs import write_ublox_pair

    p = write_ublox_pair(folder, kind, seconds)
    r, b, n = read_log(p.rover), read_log(p.base), read_log(p.nav)
    r.nav.merge(n.nav)
    b.nav.merge(n.nav)
    return p, r, b
