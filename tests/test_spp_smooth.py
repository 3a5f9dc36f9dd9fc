"""Carrier-smoothed code (gnss.spp.smoothing) on simulated data with known truth, and on STR24."""

import copy
import math

import numpy as np
import pytest

from gnss.geodesy import ecef_to_enu, geodetic_to_ecef
from gnss.obs import LLI_SLIP
from gnss.sim.constellation import make_constellation
from gnss.sim.observations import ObservationSimulator
from gnss.sim.receiver import ErrorModel
from gnss.spp.smoothing import CodeSmoother, SmoothingOptions
from gnss.spp.solver import SppOptions, SppSolver
from gnss.time import GPSTime

T0 = GPSTime(2410, 36000.0)
SITE = geodetic_to_ecef([math.radians(-35.3), math.radians(149.1), 600.0])


@pytest.fixture(scope="module")
def const():
    return make_constellation(T0, "GE", seed=3)


def _sim(const, errors, n, signals=None, seed=2):
    sim = ObservationSimulator(const, {"a": SITE}, errors, seed=seed, signals=signals)
    return sim.store(T0, T0 + n), sim.run(T0, n)["a"]


def test_divergence_free_phase_follows_the_code_exactly(const):
    # No noise or multipath but a strong, changing ionosphere: the smoothed code must equal the
    # raw code (the phase proxy moves exactly like rho + I on every band), while a
    # single-band Hatch filter diverges by 2 dI/dt x window from it.
    em = ErrorModel.off(iono=True, iono_scale=5.0)
    _, eps = _sim(const, em, 240)
    sm = CodeSmoother()
    single = CodeSmoother()
    div_dual, div_single = [], []
    for se in eps:
        out, n = sm.smooth(se.epoch)
        one = copy.deepcopy(se.epoch)
        for so in one.sats.values():   # the second band loses its phase: one-band Hatch
            for code in list(so.signals)[1:]:
                so.signals[code].cp = math.nan
        out1, _ = single.smooth(one)
        for sat, so in se.epoch.sats.items():
            for code, s in so.signals.items():
                div_dual.append(abs(out.sats[sat].signals[code].pr - s.pr))
            c0 = next(iter(so.signals))
            div_single.append(abs(out1.sats[sat].signals[c0].pr - so.signals[c0].pr))
    assert max(n.values()) == 100                  # window 100 s at 1 Hz
    assert max(div_dual) < 1e-3
    assert max(div_single) > 0.02                  # divergence is real, and visible


def test_smoothing_reduces_position_noise(const):
    em = ErrorModel(code_sigma_m=0.6, multipath_code_m=0.3, multipath_tau_s=20.0)
    n = 200
    store, eps = _sim(const, em, n)
    err = {}
    for smooth in (False, True):
        solver = SppSolver(store, SppOptions(smoothing=smooth, iono="iflc"))
        e = []
        for se in eps:
            sol = solver.solve(se.epoch)
            assert sol.ok, sol.reason
            e.append(ecef_to_enu(sol.pos, se.truth.pos))
        err[smooth] = np.array(e)[100:]           # after one window
    rms = {k: np.sqrt(np.mean(v ** 2, axis=0)) for k, v in err.items()}
    # ionosphere-free code noise is ~3x the single-signal one; smoothing over 100 epochs of
    # phase takes most of it away (what is left is the correlated multipath)
    assert np.all(rms[True] < 0.5 * rms[False]), rms
    assert np.linalg.norm(rms[False]) > 0.5        # the noise was there to remove


def test_smoothing_has_no_lag_on_a_moving_receiver(const):
    # The phase carries the dynamics: on a boat at 5 m/s with code noise only, the smoothed
    # solution follows the truth (no lag) and is less noisy than the raw one.
    from gnss.sim.trajectory import boat_path

    em = ErrorModel.off(code_sigma_m=0.5, phase_sigma_m=0.002)
    sim = ObservationSimulator(const, {"a": boat_path(SITE, T0, speed_mps=5.0)}, em, seed=4)
    store, eps = sim.store(T0, T0 + 150), sim.run(T0, 150)["a"]
    err = {}
    for smooth in (False, True):
        solver = SppSolver(store, SppOptions(smoothing=smooth, iono="off", tropo=False))
        err[smooth] = np.array([ecef_to_enu(solver.solve(se.epoch).pos, se.truth.pos)
                                for se in eps])[50:]
    assert np.all(np.abs(err[True].mean(axis=0)) < 0.1), err[True].mean(axis=0)
    assert np.all(err[True].std(axis=0) < 0.5 * err[False].std(axis=0))


def _solve_with_smoother(eps, opts=SmoothingOptions()):
    sm = CodeSmoother(opts)
    return sm, [sm.smooth(se.epoch) for se in eps]


def test_restarts_on_lli_lock_gap_and_undetected_slips(const):
    em = ErrorModel(code_sigma_m=0.3, multipath_code_m=0.0)
    _, eps = _sim(const, em, 60)
    sat = sorted(eps[0].epoch.sats)[0]
    codes = list(eps[0].epoch.sats[sat].signals)
    eps = copy.deepcopy(eps)
    # epoch 20: loss-of-lock flag on the first signal -> the whole satellite restarts (pair)
    eps[20].epoch.sats[sat].signals[codes[0]].lli |= LLI_SLIP
    # epoch 30: lock time drops on the second signal
    for se in eps[30:]:
        se.epoch.sats[sat].signals[codes[1]].lock_s = float(se.truth.t_rx - eps[30].truth.t_rx)
    # epoch 40: a 3-cycle slip on the first band only, no flag: code test cannot see it
    # (0.6 m), the geometry-free phase does
    for se in eps[40:]:
        se.epoch.sats[sat].signals[codes[0]].cp += 3.0
    # epochs 45..49 missing -> no restart (gap 6 s < 30 s); 50 onwards ok
    for se in eps[45:50]:
        del se.epoch.sats[sat]
    sm, out = _solve_with_smoother(eps)
    n = [o[1].get((sat, codes[0])) for o in out]
    assert n[19] == 20 and n[20] == 1 and n[21] == 2            # LLI
    assert n[29] == 10 and n[30] == 1                           # lock time (whole satellite)
    assert n[39] == 10 and n[40] == 1                           # geometry-free slip
    assert n[44] == 5 and n[45] is None and n[50] == 6          # short gap bridged
    st = sm.stats.restarts
    assert st["lli"] == 1 and st["lock"] == 1 and st["gf"] >= 2 and st["gap"] == 0
    # a long gap restarts
    sm2, out2 = _solve_with_smoother(eps, SmoothingOptions(max_gap_s=3.0))
    assert [o[1].get((sat, codes[0])) for o in out2][50] == 1
    assert sm2.stats.restarts["gap"] >= 1


def test_doppler_and_code_jump_restarts_single_band(const):
    # One band only: no geometry-free test. A 10-cycle slip (1.9 m) passes the code test and
    # is caught by the Doppler; a 100 m code step (clock jump on code only) by the code test.
    em = ErrorModel(code_sigma_m=0.3, multipath_code_m=0.0)
    _, eps = _sim(const, em, 60, signals={"G": ("1C",), "E": ("1C",)})
    eps = copy.deepcopy(eps)
    sat = sorted(eps[0].epoch.sats)[0]
    for se in eps[10:]:
        se.epoch.sats[sat].signals["1C"].cp += 10.0
    for se in eps[20:]:
        se.epoch.sats[sat].signals["1C"].pr += 100.0
    sm, out = _solve_with_smoother(eps)
    n = [o[1][(sat, "1C")] for o in out]
    assert n[9] == 10 and n[10] == 1 and n[19] == 10 and n[20] == 1
    assert max(n) == 30                                  # single-band window 30 s
    assert sm.stats.restarts["doppler"] == 1 and sm.stats.restarts["jump"] == 1
    # after the restarts the smoothed code follows the (stepped) raw code again
    sig = [o[0].sats[sat].signals["1C"].pr - se.epoch.sats[sat].signals["1C"].pr
           for o, se in zip(out, eps)]
    assert abs(sig[-1]) < 1.0


def test_repeated_epoch_and_bad_options():
    from gnss.obs import Epoch, SignalObs

    ep = Epoch(T0)
    ep.add("G01", SignalObs("1C", pr=2.2e7, cp=1.15e8))
    sm = CodeSmoother()
    sm.smooth(ep)
    out, n = sm.smooth(ep)          # same time again: state restarts, raw code out
    assert n[("G01", "1C")] == 1 and out.sats["G01"].signals["1C"].pr == 2.2e7
    assert ep.sats["G01"].signals["1C"].pr == 2.2e7     # input untouched
    with pytest.raises(ValueError, match="window_s"):
        SmoothingOptions(window_s=0.0)


# --- real data ------------------------------------------------------------------------------
STR24_TRUTH = np.array([-4467074.3577, 2683011.9038, -3667008.2845])
RTKLIB_RMS_ENU = np.array([0.200, 0.937, 4.031])   # reference .pos vs truth (README, benchmark)


def test_str24_smoothed_beats_unsmoothed_and_rtklib_vertically(shared):
    from gnss.io.reader import read_log
    from gnss.time import parse_time_hint

    log = read_log(shared("swift-gnss-converters/week-rollover-STR24.rtcm3"),
                   time_hint=parse_time_hint("2018-07-14"))
    enu = {}
    for smooth in (False, True):
        solver = SppSolver(log.nav, SppOptions(smoothing=smooth))
        sols = [solver.solve(e) for e in log.epochs]
        assert all(s.ok for s in sols)
        enu[smooth] = ecef_to_enu(np.array([s.pos for s in sols]), STR24_TRUTH)
    std = {k: v.std(axis=0) for k, v in enu.items()}
    rms = {k: np.sqrt(np.mean(v ** 2, axis=0)) for k, v in enu.items()}
    # measured: std (0.56, 0.78, 1.52) -> (0.18, 0.20, 0.53) m; RMS (1.02, 1.30, 1.55) ->
    # (0.87, 1.06, 0.71) m; what is left horizontally is the mean, i.e. broadcast orbit/clock
    # errors of single satellites (G22 +2.9 m, also seen by STR17's receiver), which no
    # smoothing removes.
    assert np.all(std[True] < 0.45 * std[False]), std
    assert np.all(rms[True] < rms[False]), rms
    assert rms[True][2] < 0.25 * RTKLIB_RMS_ENU[2]
    assert np.sqrt(np.mean(np.sum(enu[True] ** 2, axis=1))) < 1.8
    assert np.all(rms[True] < [1.0, 1.2, 0.9]), rms
