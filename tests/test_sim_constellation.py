"""The synthetic constellation against orbital facts: shells, periods, visibility, issues."""

import math

import numpy as np
import pytest

from gnss.geodesy import azel, ecef_to_geodetic, geodetic_to_ecef
from gnss.models.orbit import satellite_states
from gnss.sim.constellation import galileo_fnav, make_constellation
from gnss.time import GPSTime

T0 = GPSTime(2410, 36000.0)
SIDEREAL_DAY = 86164.0905


@pytest.fixture(scope="module")
def const():
    return make_constellation(T0, "GECR", seed=1)


def _pos(const, sat, t):
    return satellite_states([const.ephemeris(sat, t)], t).pos[0]


def test_shells(const):
    counts = {s: sum(1 for x in const.sats if x[0] == s) for s in "GECR"}
    assert counts == {"G": 31, "E": 24, "C": 24, "R": 24}
    radius = {"G": 26559.7e3, "E": 29599.8e3, "C": 27906.1e3, "R": 25508.2e3}
    incl = {"G": 55.0, "E": 56.0, "C": 55.0, "R": 64.8}
    sats = const.sats
    ephs = [const.ephemeris(s, T0) for s in sats]
    # one issue propagated over half a day: enough for the shape of the orbit
    track = np.stack([satellite_states(ephs, T0, dt).pos for dt in np.arange(0, 43200, 600.0)],
                     axis=1)
    for k, sat in enumerate(sats):
        r = np.linalg.norm(track[k], axis=1)
        assert abs(r.mean() - radius[sat[0]]) < 2e5, sat      # eccentricity ~0.006
        lat = np.degrees(ecef_to_geodetic(track[k])[:, 0])
        assert abs(np.abs(lat).max() - incl[sat[0]]) < 2.0, sat
    with pytest.raises(ValueError):
        make_constellation(T0, "GX")


def test_gps_ground_track_repeats_every_sidereal_day(const):
    # GPS: two revolutions per sidereal day, so the ECEF position repeats (to the delta_n drift)
    for sat in ("G01", "G10", "G25"):
        t1 = T0 + SIDEREAL_DAY / 2
        d = np.linalg.norm(_pos(const, sat, T0) - _pos(const, sat, T0 + SIDEREAL_DAY))
        half = np.linalg.norm(_pos(const, sat, T0) - _pos(const, sat, t1))
        assert d < 50e3 and half > 1e6


def test_visibility_is_realistic(const):
    rcv = geodetic_to_ecef([math.radians(48.0), math.radians(11.0), 500.0])
    for dt in range(0, 86400, 3 * 3600):
        t = T0 + float(dt)
        n = {}
        for s in "GEC":
            sats = [x for x in const.sats if x[0] == s]
            pos = satellite_states([const.ephemeris(x, t) for x in sats], t).pos
            _, el = azel(pos, rcv)
            n[s] = int((el > math.radians(10)).sum())
        assert 5 <= n["G"] <= 14 and 4 <= n["E"] <= 12 and 4 <= n["C"] <= 12, (dt, n)


def test_issues_every_two_hours_continuous(const):
    e1 = const.ephemeris("G05", T0)
    e2 = const.ephemeris("G05", T0 + 7200)
    assert e2.toe - e1.toe == 7200 and e2.iode == (e1.iode + 1) % 256
    assert e1.iodc % 256 == e1.iode
    assert const.ephemeris("G05", T0 + 3599.0) is e1
    # at the switch-over both issues describe the same orbit and clock (to the quantisation)
    for sat in ("G05", "E07", "C25"):
        tm = const.ephemeris(sat, T0).toe + 3600.0          # BeiDou's grid is 14 s later
        a = const.ephemeris(sat, tm - 1.0)
        b = const.ephemeris(sat, tm + 1.0)
        assert a.iode != b.iode
        sa, sb = satellite_states([a], tm), satellite_states([b], tm)
        assert np.linalg.norm(sa.pos - sb.pos) < 0.2
        # af1's 2^-43 s/s step over the hour to toc: a few 1e-10 s, as broadcast clocks jump
        assert abs(sa.clk - sb.clk)[0] < 4e-10
    bds = const.ephemeris("C25", T0)
    assert (bds.toe - 14.0).tow % 7200 == 0 and bds.toe_sys == (bds.toe - 14.0).tow
    st = const.store(T0, T0 + 4 * 3600.0)
    assert len(st.ephs["G05"]) == 3


def test_clocks_and_group_delays_realistic(const):
    for sat in const.sats:
        e = const.ephemeris(sat, T0)
        if sat[0] == "R":
            assert abs(e.taun) < 1e-3 and 1 <= e.iode <= 95 and -7 <= e.fcn <= 6
            continue
        assert abs(e.af0) < 1e-3 and abs(e.af1) < 1e-10 and abs(e.tgd) < 2e-8
        assert 0.0 < e.e < 0.03
    gal = const.ephemeris("E07", T0)
    f = galileo_fnav(gal)
    assert f.data_source == 258 and f.af0 - gal.af0 == pytest.approx(gal.tgd - gal.tgd2)


def test_deterministic_in_seed():
    a = make_constellation(T0, "GE", seed=5)
    b = make_constellation(T0, "GE", seed=5)
    c = make_constellation(T0, "GE", seed=6)
    assert a.ephemeris("G03", T0) == b.ephemeris("G03", T0)
    assert a.ephemeris("G03", T0) != c.ephemeris("G03", T0)


def test_qzss_quasi_zenith_over_japan():
    const = make_constellation(T0, "J", seed=2)
    assert const.sats == ["J01", "J02", "J03", "J07"]
    tokyo = geodetic_to_ecef([math.radians(35.7), math.radians(139.7), 40.0])
    times = [T0 + float(dt) for dt in range(0, 86400, 1800)]
    tracks = {}
    for sat in const.sats:
        pos = np.array([_pos(const, sat, t) for t in times])
        lat, lon = np.degrees(ecef_to_geodetic(pos)[:, :2]).T
        tracks[sat] = (lat, lon)
        _, el = azel(pos, tokyo)
        if sat == "J07":                       # GEO at 127 E: fixed in the sky
            assert np.ptp(lon) < 0.1 and abs(lon.mean() - 127.0) < 0.1
            assert np.ptp(el) < 0.01
        else:
            assert abs(np.abs(lat).max() - 41.0) < 0.5
            assert abs(0.5 * (lon.min() + lon.max()) - 135.0) < 2.0
            assert np.sum(el > math.radians(60.0)) >= 16        # high over Japan 8 h a day
    # one ground track, 8 sidereal hours apart: J02 is now where J01 will be in 8 h
    lag = SIDEREAL_DAY / 3
    p1 = _pos(const, "J01", T0 + lag)
    p2 = _pos(const, "J02", T0 + 2 * lag)
    p3 = _pos(const, "J03", T0 + 3 * lag)
    assert np.linalg.norm(p1 - p2) < 50e3 and np.linalg.norm(p1 - p3) < 50e3
