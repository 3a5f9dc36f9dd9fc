"""A base epoch the solver is not given (the base logs faster than the rover, or the rover is
thinned by --interval) still passes on its loss-of-lock flags: the slip tests compare given
epochs only. Post (gnss.rtk.post) and live (tools.live.matching.BaseMatcher) skip the same
epochs."""

import copy
from pathlib import Path

from gnss.io.reader import read_log
from gnss.io.window import TimeWindow
from gnss.obs import LLI_SLIP
from gnss.rtk import RtkOptions, RtkSolver, post_process
from tools.live.matching import BaseMatcher

DATA = Path(__file__).resolve().parent.parent / "data"
ROVER, BASE = DATA / "sample_rover.rtcm3", DATA / "sample_base.rtcm3"


def _resets(flag_at: float | None):
    r, b = read_log(ROVER), read_log(BASE)
    r.epochs = TimeWindow(interval_s=10.0).apply(r.epochs)      # base 1 Hz, rover every 10 s
    b.epochs = copy.deepcopy(b.epochs)
    sat = "G07"
    if flag_at is not None:
        ep = next(e for e in b.epochs if e.time.tow == flag_at)
        for sig in ep.sats[sat].signals.values():
            sig.lli |= LLI_SLIP
    solver = RtkSolver(RtkOptions())
    sols = post_process(r, b, RtkOptions(), solver=solver)
    return solver.resets.get(sat, 0), len(sols)


def test_a_flag_in_a_skipped_base_epoch_resets_the_ambiguity():
    clean, n = _resets(None)
    flagged, _ = _resets(36055.0)        # between the base epochs used at 36050 and 36060
    assert n == 12 and flagged > clean


def test_live_skips_the_epochs_post_skips():
    b = read_log(BASE).epochs[:30]       # 36000 .. 36029, 1 Hz
    m = BaseMatcher()
    for e in b:
        m.add(e)
    new, _ = m.select(b[0].time.seconds)
    assert new is b[0] and m.skipped == []             # the first: nothing before it counts
    new, _ = m.select(b[10].time.seconds)
    assert new is b[10] and m.skipped == b[1:10]
    new, _ = m.select(b[10].time.seconds + 0.5)
    assert new is None and m.skipped == []             # the same base epoch again
    new, _ = m.select(b[20].time.seconds)
    assert new is b[20] and m.skipped == b[11:20]
