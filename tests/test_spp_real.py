"""SPP on the real STR24/STR17 RTCM logs (two stations, known 1006 coordinates, 70.310 m apart):
accuracy against the surveyed positions and RTKLIB demo5, faults, and the SPP baseline test."""

import numpy as np
import pytest

from gnss.geodesy import ecef_to_enu
from gnss.spp.baseline import baseline_series, baseline_stats
from gnss.spp.solver import SppSolver

STR24_TRUTH = np.array([-4467074.3577, 2683011.9038, -3667008.2845])
STR17_TRUTH = np.array([-4467102.3061, 2683039.5304, -3666949.9820])
RTKLIB_SPP_RMS_3D_M = 4.14  # README: RTKLIB demo5 SPP of STR24, all constellations


def _read(shared, name):
    from gnss.io.reader import read_log
    from gnss.time import parse_time_hint

    return read_log(shared(f"swift-gnss-converters/{name}"),
                    time_hint=parse_time_hint("2018-07-14"))


@pytest.fixture(scope="module")
def str24():
    from conftest import shared_file

    log = _read(shared_file, "week-rollover-STR24.rtcm3")
    solver = SppSolver(log.nav)
    return log, [solver.solve(e) for e in log.epochs]


@pytest.fixture(scope="module")
def str17_log():
    from conftest import shared_file

    return _read(shared_file, "week-rollover-STR17.rtcm3")


def _rms3d(sols, truth):
    enu = np.array([ecef_to_enu(s.pos, truth) for s in sols if s.ok])
    return float(np.sqrt(np.mean(np.sum(enu ** 2, axis=1)))), enu


def test_str24_every_epoch_solved_and_beats_rtklib(str24):
    log, sols = str24
    assert len(sols) == len(log.epochs) > 1100
    assert all(s.ok for s in sols), [s.reason for s in sols if not s.ok][:3]
    np.testing.assert_allclose(log.station_ecef, STR24_TRUTH, atol=1e-3)
    rms, enu = _rms3d(sols, STR24_TRUTH)
    assert rms < 0.8 * RTKLIB_SPP_RMS_3D_M, rms
    assert np.max(np.linalg.norm(enu, axis=1)) < 10.0
    systems = set().union(*(set(x[0] for x in s.sats) for s in sols))
    assert systems >= {"G", "R", "E", "C"}
    # Residuals are metre-level: satellite orbits/clocks of every system (incl. BeiDou GEO and
    # GLONASS RK4) are right.
    for sysl in "GREC":
        res = np.concatenate([[v for k, v in s.residuals.items() if k[0] == sysl]
                              for s in sols[::50]])
        assert np.sqrt(np.mean(res ** 2)) < 3.0, sysl
    geo = [v for s in sols[::50] for k, v in s.residuals.items() if k in ("C01", "C02", "C03",
                                                                           "C04", "C05")]
    assert len(geo) > 20 and np.sqrt(np.mean(np.square(geo))) < 3.0


def test_str24_injected_fault_is_excluded(str24):
    import copy

    log, _ = str24
    # The reference is a solver fed the same epochs without the fault (the carrier smoothing
    # of both then has the same history).
    solver, clean = SppSolver(log.nav), SppSolver(log.nav)
    for ep in log.epochs[200:230]:
        ref = clean.solve(ep)
        ep = copy.deepcopy(ep)
        victim = sorted(s for s in ref.sats if s[0] == "G")[0]
        for sig in ep.sats[victim].signals.values():
            sig.pr += 100.0
        sol = solver.solve(ep)
        assert sol.ok and victim not in sol.sats
        assert "RAIM" in sol.excluded[victim]
        assert np.linalg.norm(sol.pos - ref.pos) < 1.5


def test_str17_and_spp_baseline(str24, str17_log):
    log24, sols24 = str24
    log17 = str17_log
    solver = SppSolver(log17.nav)
    sols17 = [solver.solve(e) for e in log17.epochs[::2]]
    assert all(s.ok for s in sols17)
    rms, _ = _rms3d(sols17, STR17_TRUTH)
    assert rms < RTKLIB_SPP_RMS_3D_M, rms
    # MSM7 carries phase-range rates: the static antenna's Doppler velocity is ~0.
    vel = np.array([s.vel for s in sols17])
    assert np.all(np.sqrt(np.mean(vel ** 2, axis=0)) < 0.03)
    base = baseline_series(sols17, sols24)
    stats = baseline_stats(base, true_length_m=70.310)
    assert stats["epochs"] > 500
    # Independent SPP solutions: metre-level baseline error (the thesis saw up to 3.5 m).
    assert abs(stats["length_mean_m"] - 70.310) < 2.0
    assert stats["length_rms_error_m"] < 3.0


def test_consecutive_real_ephemerides_agree_glonass_and_beidou_geo(str24):
    """Real broadcast issues (RTCM 1020 GLONASS 30 min apart, 1042 BeiDou incl. GEO, 1019 GPS)
    propagated to the midpoint between their reference times agree within metres: checks the
    RK4 integration and the GEO rotation on real ephemerides."""
    from gnss.models.orbit import satellite_states

    log, _ = str24
    checked = {"R": 0, "C": 0, "G": 0}
    geo = 0
    for sat in log.nav.satellites():
        if sat[0] not in checked:
            continue
        ephs = sorted(log.nav.ephs[sat].values(), key=lambda e: e.toe.seconds)
        for a, b in zip(ephs, ephs[1:]):
            gap = b.toe - a.toe
            if not 0 < gap <= 7200 or a.health or b.health:
                continue
            mid = a.toe + gap / 2
            pa, pb = satellite_states([a], mid), satellite_states([b], mid)
            assert np.linalg.norm(pa.pos - pb.pos) < 15.0, (sat, np.linalg.norm(pa.pos - pb.pos))
            assert abs(pa.clk[0] - pb.clk[0]) * 299792458.0 < 15.0, sat
            checked[sat[0]] += 1
            geo += sat in ("C01", "C02", "C03", "C04", "C05")
    assert checked["R"] >= 3 and checked["C"] >= 3 and checked["G"] >= 3, checked
    assert geo >= 1


def test_same_issue_from_two_stations_is_identical(str24, str17_log):
    """STR17 (Septentrio) and STR24 (Trimble) broadcast the same ephemeris issues: decoded from
    the two independent streams they give the same orbit to the millimetre."""
    from gnss.models.orbit import satellite_states

    log24, sols = str24
    log17 = str17_log
    t = sols[500].time
    common = 0
    for sat in sorted(set(log24.nav.satellites()) & set(log17.nav.satellites())):
        for key, a in log24.nav.ephs[sat].items():
            b = log17.nav.ephs[sat].get(key)
            if b is None:
                continue
            pa, pb = satellite_states([a], t), satellite_states([b], t)
            assert np.linalg.norm(pa.pos - pb.pos) < 1e-3, sat
            common += 1
    assert common >= 20
