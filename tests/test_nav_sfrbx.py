"""u-blox RXM-SFRBX navigation decoding on real receiver logs, checked against independent facts:
the ICD orbit sizes, the log's own dates, and the RAWX pseudoranges of the same receiver."""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np
import pytest

from gnss.geodesy import ecef_to_geodetic
from gnss.io.nav import SubframeDecoder
from gnss.io.nav.bits import Bits
from gnss.models.atmosphere import klobuchar_delay_m
from gnss.models.ephemeris import GlonassEphemeris, KeplerEphemeris, KlobucharParams, UtcParams
from gnss.models.orbit import satellite_states
from gnss.time import GPSTime
from nav_helpers import (PYGNSS_LOG, PYGNSS_RCV, WALK_LOG, decode_log, nav_pvt_positions,
                         orbit_norm_km, rawx_epochs, receiver_clock_residuals, sfrbx_records)

SYS = {0: "G", 2: "E", 3: "C", 6: "R"}


def complete_sets(records) -> set[str]:
    """Satellites whose log holds a whole set, judged from the raw words with the simplest
    rules (no parity/CRC logic): GPS subframes 1-3, Galileo I/NAV word types 1-5, BeiDou D1
    subframes 1-3, GLONASS strings 1-4 of one frame."""
    seen: dict[str, set] = defaultdict(set)
    for g, sv, sig, _f, w in records:
        if g == 0 and sig == 0:
            seen[f"G{sv:02d}"].add(((w[1] & 0x3FFFFFFF) >> 8) & 7)
        elif g == 2 and sig in (1, 5):
            seen[f"E{sv:02d}"].add((w[0] >> 24) & 0x3F)
        elif g == 3 and sig in (0, 4) and 6 <= sv <= 58:
            seen[f"C{sv:02d}"].add((w[0] >> 12) & 7)
        elif g == 6:
            seen[f"R{sv:02d}"].add((w[3], (w[0] >> 27) & 0xF))
    out = set()
    for sat, s in seen.items():
        if sat[0] == "R":
            frames = defaultdict(set)
            for fid, m in s:
                frames[fid].add(m)
            if any({1, 2, 3, 4} <= v for v in frames.values()):
                out.add(sat)
        elif ({1, 2, 3, 4, 5} if sat[0] == "E" else {1, 2, 3}) <= s:
            out.add(sat)
    return out


@pytest.fixture(scope="module")
def pygnss(request):
    from conftest import shared_file
    return str(shared_file(PYGNSS_LOG))


@pytest.fixture(scope="module")
def walk(request):
    from conftest import shared_file
    return str(shared_file(WALK_LOG))


def _ephs(products):
    return [p for p in products if isinstance(p, (KeplerEphemeris, GlonassEphemeris))]


@pytest.mark.parametrize("which", ["pygnss", "walk"])
def test_every_complete_set_gives_an_ephemeris_and_no_check_fails(which, request):
    path = request.getfixturevalue(which)
    products, stats, held = decode_log(path)
    got = {e.sat for e in _ephs(products)}
    expected = complete_sets(sfrbx_records(path))
    assert expected, "the log should hold complete sets"
    assert expected <= got, f"missing ephemerides for {sorted(expected - got)}"
    # what is still held at the end are exactly satellites without a whole set
    held_sats = {s for sats in held.values() for s in sats}
    assert held_sats and not held_sats & expected
    for bad in ("gps_parity_fail", "galileo_crc_fail", "glonass_hamming_fail",
                "beidou_bad_preamble", "galileo_even_odd_error"):
        assert stats.get(bad, 0) == 0, (bad, stats)
    assert stats["messages"] == len(sfrbx_records(path))


def test_pygnssutils_values_are_sane(pygnss):
    products, stats, _ = decode_log(pygnss)
    ephs = _ephs(products)
    t_log = rawx_epochs(pygnss)[0][0]
    assert t_log.week == 2414
    systems = {e.sat[0] for e in ephs}
    assert systems == {"G", "E", "C", "R"}
    for e in ephs:
        assert e.toe.week == 2414, e
        assert abs(e.toe - t_log) < 4 * 3600, e
        if isinstance(e, KeplerEphemeris):
            assert 0 <= e.e < 0.03, e
            assert 0.9 < e.i0 < 1.1, e        # 55-56 deg orbits of all four MEO/IGSO systems
            nominal = {"G": 5153.6, "E": 5440.6, "C": 5282.6}[e.sat[0]]
            assert abs(e.sqrt_a - nominal) < 1.0, e
            assert abs(e.af0) < 1e-2 and abs(e.af1) < 1e-9, e
            assert abs(e.toc - e.toe) < 1e-9 or e.sat[0] == "E", e
        else:
            assert 25400 < orbit_norm_km(e.pos) < 25600, e        # GLONASS a = 25510 km
            # inertial speed v + w x r of a near-circular orbit: sqrt(GM/a) = 3.95 km/s
            w = 7.292115e-5
            v_i = (e.vel[0] - w * e.pos[1], e.vel[1] + w * e.pos[0], e.vel[2])
            assert 3.90 < orbit_norm_km(v_i) < 4.00, e
            assert -7 <= e.fcn <= 6
            assert abs(e.toe - e.tof) < 1800
    # GLONASS channel numbers are fixed per slot (public constellation status)
    fcn = {e.sat: e.fcn for e in ephs if e.sat[0] == "R"}
    assert fcn["R01"] == 1 and fcn["R17"] == 4 and fcn["R14"] == -7 and fcn["R16"] == -1
    # BeiDou toe is BDT + 14 s; toe_sys keeps the broadcast value (a multiple of 8 s)
    for e in ephs:
        if e.sat[0] == "C":
            assert e.toe.tow - e.toe_sys == pytest.approx(14.0)
            assert e.toe_sys % 8 == 0


def test_gps_iono_and_utc(pygnss):
    products, _, _ = decode_log(pygnss)
    iono = [p for p in products if isinstance(p, KlobucharParams) and p.source == "UBX SFRBX"]
    utc = [p for p in products if isinstance(p, UtcParams)]
    assert len(iono) == 1                    # same model from every satellite: emitted once
    assert utc
    for u in utc:
        assert u.dt_ls == 18                 # GPS-UTC since 2017-01-01 (IERS Bulletin C)
        assert abs(u.wnt - 2414) <= 1
        assert abs(u.a0) < 1e-7 and abs(u.a1) < 1e-12
    a, b = iono[0].alpha, iono[0].beta
    assert 1e-9 < a[0] < 1e-7 and 5e4 < b[0] < 3e5
    # BeiDou broadcasts its own Klobuchar fit (D1 subframe 1): both models must describe the
    # same sky, i.e. similar vertical delays here and now
    bds = [p for p in products if isinstance(p, KlobucharParams) and p.source.startswith("BDS")]
    assert len(bds) == 1
    lat, lon, _h = ecef_to_geodetic(PYGNSS_RCV)
    tow = rawx_epochs(pygnss)[0][0].tow
    zen = [float(klobuchar_delay_m(m, tow, lat, lon, np.array([0.0]), np.array([np.pi / 2]))[0])
           for m in (iono[0], bds[0])]
    assert all(0.5 < z < 30.0 for z in zen) and 1 / 3 < zen[0] / zen[1] < 3, zen


def _check_residuals(res: list[dict], limit_m: float = 50.0) -> set[str]:
    """Per epoch: each system's residual spread < ``limit_m``; every system's median within
    100 m of GPS's. One receiver clock serves all systems, so their clock estimates differ only
    by inter-system biases (tens of ns); a BeiDou 14 s time-scale slip, a GLONASS day or
    leap-second error or a wrong clock sign would be kilometres."""
    systems: set[str] = set()
    assert res
    for per_sys in res:
        systems |= set(per_sys)
        for sys, v in per_sys.items():
            assert float(np.ptp(v)) < limit_m, (sys, v - np.median(v))
        if "G" in per_sys:
            g = float(np.median(per_sys["G"]))
            for sys, v in per_sys.items():
                assert abs(float(np.median(v)) - g) < 100.0, (sys, float(np.median(v)), g)
    return systems


def test_pygnssutils_orbits_match_rawx_pseudoranges(pygnss):
    products, _, _ = decode_log(pygnss)
    iono = next(p for p in products if isinstance(p, KlobucharParams) and p.source == "UBX SFRBX")
    res = receiver_clock_residuals(_ephs(products), rawx_epochs(pygnss), PYGNSS_RCV, iono)
    assert len(res) == 75
    assert _check_residuals(res) == {"G", "E", "C", "R"}


def test_walk_orbits_match_rawx_pseudoranges(walk):
    products, stats, _ = decode_log(walk)
    pvt = nav_pvt_positions(walk)
    tows = np.array(sorted(pvt))

    def rcv(t: GPSTime):
        return pvt[float(tows[np.argmin(np.abs(tows - t.tow))])]

    res = receiver_clock_residuals(_ephs(products), rawx_epochs(walk)[::20], rcv)
    assert _check_residuals(res) == {"G", "E", "C"}
    weeks = {e.toe.week for e in _ephs(products)}
    assert weeks == {2381}                  # 2025-08-28 (NAV-PVT date of the log)


def test_walk_galileo_fnav_matches_inav(walk):
    """E5a F/NAV and E1-B I/NAV carry the same orbit and BGD(E1,E5a) in different page layouts;
    their clocks refer to E1/E5a vs E1/E5b and differ by nanoseconds."""
    products, _, _ = decode_log(walk)
    fnav = {e.sat: e for e in _ephs(products) if e.data_source == 258}
    inav = {e.sat: e for e in _ephs(products) if e.sat[0] == "E" and e.data_source & 1}
    common = [s for s in fnav if s in inav and fnav[s].iode == inav[s].iode]
    assert len(common) >= 6
    for s in common:
        f, i = fnav[s], inav[s]
        assert f.toe == i.toe and f.tgd == i.tgd and math.isnan(f.tgd2)
        assert abs(f.af0 - i.af0) < 5e-9
        for t in (f.toe - 3600.0, f.toe + 3600.0):
            d = satellite_states([f], t).pos - satellite_states([i], t).pos
            assert float(np.linalg.norm(d)) < 1e-3
    # and the F/NAV clock explains the E5a pseudoranges like I/NAV explains E1
    pvt = nav_pvt_positions(walk)
    tows = np.array(sorted(pvt))

    def rcv(t: GPSTime):
        return pvt[float(tows[np.argmin(np.abs(tows - t.tow))])]

    e5a = rawx_epochs(walk, {(0, 0): "1C", (2, 4): "5Q"})[::40]
    res = receiver_clock_residuals(list(fnav.values()) + [e for e in _ephs(products)
                                                          if e.sat[0] == "G"], e5a, rcv)
    assert _check_residuals(res) == {"G", "E"}


def _flip(word: int, bit: int) -> int:
    return word ^ (1 << bit)


def test_corrupted_words_are_rejected_or_repaired(pygnss):
    recs = sfrbx_records(pygnss)
    clean, _, _ = decode_log(pygnss)
    n_clean = {s: sum(1 for e in _ephs(clean) if e.sat[0] == s) for s in "GERC"}
    bad = []
    for g, sv, sig, f, w in recs:
        w = list(w)
        if g == 0:
            w[3] = _flip(w[3], 12)           # one GPS data bit: parity must catch it
        elif g == 2:
            w[1] = _flip(w[1], 5)            # one Galileo bit inside the CRC-covered part
        elif g == 6:
            w[1] = _flip(w[1], 20)           # one GLONASS string bit: Hamming check
        elif g == 3:
            w[4] = _flip(w[4], 25)           # one BeiDou info bit: BCH corrects it
        bad.append((g, sv, sig, f, w))
    dec = SubframeDecoder()
    out = []
    for r in bad:
        out.extend(dec.feed(*r, None))
    got = {s: sum(1 for e in _ephs(out) if e.sat[0] == s) for s in "GERC"}
    assert got["G"] == got["E"] == got["R"] == 0
    assert dec.stats["gps_parity_fail"] == sum(1 for r in recs if r[0] == 0 and r[2] == 0)
    assert dec.stats["galileo_crc_fail"] == sum(1 for r in recs if r[0] == 2)
    assert dec.stats["glonass_hamming_fail"] == sum(1 for r in recs if r[0] == 6)
    assert dec.stats["beidou_bch_corrected"] == sum(1 for r in recs if r[0] == 3)
    assert got["C"] == n_clean["C"]
    beidou_clean = {e.sat: e for e in _ephs(clean) if e.sat[0] == "C"}
    for e in _ephs(out):
        assert e == beidou_clean[e.sat]


def test_each_issue_is_emitted_once(pygnss):
    recs = sfrbx_records(pygnss)
    dec = SubframeDecoder()
    first = [p for r in recs for p in dec.feed(*r, None)]
    again = [p for r in recs for p in dec.feed(*r, None)]
    assert first and not again


def test_near_hint_resolves_weeks_like_the_data(pygnss):
    near = GPSTime.from_datetime(__import__("datetime").datetime(2026, 4, 13))
    with_hint, _, _ = decode_log(pygnss, near)
    without, _, _ = decode_log(pygnss)
    assert [e.toe for e in _ephs(with_hint)] == [e.toe for e in _ephs(without)]
    # a hint 20 years early puts the 10-bit GPS week into the matching earlier era
    old = GPSTime(2414 - 1024, 0.0)
    dec = SubframeDecoder()
    out = [p for r in sfrbx_records(pygnss) if r[0] == 0 for p in dec.feed(*r, old)]
    assert {e.toe.week for e in _ephs(out)} == {2414 - 1024}


def test_bad_input_is_counted_not_raised():
    dec = SubframeDecoder()
    assert dec.feed(0, 1, 0, 0, [1, 2, 3], None) == []
    assert dec.feed(2, 1, 1, 0, [], None) == []
    assert dec.feed(6, 1, 0, 8, [0, 0], None) == []
    assert dec.feed(3, 7, 0, 0, [0] * 10, None) == []
    assert dec.feed(9, 1, 0, 0, [0] * 10, None) == []
    assert dec.feed(0, 1, 0, 0, ["x"] * 10, None) == []
    assert dec.stats["messages"] == 6
    assert dec.stats["gps_short_subframe"] == 1
    assert dec.stats["galileo_short_page"] == 1
    assert dec.stats["glonass_short_string"] == 1
    assert dec.stats["beidou_bad_preamble"] == 1
    assert dec.stats["unsupported_gnss9_sig0"] == 1
    assert dec.stats["bad_words"] == 1
    assert math.isfinite(Bits(5, 3).u(0, 3))
