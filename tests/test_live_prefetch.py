"""The live engine computes a rover epoch's rows when the rover epoch arrives (off the latency
path while its base epoch is on the way); navigation data arriving in between must not be
missed: the answers stay those of computing the rows in the update."""

from __future__ import annotations

import numpy as np

from gnss.models.ephemeris import EphemerisStore
from gnss.rtk import RtkOptions, RtkSolver
from live_helpers import STR17, STR17_ECEF, STR24
from tools.live import LiveSession
from tools.live.streams import Item


def _item(obj) -> Item:
    return Item(obj, 0.0, 0.0, 0.0)


def _engine(r, b, opts) -> LiveSession:
    """A session whose engine is driven by hand (no threads): the solver start() makes."""
    s = LiveSession(f"file:{r}?speed=max", f"file:{b}?speed=max", opts)
    s._solver = RtkSolver(opts)
    s._records.attach(s._solver)
    return s


def test_rows_prefetched_before_new_ephemerides_are_computed_again():
    from conftest import shared_file
    from gnss.io.reader import read_log

    r, b = shared_file(STR24), shared_file(STR17)
    rl, bl = read_log(r), read_log(b)
    nav = EphemerisStore()
    nav.merge(rl.nav)
    nav.merge(bl.nav)
    base = bl.epochs[200]
    rover = next(e for e in rl.epochs if abs(e.time - base.time) < 1e-3)
    opts = RtkOptions(base_pos=STR17_ECEF)
    ref = RtkSolver(opts).update(rover, base, nav)
    assert ref.ok and ref.ns >= 10

    # the rover epoch first (prefetched with no ephemeris known), then the ephemerides
    s = _engine(r, b, opts)
    s._apply("rover", _item(rover))
    assert s._solver._rows.prefetched
    for eph in nav.all():
        s._apply("base", _item(eph))
    s._apply("base", _item(base))
    s._solve(s._pending, False)
    got = s._last.solution
    assert got.status == ref.status and got.ns == ref.ns
    assert np.max(np.abs(got.pos - ref.pos)) < 1e-9

    # navigation data first: the prefetched rows are the ones the update uses
    s = _engine(r, b, opts)
    for eph in nav.all():
        s._apply("base", _item(eph))
    s._apply("rover", _item(rover))
    rows = s._solver._rows.prefetched[id(rover)][2]
    s._apply("base", _item(base))
    taken = []
    orig = s._solver._rows.rows
    s._solver._rows.rows = lambda ep, nv: taken.append(orig(ep, nv)) or taken[-1]
    s._solve(s._pending, False)
    assert not s._solver._rows.prefetched and taken == [rows]   # taken by the update
    got = s._last.solution
    assert got.status == ref.status and np.max(np.abs(got.pos - ref.pos)) < 1e-9
