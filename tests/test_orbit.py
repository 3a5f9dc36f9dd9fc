"""Broadcast orbit and clock checks against independent facts: finite differences, a different
integrator, published constants, and two ephemeris issues of the same satellite."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gnss.models.ephemeris import GlonassEphemeris
from gnss.models.glonass_orbit import MU_GLO, OMGE_GLO, _deriv, glonass_states, integrate
from gnss.models.orbit import (MU, geometric_range, group_delay_m, kepler_states, sagnac_rotate,
                               satellite_states, select_ephemerides, transmit_states)
from gnss.obs import CLIGHT

from synth_gnss import T0, kepler_eph


def test_relativistic_constant_matches_is_gps_200():
    # IS-GPS-200 20.3.3.3.3.1: F = -2 sqrt(mu)/c^2 = -4.442807633e-10 s/m^(1/2).
    assert -2 * math.sqrt(MU["G"]) / CLIGHT ** 2 == pytest.approx(-4.442807633e-10, rel=1e-9)


@pytest.mark.parametrize("sat,sqrt_a,i0", [("G05", 5153.7, 0.96), ("E11", 5440.6, 0.98),
                                           ("C30", 5282.6, 0.96), ("C03", 6493.4, 0.03),
                                           ("C08", 6493.4, 0.95)])
def test_kepler_velocity_and_drift_match_finite_differences(sat, sqrt_a, i0):
    eph = kepler_eph(sat, omega0=1.0, m0=0.3, sqrt_a=sqrt_a, i0=i0, e=0.02, af2=1e-18)
    dts = np.array([-3000.0, -10.0, 0.0, 1234.5, 7000.0])
    h = 0.01
    for d in dts:
        p, v, c, dr = kepler_states([eph], T0, [d])
        pp = kepler_states([eph], T0, [d + h])
        pm = kepler_states([eph], T0, [d - h])
        np.testing.assert_allclose(v[0], (pp[0][0] - pm[0][0]) / (2 * h), atol=2e-4)
        assert dr[0] == pytest.approx((pp[2][0] - pm[2][0]) / (2 * h), abs=1e-15)
        r = np.linalg.norm(p[0])
        a = sqrt_a ** 2
        # Radius within the ellipse's perigee/apogee (plus harmonic corrections < 1 km).
        assert a * (1 - 0.02) - 1000 < r < a * (1 + 0.02) + 1000


def test_beidou_geo_is_geostationary_in_ecef():
    eph = kepler_eph("C01", omega0=1.0, m0=0.3, sqrt_a=6493.4, i0=0.03, e=0.0003)
    p, v, _, _ = kepler_states([eph] * 3, T0, [0.0, 1800.0, 3600.0])
    # An inclined geosynchronous orbit in the Earth-fixed frame moves slowly (figure-8 drift).
    assert np.all(np.linalg.norm(v, axis=1) < 250.0)
    assert np.all(np.abs(np.linalg.norm(p, axis=1) - 42164e3) < 200e3)
    # The GEO rotation is a rigid rotation of the MEO result about the Earth's axis and x:
    # radius unchanged, position continuous over the hour.
    meo = kepler_eph("C30", omega0=1.0, m0=0.3, sqrt_a=6493.4, i0=0.03, e=0.0003)
    pm = kepler_states([meo] * 3, T0, [0.0, 1800.0, 3600.0])[0]
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), np.linalg.norm(pm, axis=1), rtol=1e-12)
    assert np.all(np.linalg.norm(np.diff(p, axis=0), axis=1) < 450e3)


def _glo_eph(tk0=0.0):
    # A GLONASS-like circular orbit at 19100 km height, state given in the rotating frame.
    r = 25510e3
    inc = math.radians(64.8)
    vin = math.sqrt(MU_GLO / r)
    pos = np.array([r, 0.0, 0.0])
    vel_in = np.array([0.0, vin * math.cos(inc), vin * math.sin(inc)])
    vel = vel_in - np.cross([0, 0, OMGE_GLO], pos)
    return GlonassEphemeris(sat="R07", iode=10, fcn=5, toe=T0, tof=T0, pos=tuple(pos),
                            vel=tuple(vel), acc=(1e-6, -2e-6, 3e-6), taun=1e-5, gamn=2e-12)


def test_glonass_rk4_agrees_with_high_order_integrator():
    eph = _glo_eph()
    acc = np.array([eph.acc])
    for tk in (-900.0, 450.0, 1800.0):
        p, v, clk, dr = glonass_states([eph], T0, [tk])
        ref = solve_ivp(lambda t, x: _deriv(x[None, :], acc)[0], (0, tk),
                        np.array(eph.pos + eph.vel), method="DOP853", rtol=1e-12, atol=1e-6)
        np.testing.assert_allclose(p[0], ref.y[:3, -1], atol=0.02)
        np.testing.assert_allclose(v[0], ref.y[3:, -1], atol=2e-5)
        assert clk[0] == pytest.approx(-1e-5 + 2e-12 * tk)
    # Radius stays near the circular radius (J2 perturbs it by a few km at most).
    assert abs(np.linalg.norm(p[0]) - 25510e3) < 20e3


def test_glonass_step_size_converged():
    eph = _glo_eph()
    x0 = np.array([eph.pos + eph.vel])
    acc = np.array([eph.acc])
    coarse = integrate(x0, acc, np.array([1500.0]), 60.0)
    fine = integrate(x0, acc, np.array([1500.0]), 1.0)
    assert np.linalg.norm(coarse[0, :3] - fine[0, :3]) < 0.01


def test_sagnac_term_equals_frame_rotation():
    sat = np.array([[15e6, 20e6, 8e6], [-20e6, 5e6, 15e6]])
    rcv = np.array([-4467074.0, 2683011.0, -3667008.0])
    rng, _ = geometric_range(sat, rcv)
    tau = np.linalg.norm(sat - rcv, axis=1) / CLIGHT
    rotated = sagnac_rotate(sat, tau)
    np.testing.assert_allclose(rng, np.linalg.norm(rotated - rcv, axis=1), atol=1e-3)
    assert np.all(np.abs(rng - np.linalg.norm(sat - rcv, axis=1)) > 1.0)  # tens of metres


def test_group_delays_follow_icd_frequency_ratios():
    e = kepler_eph("G01", 0.0, 0.0, tgd=-1.1e-8)
    assert group_delay_m(e, "1C") == pytest.approx(-1.1e-8 * CLIGHT)
    assert group_delay_m(e, "2W") == pytest.approx((77 / 60) ** 2 * -1.1e-8 * CLIGHT)
    assert math.isnan(group_delay_m(e, "5Q"))
    c = kepler_eph("C11", 0.0, 0.0, tgd=2e-9, tgd2=-3e-9)
    assert group_delay_m(c, "2I") == pytest.approx(2e-9 * CLIGHT)
    assert group_delay_m(c, "7I") == pytest.approx(-3e-9 * CLIGHT)
    assert group_delay_m(c, "6I") == 0.0
    # Galileo I/NAV: E1 uses BGD(E1,E5b); E5b gamma * BGD(E1,E5b); the E1/E5b IF is delay-free.
    g = kepler_eph("E11", 0.0, 0.0, tgd=1e-9, tgd2=2e-9, data_source=517)
    gam = (1575.42 / 1207.14) ** 2
    d1, d7 = group_delay_m(g, "1C"), group_delay_m(g, "7Q")
    assert d1 == pytest.approx(2e-9 * CLIGHT) and d7 == pytest.approx(gam * d1)
    # F/NAV: the E1/E5a combination is delay-free instead.
    f = kepler_eph("E11", 0.0, 0.0, tgd=1e-9, tgd2=2e-9, data_source=258)
    g5 = (1575.42 / 1176.45) ** 2
    assert g5 * group_delay_m(f, "1C") - group_delay_m(f, "5Q") == pytest.approx(0.0, abs=1e-9)


def test_transmit_time_satisfies_pseudorange_equation():
    eph = kepler_eph("G05", omega0=1.0, m0=0.3)
    t_rx = T0 + 50.0
    pr = 22_000_000.0
    st = transmit_states([eph], t_rx, [pr])
    # t_tx = t_rx - P/c - dts(t_tx): evaluate the state at that time directly.
    direct = satellite_states([eph], t_rx, [-pr / CLIGHT - st.clk[0]])
    np.testing.assert_allclose(direct.pos, st.pos, atol=1e-6)


def test_selection_reasons(tmp_path):
    from gnss.models.ephemeris import EphemerisStore

    store = EphemerisStore()
    store.add(kepler_eph("G01", 0, 0))
    store.add(kepler_eph("G02", 0, 0, health=1))
    store.add(kepler_eph("G03", 0, 0, toe=T0 - 20000.0))
    ephs, why = select_ephemerides(store, ["G01", "G02", "G03", "G04"], T0)
    assert ephs[0] is not None and ephs[1:] == [None, None, None]
    assert why == {"G02": "unhealthy", "G03": "ephemeris too old", "G04": "no ephemeris"}


def _nav_store(shared, name):
    from gnss.io.rinex.nav_reader import read_rinex_nav

    return read_rinex_nav(shared(name)).store


def test_two_issues_of_the_same_satellite_agree(shared):
    """Consecutive broadcast ephemerides (toe 2 h apart) of each GPS satellite in a real RINEX
    navigation file predict the same position within a few metres half-way between."""
    store = _nav_store(shared, "rtklib/rinex/07590920.05n")
    pairs = 0
    for sat in store.satellites():
        ephs = sorted(store.ephs[sat].values(), key=lambda e: e.toe.seconds)
        for a, b in zip(ephs, ephs[1:]):
            gap = b.toe - a.toe
            if not 0 < gap <= 7200 or a.health or b.health:
                continue
            mid = a.toe + gap / 2
            sa = satellite_states([a], mid)
            sb = satellite_states([b], mid)
            assert np.linalg.norm(sa.pos - sb.pos) < 10.0, sat
            assert np.linalg.norm(sa.vel - sb.vel) < 0.01, sat
            assert abs(sa.clk[0] - sb.clk[0]) * CLIGHT < 6.0, sat  # 2005 clocks: ~4 m worst
            pairs += 1
    assert pairs >= 10


def test_rinex3_mixed_nav_two_sources(shared):
    """cssrlib's mixed RINEX 3.04 file: GPS/Galileo/QZSS issues agree where they overlap, and
    every position lies at its constellation's orbit radius."""
    store = _nav_store(shared, "cssrlib/SEPT078M.21P")
    radius = {"G": 26.56e6, "E": 29.6e6, "J": (32e6, 47e6)}
    checked = 0
    for sat in store.satellites():
        ephs = sorted(store.ephs[sat].values(), key=lambda e: e.toe.seconds)
        for a, b in zip(ephs, ephs[1:]):
            gap = b.toe - a.toe
            if not 0 < gap <= 4 * 3600 or a.health or b.health:
                continue
            mid = a.toe + gap / 2
            sa, sb = satellite_states([a], mid), satellite_states([b], mid)
            assert np.linalg.norm(sa.pos - sb.pos) < 15.0, sat
            r = np.linalg.norm(sa.pos)
            lim = radius[sat[0]]
            lo, hi = lim if isinstance(lim, tuple) else (lim * 0.97, lim * 1.03)
            assert lo < r < hi, sat
            checked += 1
    assert checked >= 5


def test_glonass_cached_grid_matches_fine_integration_and_is_repeatable():
    eph = _glo_eph()
    x0 = np.array([eph.pos + eph.vel])
    acc = np.array([eph.acc])
    for tk in (1234.5, -777.7, 30.0):
        fine = integrate(x0, acc, np.array([tk]), 1.0)
        a = glonass_states([eph], T0, [tk])
        b = glonass_states([eph], T0, [tk])  # second call served from the cached grid
        np.testing.assert_array_equal(a[0], b[0])
        assert np.linalg.norm(a[0][0] - fine[0, :3]) < 0.01
        assert np.linalg.norm(a[1][0] - fine[0, 3:]) < 1e-5


def test_glonass_icd_appendix_j_example():
    """GLONASS CDMA ICD (2016) Appendix J worked example: state at tb = 11700 s propagated to
    ti = 12300 s. Its simplified-algorithm result (J.2) is reproduced to ~1 cm when the tiny
    broadcast accelerations are left out, and the precise result (J.1, computed luni-solar
    accelerations) is met within 0.6 m using the broadcast accelerations (1.7e-9, -5.41e-9
    km/s^2)."""
    x0 = np.array([[7003.008789e3, -12206.626953e3, 21280.765625e3,
                    0.7835417e3, 2.8042530e3, 1.3525150e3]])
    j2_pos = np.array([7523.174853e3, -10506.962176e3, 21999.239866e3])
    j2_vel = np.array([0.95012609e3, 2.85568710e3, 1.04068137e3])
    j1_pos = np.array([7523.174819e3, -10506.961965e3, 21999.239413e3])
    j1_vel = np.array([0.950126007e3, 2.855687825e3, 1.040679862e3])
    x = integrate(x0, np.zeros((1, 3)), np.array([600.0]))
    assert np.linalg.norm(x[0, :3] - j2_pos) < 0.02
    assert np.linalg.norm(x[0, 3:] - j2_vel) < 1e-4
    x = integrate(x0, np.array([[0.0, 1.7e-6, -5.41e-6]]), np.array([600.0]))
    assert np.linalg.norm(x[0, :3] - j1_pos) < 0.6
    assert np.linalg.norm(x[0, 3:] - j1_vel) < 2e-3


def test_glonass_batch_is_the_one_satellite_integration_bit_for_bit():
    """Grid points missing for many satellites (and epochs) are integrated for all of them at
    once: each state is bit for bit the one a call for that satellite alone gives."""
    import dataclasses

    import gnss.models.glonass_orbit as go

    base = _glo_eph()
    ephs = [dataclasses.replace(base, sat=f"R{i + 1:02d}", iode=i,
                                pos=tuple(np.array(base.pos) * (1.0 + 1e-3 * i)),
                                acc=(1e-6 * i, -2e-6, 3e-6)) for i in range(6)]
    tk = np.array([1234.5, -777.7, 30.0, 3000.0, -2500.0, 61.0] * 3)
    tk[6:] += 15.0 * np.arange(12)
    batch_ephs = ephs * 3
    go._GRID.clear()
    got = glonass_states(batch_ephs, T0, tk)
    for i, (e, t) in enumerate(zip(batch_ephs, tk)):
        go._GRID.clear()
        one = glonass_states([e], T0, [t])
        for a, b in zip(got, one):
            assert np.array_equal(a[i], b[0]), i


def test_few_satellites_one_by_one_give_the_vectorized_states(shared):
    """kepler_states_few (a base epoch's satellites its rover lacks, one by one in floats)
    gives what the vectorized path gives, to rounding: GPS, Galileo, QZSS and BeiDou
    including a GEO (STR's navigation data), positions 1e-7 m, clocks 1e-15 s."""
    from gnss.io.reader import read_log
    from gnss.models.ephemeris import KeplerEphemeris
    from gnss.models.orbit import FEW_SATELLITES, satellite_states

    from gnss.rtk.post import merged_nav

    logs = [read_log(shared(f"swift-gnss-converters/week-rollover-STR{n}.rtcm3"))
            for n in (24, 17)]
    nav = merged_nav(*logs)
    t = logs[0].epochs[len(logs[0].epochs) // 2].time
    ephs = [e for e in (nav.select(s, t) for s in sorted(nav.ephs))
            if isinstance(e, KeplerEphemeris)]
    assert {e.sat[0] for e in ephs} >= {"G", "E", "C", "J"}
    assert any(e.is_beidou_geo for e in ephs)
    dt = -0.07 - np.arange(len(ephs)) * 1e-3
    want = satellite_states(ephs, t, dt)
    for i in range(0, len(ephs), FEW_SATELLITES):
        j = slice(i, i + FEW_SATELLITES)
        got = satellite_states(ephs[j], t, dt[j], few=True)
        np.testing.assert_allclose(got.pos, want.pos[j], rtol=0, atol=1e-7)
        np.testing.assert_allclose(got.vel, want.vel[j], rtol=0, atol=1e-9)
        np.testing.assert_allclose(got.clk, want.clk[j], rtol=0, atol=1e-15)
        np.testing.assert_allclose(got.drift, want.drift[j], rtol=0, atol=1e-18)
    bad = dataclasses.replace(ephs[0], e=1.5)   # impossible elements: a NaN row, as vectorized
    assert np.isnan(satellite_states([bad], t, [0.0], few=True).pos).all()
