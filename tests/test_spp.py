"""Single point positioning on synthetic exact data (known answer) and on real RINEX sets."""

import math

import numpy as np
import pytest

from gnss.geodesy import ecef_to_enu
from gnss.models.orbit import OMGE_WGS84, satellite_states
from gnss.obs import CLIGHT, Epoch, SignalObs
from gnss.solution.model import Q_NONE, Q_SINGLE
from gnss.spp.solver import SppOptions, SppSolver, solve_spp

from synth_gnss import RCV, T0, constellation, exact_epoch, store_of
from test_orbit import _glo_eph

CODES = {"G": ("1C", "2W"), "E": ("1C", "5Q"), "C": ("2I", "7I"), "R": ("1C", "2C")}
CLK = {"G": 3000.0, "E": 3012.5, "C": 2990.0}


@pytest.fixture(scope="module")
def ephs():
    return constellation("GEC")


@pytest.mark.parametrize("iono", ["auto", "klobuchar", "iflc"])
def test_exact_pseudoranges_give_exact_position_and_isb(ephs, iono):
    ep = exact_epoch(ephs, T0 + 100, RCV, CLK, CODES)
    sol = solve_spp(ep, store_of(ephs), SppOptions(iono=iono))
    assert sol.status == Q_SINGLE and sol.quality == "ok", sol.reason
    assert np.linalg.norm(sol.pos - RCV) < 1e-3
    assert sol.clock_m["G"] == pytest.approx(3000.0, abs=1e-3)
    assert sol.isb_m["E"] == pytest.approx(12.5, abs=1e-3)
    assert sol.isb_m["C"] == pytest.approx(-10.0, abs=1e-3)
    assert sol.ns == len(ephs)
    assert abs(sol.time - (T0 + 100)) < 1e-9  # solution time = tag - receiver clock
    assert 1.0 < sol.dop.pdop < sol.dop.gdop < 5.0
    assert set(sol.azel_deg) == set(sol.sats)
    assert all(12.0 < el <= 90.0 and 0.0 <= az < 360.0 for az, el in sol.azel_deg.values())


def test_single_frequency_without_iono_model_is_biased(ephs):
    ep = exact_epoch(ephs, T0 + 100, RCV, CLK, {k: v[:1] for k, v in CODES.items()})
    good = solve_spp(ep, store_of(ephs), SppOptions(iono="klobuchar"))
    off = solve_spp(ep, store_of(ephs), SppOptions(iono="off"))
    assert np.linalg.norm(good.pos - RCV) < 1e-3
    assert np.linalg.norm(off.pos - RCV) > 0.5  # the ionosphere really is in the data


def test_noise_gives_consistent_covariance(ephs):
    rng = np.random.default_rng(7)
    errs, sds = [], []
    for k in range(40):
        ep = exact_epoch(ephs, T0 + k, RCV, CLK, CODES, noise_m=0.5, rng=rng)
        sol = solve_spp(ep, store_of(ephs), SppOptions(raim=False))
        errs.append(sol.pos - RCV)
        sds.append(np.sqrt(np.diag(sol.cov)))
    rms = np.sqrt(np.mean(np.square(errs), axis=0))
    assert np.all(rms < 3.0)
    # The formal sigmas are of the order of the actual errors (within a factor of 3).
    ratio = rms / np.mean(sds, axis=0)
    assert np.all((ratio > 0.2) & (ratio < 3.0)), ratio


def test_raim_excludes_a_100m_fault(ephs):
    ep = exact_epoch(ephs, T0 + 100, RCV, CLK, CODES)
    bad = ephs[3].sat
    for s in ep.sats[bad].signals.values():
        s.pr += 100.0
    no_raim = solve_spp(ep, store_of(ephs), SppOptions(raim=False))
    assert np.linalg.norm(no_raim.pos - RCV) > 1.0
    sol = solve_spp(ep, store_of(ephs))
    assert sol.quality == "raim-excluded"
    assert "RAIM" in sol.excluded[bad]
    assert bad not in sol.sats and sol.ns == len(ephs) - 1
    assert np.linalg.norm(sol.pos - RCV) < 1e-3


def test_too_few_satellites_and_missing_ephemerides(ephs):
    ep = exact_epoch(ephs[:3], T0, RCV, {"G": 0.0}, CODES)
    sol = solve_spp(ep, store_of(ephs))
    assert sol.status == Q_NONE and "too few" in sol.reason
    ep = exact_epoch(ephs, T0, RCV, CLK, CODES)
    sol = solve_spp(ep, store_of(ephs[:2]))
    assert sol.status == Q_NONE and sol.quality == "no-ephemeris"
    assert sum(r == "no ephemeris" for r in sol.excluded.values()) == len(ephs) - 2
    sol = solve_spp(Epoch(time=T0), store_of(ephs))
    assert sol.status == Q_NONE and sol.reason


def test_glonass_and_mask_and_systems_filter(ephs):
    glo = [_glo_eph()]
    # Put the GLONASS satellite above the receiver: rotate its state so it is visible.
    from gnss.models.ephemeris import GlonassEphemeris
    up = RCV / np.linalg.norm(RCV) * 25510e3
    g = glo[0]
    vel = np.cross(up / np.linalg.norm(up), [0, 0, 1.0]) * 3000.0
    g = GlonassEphemeris(**{**{f: getattr(g, f) for f in g.__dataclass_fields__},
                            "pos": tuple(up), "vel": tuple(vel)})
    allx = list(ephs) + [g]
    clk = dict(CLK, R=3050.0)
    ep = exact_epoch(allx, T0 + 60, RCV, clk, CODES, glo_fcn={"R07": 5})
    sol = solve_spp(ep, store_of(allx))
    assert "R07" in sol.sats
    assert np.linalg.norm(sol.pos - RCV) < 1e-3
    only_g = solve_spp(ep, store_of(allx), SppOptions(systems="G"))
    assert set(s[0] for s in only_g.sats) == {"G"}
    assert only_g.excluded["E11"] == "system E not selected"
    masked = solve_spp(ep, store_of(allx), SppOptions(elev_mask_deg=40.0))
    assert masked.ns < sol.ns
    assert any(r == "below elevation mask" for r in masked.excluded.values())


def _add_doppler(ep, ephs, t_true, rcv, vel, drift_mps):
    """Doppler from a finite difference of exact ranges (independent of the solver model)."""
    h = 0.5

    def rng(eph, t, pos):
        tau = 0.07
        for _ in range(8):
            st = satellite_states([eph], t, -tau)
            a = OMGE_WGS84 * tau
            p = st.pos[0]
            p = np.array([math.cos(a) * p[0] + math.sin(a) * p[1],
                          -math.sin(a) * p[0] + math.cos(a) * p[1], p[2]])
            tau = np.linalg.norm(p - pos) / CLIGHT
        return tau * CLIGHT - CLIGHT * st.clk[0]

    for eph in ephs:
        rate = (rng(eph, t_true + h, rcv + vel * h) - rng(eph, t_true - h, rcv - vel * h)) / (2 * h)
        rate += drift_mps
        for s in ep.sats[eph.sat].signals.values():
            from gnss.obs import carrier_frequency
            s.dop = -rate / (CLIGHT / carrier_frequency(eph.sat, s.code))


def test_doppler_velocity(ephs):
    vel = np.array([12.0, -3.0, 5.0])
    ep = exact_epoch(ephs, T0 + 100, RCV, CLK, CODES)
    _add_doppler(ep, ephs, T0 + 100, RCV, vel, 25.0)
    sol = solve_spp(ep, store_of(ephs))
    np.testing.assert_allclose(sol.vel, vel, atol=1e-4)
    assert sol.clock_drift_mps == pytest.approx(25.0, abs=1e-4)


def test_incremental_solver_uses_previous_solution(ephs):
    solver = SppSolver(store_of(ephs))
    first = solver.solve(exact_epoch(ephs, T0, RCV, CLK, CODES))
    second = solver.solve(exact_epoch(ephs, T0 + 1, RCV, CLK, CODES))
    assert second.iterations < first.iterations
    assert np.linalg.norm(second.pos - RCV) < 1e-3


def _run_rinex(shared, obs_name, nav_name, opts=SppOptions()):
    from gnss.io.rinex.nav_reader import read_rinex_nav
    from gnss.io.rinex.obs_reader import read_rinex_obs

    store = read_rinex_nav(shared(nav_name)).store
    epochs = read_rinex_obs(shared(obs_name)).epochs
    solver = SppSolver(store, opts)
    return [solver.solve(e) for e in epochs]


@pytest.mark.parametrize("obs,nav,truth,tol", [
    ("rtklib/rinex/30400920.05o", "rtklib/rinex/30400920.05n",
     (-3978241.958, 3382840.234, 3649900.853), 6.0),
    ("cssrlib/SEPT078M1.21O", "cssrlib/SEPT078M.21P", (-3962108.673, 3381309.574, 3668678.638),
     3.0),
    ("cssrlib/3034078M1.21O", "cssrlib/SEPT078M.21P", (-3959400.631, 3385704.533, 3667523.111),
     3.0),
])
def test_real_rinex_every_epoch_solved(shared, obs, nav, truth, tol):
    sols = _run_rinex(shared, obs, nav)
    assert sols and all(s.ok for s in sols)
    enu = np.array([ecef_to_enu(s.pos, truth) for s in sols])
    rms3d = float(np.sqrt(np.mean(np.sum(enu ** 2, axis=1))))
    assert rms3d < tol, rms3d
    res = np.concatenate([list(s.residuals.values()) for s in sols])
    assert np.sqrt(np.mean(res ** 2)) < 3.0
    assert all(s.dop.pdop < 5 for s in sols)


def test_garbage_pseudoranges_never_give_a_position(ephs):
    rng = np.random.default_rng(3)
    ep = exact_epoch(ephs, T0 + 100, RCV, CLK, CODES)
    for so in ep.sats.values():
        for s in so.signals.values():
            s.pr = rng.uniform(1.9e7, 2.6e7)
    sol = solve_spp(ep, store_of(ephs))
    # Either rejected with a reason or flagged by RAIM: never a silent "ok".
    assert (not sol.ok and sol.reason) or sol.quality in ("raim-failed", "raim-excluded",
                                                          "high-gdop")


def test_corrupt_ephemerides_are_excluded_without_warnings(ephs):
    import dataclasses
    import warnings

    ep = exact_epoch(ephs, T0 + 100, RCV, CLK, CODES)
    bad = [dataclasses.replace(ephs[0], sqrt_a=0.0), dataclasses.replace(ephs[1], e=1.5)]
    glo = dataclasses.replace(_glo_eph(), pos=(0.0, 0.0, 0.0))
    ep.add("R07", SignalObs("1C", pr=2.2e7, cn0=40.0), glo_fcn=5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = solve_spp(ep, store_of(bad + list(ephs[2:]) + [glo]))
    assert sol.ok and np.linalg.norm(sol.pos - RCV) < 1e-3
    for s in (ephs[0].sat, ephs[1].sat, "R07"):
        assert sol.excluded[s] == "satellite position not computable"
