"""The zero-difference shortcuts of gnss.rtk.zd give what the plain evaluation gives: the cached
ephemeris selection (also for satellites without a usable issue: unhealthy, too old, none) is
nav.select's pick and reason at every time, and the other receiver's satellite states moved a
few milliseconds (clock-steered receivers) are the orbit evaluated there to well below a
micrometre."""

import dataclasses

import numpy as np
import pytest

from gnss.models.ephemeris import EphemerisStore
from gnss.models.orbit import satellite_states, select_ephemerides
from gnss.obs import CLIGHT
from gnss.rtk import zd
from gnss.time import GPSTime


def _nav(shared):
    from gnss.io.reader import read_log

    return read_log(shared("rtklib/rinex/07590920.05n")).nav


def test_cached_selection_is_select_ephemerides_at_every_time(shared):
    src = _nav(shared)
    nav = EphemerisStore()
    sats = sorted(src.ephs)
    for s in sats:
        for e in src.ephs[s].values():
            # make one satellite's issues unhealthy, and leave one without any
            nav.add(dataclasses.replace(e, health=1) if s == sats[0] else e)
    sats = sats + ["G99"]
    first = min(e.toe.seconds for e in nav.all())
    zd._SELECTED.clear()
    seen = {"unhealthy": 0, "no ephemeris": 0, "ephemeris too old": 0, "picked": 0}
    # from before the first toe - 2 h (too old) over the day, 7 min steps (several per issue)
    for ts in np.arange(first - 9000.0, first + 90000.0, 420.0):
        t = GPSTime.from_seconds(float(ts))
        got, why = zd._select_ephemerides(nav, sats, t)
        want, why0 = select_ephemerides(nav, sats, t)
        assert [g is w for g, w in zip(got, want)] == [True] * len(sats), ts
        assert why == why0 and list(why) == list(why0)
        for w in why.values():
            seen[w] += 1
        seen["picked"] += sum(e is not None for e in got)
    assert all(v > 0 for v in seen.values()), seen


def test_cached_selection_follows_a_growing_store(shared):
    src = _nav(shared)
    sat = sorted(src.ephs)[1]
    issues = sorted(src.ephs[sat].values(), key=lambda e: e.toe.seconds)
    nav = EphemerisStore()
    nav.add(issues[0])
    zd._SELECTED.clear()
    t = GPSTime.from_seconds(issues[-1].toe.seconds)
    assert zd._select_ephemerides(nav, [sat], t) == ([None], {sat: "ephemeris too old"})
    nav.add(issues[-1])   # the store grew: the cached "none" must not stick
    got, why = zd._select_ephemerides(nav, [sat], t)
    assert got == [issues[-1]] and why == {}


@pytest.mark.parametrize("dt_ms", [2.0, 4.0, 9.0, 40.0])
def test_states_moved_milliseconds_match_the_orbit(shared, dt_ms):
    nav = _nav(shared)
    sats = sorted(nav.ephs)
    t_b = GPSTime.from_seconds(min(e.toe.seconds for e in nav.all()) + 1800.0)
    ephs, _ = select_ephemerides(nav, sats, t_b)
    sats = [s for s, e in zip(sats, ephs) if e is not None]
    ephs = [e for e in ephs if e is not None]
    pr = np.linspace(20.2e6, 24.9e6, len(sats))
    base = zd.ZdObs(t_b, *([None] * 12), {}, None)
    _, _, base.states = zd._states(base, sats, ephs, pr, None)
    t_r = t_b + dt_ms * 1e-3
    rover = zd.ZdObs(t_r, *([None] * 12), {}, None)
    pr_r = pr + 1500.0
    pos, clk, _ = zd._states(rover, sats, ephs, pr_r, base)
    # the orbit evaluated at the rover's transmit time (clock applied as zd does)
    st = satellite_states(ephs, t_r, -pr_r / CLIGHT)
    want = st.pos - st.vel * st.clk[:, None]
    err = np.abs(pos - want).max()
    assert err < 3e-7, err
    assert np.abs(clk - (st.clk - st.drift * st.clk)).max() < 1e-15
    if dt_ms >= 4.0:   # the linear move alone would be off by tens of micrometres
        st_b = satellite_states(ephs, t_b, -pr / CLIGHT)
        lin = (st_b.pos - st_b.vel * st_b.clk[:, None]) + st_b.vel * (dt_ms * 1e-3 - 1500.0
                                                                     / CLIGHT)
        assert np.abs(lin - want).max() > 3 * err


def test_only_matched_base_epochs_are_prefetched(shared, monkeypatch):
    """post_process evaluates satellites in advance only for base epochs some rover epoch
    uses (a base log running on after the rover's, or at a higher rate, costs nothing), and
    the solutions are those of the plain per-epoch path."""
    from gnss.io.reader import read_log
    from gnss.rtk import RtkOptions, RtkSolver, post_process

    d = "rtklib/rinex/"
    rover, base = read_log(shared(d + "07590920.05o")), read_log(shared(d + "30400920.05o"))
    rover.nav.merge(read_log(shared(d + "07590920.05n")).nav)
    rover = type(rover)(**{**rover.__dict__, "epochs": rover.epochs[10:40:3]})
    opt = RtkOptions(base_pos=(-3978241.958, 3382840.234, 3649900.853))
    fetched = []
    orig = RtkSolver.prefetch_base
    monkeypatch.setattr(RtkSolver, "prefetch_base",
                        lambda self, eps, nav: fetched.extend(eps) or orig(self, eps, nav))
    used = []
    upd = RtkSolver.update
    monkeypatch.setattr(RtkSolver, "update",
                        lambda self, r, b, nav: (b is not None and used.append(b)) or
                        upd(self, r, b, nav))
    sols = post_process(rover, base, opt)
    assert len(used) == len(rover.epochs) and [id(e) for e in fetched] == [id(e) for e in used]
    monkeypatch.setattr(RtkSolver, "prefetch_base", lambda self, eps, nav: None)
    plain = post_process(rover, base, opt)
    assert [s.status for s in sols] == [s.status for s in plain]
    assert max(float(np.abs(a.pos - b.pos).max()) for a, b in zip(sols, plain)) < 1e-6
