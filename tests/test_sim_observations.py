"""Simulated observations against independent facts: SPP recovers the antenna, double
differences between two antennas are integers, slips and outages are flagged where injected."""

import math

import numpy as np
import pytest

from gnss.geodesy import ecef_to_enu, geodetic_to_ecef
from gnss.obs import CLIGHT, LLI_HALF_CYCLE, LLI_SLIP, carrier_frequency
from gnss.sim.constellation import make_constellation
from gnss.sim.observations import ObservationSimulator
from gnss.sim.receiver import ErrorModel
from gnss.sim.trajectory import boat_path
from gnss.spp.solver import SppOptions, SppSolver, solve_spp
from gnss.time import GPSTime

T0 = GPSTime(2410, 36000.0)
SITE = geodetic_to_ecef([math.radians(-35.3), math.radians(149.1), 600.0])


@pytest.fixture(scope="module")
def const():
    return make_constellation(T0, "GECRJ", seed=7)


def _spp_errors(const, errors, opts, traj, n=20, seed=1):
    sim = ObservationSimulator(const, {"a": traj}, errors, seed=seed)
    store = sim.store(T0, T0 + n)
    solver = SppSolver(store, opts)
    errs, clk = [], []
    for se in sim.run(T0, n)["a"]:
        sol = solver.solve(se.epoch)
        assert sol.ok, sol.reason
        errs.append(np.linalg.norm(sol.pos - se.truth.pos))
        clk.append(sol.clock_m["G"] / CLIGHT - se.truth.clock_s)
    return np.array(errs), np.array(clk)


def test_spp_exact_without_errors_static_and_moving(const):
    opts = SppOptions(tropo=False, iono="off", raim=False)
    err, clk = _spp_errors(const, ErrorModel.off(), opts, SITE)
    assert err.max() < 0.01          # millimetres in practice: same model, no errors
    assert np.abs(clk).max() < 1e-10
    boat = boat_path(SITE, T0, speed_mps=5.0)
    err, _ = _spp_errors(const, ErrorModel.off(), opts, boat)
    assert err.max() < 0.01


def test_spp_with_atmosphere_and_noise_within_metres(const):
    err, clk = _spp_errors(const, ErrorModel(), SppOptions(), SITE, n=30)
    assert err.max() < 5.0
    assert np.abs(clk).max() * CLIGHT < 10.0
    # the errors are real: the exact-model solution would be at the mm level
    assert err.mean() > 0.05


def test_signal_in_space_error_moves_spp_but_cancels_between_antennas(const):
    near = SITE + np.array([20.0, -10.0, 5.0])
    opts = SppOptions(tropo=False, iono="off", raim=False)
    sim = ObservationSimulator(const, {"a": SITE, "b": near}, ErrorModel.off(), seed=1,
                               sisre_m=0.5)
    store = sim.store(T0, T0 + 3)
    run = sim.run(T0, 3)
    for ea, eb in zip(run["a"], run["b"]):
        err = np.linalg.norm(solve_spp(ea.epoch, store, opts).pos - SITE)
        assert 0.05 < err < 5.0
        # the same range error on both antennas: single differences see none of it
        for sat, sig in ea.epoch.iter_signals():
            other = eb.epoch.signal(sat, sig.code)
            if other is None:
                continue
            sd = sig.pr - other.pr
            sd_true = (ea.truth.rho[sat] - eb.truth.rho[sat]
                       + CLIGHT * (ea.truth.clock_s - eb.truth.clock_s
                                   - ea.truth.sat_clock_s[sat] + eb.truth.sat_clock_s[sat]))
            assert sd == pytest.approx(sd_true, abs=1e-6)
    with pytest.raises(ValueError, match="sisre"):
        ObservationSimulator(const, {"a": SITE}, sisre_m=-1.0)


def test_inter_system_biases_are_estimated_by_spp(const):
    em = ErrorModel.off(isb_m=(("E", 7.5), ("C", -12.0)))
    sim = ObservationSimulator(const, {"a": SITE}, em, seed=1)
    store = sim.store(T0, T0 + 1)
    se = sim.run(T0, 1)["a"][0]
    sol = solve_spp(se.epoch, store, SppOptions(tropo=False, iono="off", raim=False))
    assert np.linalg.norm(sol.pos - se.truth.pos) < 0.01
    assert sol.isb_m["E"] == pytest.approx(7.5, abs=0.01)
    assert sol.isb_m["C"] == pytest.approx(-12.0, abs=0.01)
    with pytest.raises(ValueError, match="isb_m"):
        ErrorModel(isb_m=(("E",),))


def test_single_frequency_spp_sees_the_ionosphere(const):
    # Without the correction the vertical error follows the (metres-large) ionosphere, with the
    # same Klobuchar model the simulator used it goes away.
    base = ErrorModel.off(iono=True)
    raw, _ = _spp_errors(const, base, SppOptions(iono="off", tropo=False, raim=False), SITE)
    fixed, _ = _spp_errors(const, base, SppOptions(iono="klobuchar", tropo=False, raim=False), SITE)
    assert raw.mean() > 1.0
    assert fixed.max() < 0.05


def _dd_pairs(ea, eb, code_sys=("G", "E", "C")):
    """Per system and signal: DD phase (cycles) minus DD geometry (cycles), DD truth ambiguity,
    DD code minus DD geometry (m)."""
    out = []
    for sys in code_sys:
        sats = sorted(s for s in ea.epoch.sats if s[0] == sys and s in eb.epoch.sats)
        if len(sats) < 2:
            continue
        ref = max(sats, key=lambda s: ea.truth.el[s])
        for code in ea.epoch.sats[ref].signals:
            lam = CLIGHT / carrier_frequency(ref, code)
            for s in sats:
                if s == ref or code not in ea.epoch.sats[s].signals:
                    continue

                def sd(e, k):
                    sig, sig_r = e.epoch.signal(s, code), e.epoch.signal(ref, code)
                    geo = e.truth.rho[s] - e.truth.rho[ref]
                    return getattr(sig, k) - getattr(sig_r, k), geo

                pa, ga = sd(ea, "cp")
                pb, gb = sd(eb, "cp")
                ca, _ = sd(ea, "pr")
                cb, _ = sd(eb, "pr")
                ddg = ga - gb
                amb = ((ea.truth.ambiguity[(s, code)] - ea.truth.ambiguity[(ref, code)])
                       - (eb.truth.ambiguity[(s, code)] - eb.truth.ambiguity[(ref, code)]))
                out.append((pa - pb - ddg / lam, amb, (ca - cb) - ddg, lam))
    return out


def test_double_differences_are_integers_plus_small_noise(const):
    base = SITE
    rover = boat_path(SITE, T0, centre_enu=(30.0, 10.0, 0.0), radius_m=8.0)
    sim = ObservationSimulator(const, {"base": base, "rover": rover}, ErrorModel(), seed=5)
    run = sim.run(T0, 30)
    frac, code = [], []
    for ea, eb in zip(run["rover"], run["base"]):
        d = np.linalg.norm(ecef_to_enu(ea.truth.pos, base))
        assert 15.0 < d < 50.0
        # receivers of different clocks tag the same instant differently
        assert abs(ea.truth.clock_s - eb.truth.clock_s) > 1e-5
        for resid, amb, dcode, lam in _dd_pairs(ea, eb):
            assert round(resid) == amb
            frac.append((resid - amb) * lam)
            code.append(dcode)
    frac, code = np.array(frac), np.array(code)
    assert len(frac) > 500
    assert np.abs(frac).max() < 0.05           # metres: mm noise, multipath, tiny iono/tropo
    assert 5e-4 < frac.std() < 0.015
    assert np.abs(code).max() < 8.0
    assert 0.1 < code.std() < 2.0


def test_slips_and_outages_flagged_where_injected(const):
    em = ErrorModel(slip_rate=0.01, outage_rate=0.005, outage_mean_s=4.0)
    sim = ObservationSimulator(const, {"a": SITE}, em, seed=11)
    run = sim.run(T0, 80)["a"]
    slips = reacq = 0
    seen = {(sat, sig.code) for sat, sig in run[0].epoch.iter_signals()}
    for prev, cur in zip(run, run[1:]):
        for sat, sig in cur.epoch.iter_signals():
            key = (sat, sig.code)
            was = prev.epoch.signal(sat, sig.code)
            if was is None:
                # tracked before and lost (outage): flagged and the lock time restarted;
                # a satellite never seen before (rising) is not a slip
                assert bool(sig.lli & LLI_SLIP) == (key in seen)
                if key in seen:
                    assert sig.lock_s == 0.0
                    reacq += 1
                seen.add(key)
                continue
            jumped = cur.truth.ambiguity[key] != prev.truth.ambiguity[key]
            assert bool(sig.lli & LLI_SLIP) == jumped
            if jumped:
                slips += 1
                assert sig.lock_s == 0.0
            else:
                assert sig.lock_s == pytest.approx(was.lock_s + 1.0, abs=1e-3)
    assert slips >= 5 and reacq >= 3


def test_half_cycle_flag_and_offset(const):
    em = ErrorModel.off(half_cycle_s=5.0, outage_rate=0.01, outage_mean_s=2.0)
    sim = ObservationSimulator(const, {"a": SITE}, em, seed=3)
    run = sim.run(T0, 60)["a"]
    flagged = 0
    for se in run:
        for sat, sig in se.epoch.iter_signals():
            lam = CLIGHT / carrier_frequency(sat, sig.code, se.epoch.sats[sat].glo_fcn)
            # phase minus everything modelled: the integer ambiguity, or half a cycle off
            geo = se.truth.rho[sat] + CLIGHT * (se.truth.clock_s - se.truth.sat_clock_s[sat])
            rest = sig.cp - geo / lam - se.truth.ambiguity[(sat, sig.code)]
            if sig.lli & LLI_HALF_CYCLE:
                flagged += 1
                assert abs(rest) < 1e-6 or abs(rest - 0.5) < 1e-6
            else:
                assert abs(rest) < 1e-6
    assert flagged > 0


def test_elevation_mask_and_determinism(const):
    em = ErrorModel(elev_mask_deg=20.0)
    a = ObservationSimulator(const, {"a": SITE}, em, seed=4).run(T0, 3)["a"]
    b = ObservationSimulator(const, {"a": SITE}, em, seed=4).run(T0, 3)["a"]
    c = ObservationSimulator(const, {"a": SITE}, em, seed=5).run(T0, 3)["a"]
    assert all(el >= math.radians(20.0) for el in a[0].truth.el.values())
    assert a[0].epoch == b[0].epoch
    assert a[0].epoch != c[0].epoch
    with pytest.raises(ValueError, match="not after"):
        sim = ObservationSimulator(const, {"a": SITE}, em)
        sim.step(T0)
        sim.step(T0)
    with pytest.raises(ValueError, match="ECEF"):
        ObservationSimulator(const, {"a": [0.0, 0.0, 1.0]})
    with pytest.raises(ValueError, match="antenna b: trajectory"):
        ObservationSimulator(const, {"b": lambda t: np.zeros(2)}).step(T0)


def test_code_minus_phase_is_twice_the_ionosphere(const):
    # P - lambda L = 2 I + group delay - lambda N: the ionosphere delays code and advances phase
    from gnss.models.orbit import group_delay_m

    sim = ObservationSimulator(const, {"a": SITE}, ErrorModel.off(iono=True, tropo=True), seed=2)
    se = sim.run(T0, 1)["a"][0]
    n = 0
    for sat, sig in se.epoch.iter_signals():
        so = se.epoch.sats[sat]
        lam = CLIGHT / carrier_frequency(sat, sig.code, so.glo_fcn)
        eph = const.ephemeris(sat, se.truth.t_true)
        i = se.truth.iono_m[(sat, sig.code)]
        assert i > 0.5                                     # metres on L-band at daytime
        cmp_ = sig.pr - sig.cp * lam
        want = 2 * i + group_delay_m(eph, sig.code) - lam * se.truth.ambiguity[(sat, sig.code)]
        assert cmp_ == pytest.approx(want, abs=1e-6)
        n += 1
        # the 1/f^2 law between the signals of a satellite
        first = next(iter(so.signals))
        f0 = carrier_frequency(sat, first, so.glo_fcn)
        f = carrier_frequency(sat, sig.code, so.glo_fcn)
        assert i / se.truth.iono_m[(sat, first)] == pytest.approx((f0 / f) ** 2, rel=1e-12)
    assert n > 40


@pytest.mark.parametrize("moving,tol_hz", [(False, 2e-4), (True, 5e-3)])
def test_doppler_is_minus_the_phase_rate(const, moving, tol_hz):
    # The mean of the two end Dopplers equals minus the mean phase rate up to dt^2/12 times
    # the range jerk: ~1e-5 m/s static, ~1e-3 m/s on a 1 m/s boat turning on a 10 m circle.
    ant = boat_path(SITE, T0, speed_mps=1.0, heave_m=0.0, sway_m=0.0) if moving else SITE
    sim = ObservationSimulator(const, {"a": ant}, ErrorModel.off(), seed=2)
    a, b = sim.run(T0, 2)["a"]
    dt = b.truth.t_true - a.truth.t_true
    n = 0
    for sat, sig in b.epoch.iter_signals():
        s0 = a.epoch.signal(sat, sig.code)
        rate = (sig.cp - s0.cp) / dt
        assert 0.5 * (sig.dop + s0.dop) == pytest.approx(-rate, abs=tol_hz)
        assert abs(sig.dop) > 10.0
        n += 1
    assert n > 40


def test_error_model_rejects_bad_values():
    with pytest.raises(ValueError, match="slip_rate"):
        ErrorModel(slip_rate=-1.0)
    with pytest.raises(ValueError, match="elev_mask_deg"):
        ErrorModel(elev_mask_deg=95.0)
