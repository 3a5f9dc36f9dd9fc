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


def test_rover_epochs_are_prefetched_once_in_order(shared, monkeypatch):
    """post_process evaluates every rover epoch's satellites in advance, each once and in
    order, and the solutions are those of the plain per-epoch path."""
    from gnss.io.reader import read_log
    from gnss.rtk import RtkOptions, RtkSolver, post_process

    d = "rtklib/rinex/"
    rover, base = read_log(shared(d + "07590920.05o")), read_log(shared(d + "30400920.05o"))
    rover.nav.merge(read_log(shared(d + "07590920.05n")).nav)
    rover = type(rover)(**{**rover.__dict__, "epochs": rover.epochs[10:40:3]})
    opt = RtkOptions(base_pos=(-3978241.958, 3382840.234, 3649900.853))
    fetched = []
    orig = RtkSolver.prefetch_rover
    monkeypatch.setattr(RtkSolver, "prefetch_rover",
                        lambda self, eps, nav: fetched.extend(eps) or orig(self, eps, nav))
    from gnss.rtk.rover_rows import RoverRows

    used = []
    rows = RoverRows.rows
    monkeypatch.setattr(RoverRows, "rows",
                        lambda self, r, nav: used.append(id(r) in self.prefetched) or
                        rows(self, r, nav))
    sols = post_process(rover, base, opt)
    assert [id(e) for e in fetched] == [id(e) for e in rover.epochs] and all(used)
    monkeypatch.setattr(RtkSolver, "prefetch_rover", lambda self, eps, nav: None)
    plain = post_process(rover, base, opt)
    assert [s.status for s in sols] == [s.status for s in plain]
    assert max(float(np.abs(a.pos - b.pos).max()) for a, b in zip(sols, plain)) < 1e-6


def test_a_kept_base_epoch_imposes_its_ephemeris_issues_on_later_rover_epochs(shared):
    """The rover is evaluated with its own ephemeris choice and the base moved from it; a base
    epoch kept for later rover epochs (no newer one yet) was made with the issues of the first:
    when a later rover epoch would pick another issue (a new ephemeris), its rows are made
    again with the base's, or the clock difference between issues would enter the single
    differences."""
    from gnss.io.reader import read_log
    from gnss.rtk import RtkOptions, RtkSolver

    d = "rtklib/rinex/"
    rover, base = read_log(shared(d + "07590920.05o")), read_log(shared(d + "30400920.05o"))
    nav = read_log(shared(d + "07590920.05n")).nav
    r1, r2 = rover.epochs[10], rover.epochs[11]
    b1 = min(base.epochs, key=lambda e: abs(e.time - r1.time))
    s = RtkSolver(RtkOptions(base_pos=(-3978241.958, 3382840.234, 3649900.853)))
    s.update(r1, b1, nav)
    kept = s._base_zd.ephs
    rr = s._rows
    assert rr.same_issues(rr.rows(r2, nav), r2, nav, s._base_zd).ephs == \
        {k: kept[k] for k in rr.rows(r2, nav).ephs if k in kept}
    sat = sorted(kept)[0]
    new = dataclasses.replace(kept[sat], iode=(kept[sat].iode + 1) % 256, toe=r2.time)
    assert nav.add(new)
    own = rr.rows(r2, nav)
    assert own.ephs[sat] is new
    fixed = rr.same_issues(own, r2, nav, s._base_zd)
    assert fixed is not own and fixed.ephs[sat] is kept[sat]
    assert all(fixed.ephs[k] is kept[k] for k in fixed.ephs if k in kept)
    same = [k for k in own.ephs if k != sat]
    i_own = [i for i, k in enumerate(own.sat.tolist()) if k != sat]
    i_fix = [i for i, k in enumerate(fixed.sat.tolist()) if k != sat]
    assert same and np.array_equal(own.sat_pos[i_own], fixed.sat_pos[i_fix])
    assert not np.allclose(own.sat_pos[own.sat == sat], fixed.sat_pos[fixed.sat == sat])


def test_deferred_updates_and_prepared_rover_epochs_give_the_same_bits(shared, monkeypatch):
    """Live runs each update with ``defer=True`` (the hold of the fix and the dropping of
    stale ambiguities after the solution is out, by ``finish``) and prepares each rover epoch
    (rows, slip detection, time update and rover model) before its base epoch arrives; post
    does neither. Same bits, also when a prepared epoch's rows are made again (new navigation
    data), a prepared epoch is never updated (the detector is put back), the base position
    changes in between or the last update's deferred step is still pending (the time update
    made ahead is then not taken)."""
    from gnss.io.reader import read_log
    from gnss.rtk import RtkOptions, RtkSolver
    from gnss.rtk.post import match_base, merged_nav
    from gnss.rtk.time_update import Ahead

    taken = []
    valid_for = Ahead.valid_for
    monkeypatch.setattr(Ahead, "valid_for", lambda self, *a: taken.append(valid_for(self, *a))
                        or taken[-1])

    d = "swift-gnss-converters/week-rollover-"
    rover, base = read_log(shared(d + "STR24.rtcm3")), read_log(shared(d + "STR17.rtcm3"))
    nav = merged_nav(rover, base)
    opt = RtkOptions(mode="kinematic", base_pos=base.station_ecef)
    eps = rover.epochs[:160]
    idx = match_base([e.time.seconds for e in eps], [e.time.seconds for e in base.epochs])

    def run(live: bool):
        s, out, last = RtkSolver(opt), [], -1
        for n, (ep, k) in enumerate(zip(eps, idx)):
            b = base.epochs[k] if k >= 0 and k != last else None
            last = k if b is not None else last
            if live:
                if n % 17 == 5:   # prepared, then not updated: as if it had not been
                    s.prepare_rover(eps[n + 1], nav)
                s.prepare_rover(ep, nav)
                if n % 11 == 3:   # new navigation data in between: rows made again
                    s.prefetch_rover([], nav)
            if n in (80, 81):     # a new 1005/1006 after the rover epoch came
                s.set_base_position(np.asarray(base.station_ecef) + [0.01 * (n - 79), 0, 0])
            out.append(s.update(ep, b, nav, defer=live))
            if live and n % 2:
                s.finish()        # else the next update does it first
        s.finish()
        return out, s

    post, sp = run(False)
    assert not taken
    live, sl = run(True)
    # taken where the last update was finished (odd n) and the base position stayed
    assert 60 < sum(taken) < 80 and not all(taken), (sum(taken), len(taken))
    assert sum(p.status == 1 for p in post) > 100 and sp.stats["hold_updates"] > 50
    assert [p.status for p in post] == [q.status for q in live]
    assert all(np.array_equal(p.pos, q.pos) and np.array_equal(p.cov, q.cov) and
               p.time == q.time for p, q in zip(post, live))
    assert sp.stats == sl.stats and sp._slip_r.counts == sl._slip_r.counts
    assert np.array_equal(sp.st.x, sl.st.x) and np.array_equal(sp.st.P, sl.st.P)
