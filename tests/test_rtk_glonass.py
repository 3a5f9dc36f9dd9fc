"""GLONASS ambiguity resolution: the inter-channel bias fit, the "auto" calibration on simulated
receivers with and without differing biases, and on the real mixed-make STR24/STR17 pair."""

import math

import numpy as np
import pytest

from gnss.geodesy import enu_to_ecef, geodetic_to_ecef
from gnss.obs import CLIGHT
from gnss.rtk import GlonassAr, RtkOptions, RtkSolver, post_process
from gnss.rtk.glonass import GLO_CHECK_EPOCHS, channel_numbers, fit_icb
from gnss.sim.constellation import make_constellation
from gnss.sim.observations import ObservationSimulator
from gnss.sim.receiver import ErrorModel
from gnss.solution.model import Q_FIX
from gnss.time import GPSTime

T0 = GPSTime(2410, 36000.0)
BASE = geodetic_to_ecef([math.radians(47.4), math.radians(8.5), 450.0])
ROVER = enu_to_ecef([30.0, 55.0, -2.0], BASE)
LAM1 = CLIGHT / 1602.0e6


def test_channel_numbers_from_wavelengths():
    k = np.array([-7, 0, 6, -2])
    lam = np.concatenate([CLIGHT / (1602.0e6 + k[:2] * 0.5625e6), CLIGHT / (1246.0e6 + k[2:] * 0.4375e6)])
    assert channel_numbers(lam, np.array([0, 0, 1, 1])).tolist() == k.tolist()


@pytest.mark.parametrize("c", [-0.0475, 0.0, 0.021, 0.09])
def test_fit_icb_recovers_the_bias_rate(c):
    rng = np.random.default_rng(3)
    dk = np.array([-1.0, -3.0, -4.0, 2.0, 5.0])
    a = rng.integers(-40, 40, len(dk)) + c * dk + rng.normal(0.0, 0.004, len(dk))
    got, worst = fit_icb(a, dk)
    assert abs(got - c) < 0.003 and worst < 0.015


def test_fit_icb_refuses_what_it_cannot_tell_apart():
    # one DD: any c fits it; steps sharing a factor 6: c and c + 1/6 fit alike
    assert math.isnan(fit_icb(np.array([3.1]), np.array([2.0]))[0])
    assert math.isnan(fit_icb(np.array([3.1, 5.2]), np.array([6.0, 12.0]))[0])
    # no linear bias explains these fractions
    _, worst = fit_icb(np.array([10.0, 7.3, -2.45]), np.array([1.0, 2.0, 3.0]))
    assert worst > 0.1


def test_auto_needs_agreeing_epochs_in_a_row():
    g = GlonassAr("auto")
    dk, slot, sig = np.array([-1.0, -3.0, 2.0]), np.zeros(3), np.full(3, 0.01)
    good = np.array([4.0, -7.0, 12.0]) + 0.03 * dk
    for _ in range(GLO_CHECK_EPOCHS - 1):
        assert not g.test(good, sig, dk, slot)
    assert not g.test(good + np.array([0.2, 0.0, 0.0]), sig, dk, slot)   # one bad epoch: restart
    for _ in range(GLO_CHECK_EPOCHS - 1):
        assert not g.test(good, sig, dk, slot)
    assert g.test(good, sig, dk, slot) and abs(g.icb[0] - 0.03) < 1e-9
    assert g.eligible(0) and not g.eligible(1)    # G2 was never calibrated


def test_receiver_types_and_modes():
    assert GlonassAr("auto").set_receivers("SEPT POLARX5", "sept  polarx5")
    assert not GlonassAr("auto").set_receivers("SEPT POLARX5", "TRIMBLE NETR9")
    assert not GlonassAr("auto").set_receivers(None, None)
    assert not GlonassAr("off").set_receivers("X", "X")
    on = GlonassAr("on")
    assert on.on and on.icb is None and on.eligible(1)
    for bad in (lambda: RtkOptions(glonass_ar="maybe"), lambda: GlonassAr("ON")):
        with pytest.raises(ValueError, match="glonass_ar"):
            bad()


def _glonass_run(errors, opts, n=45, receivers=(None, None)):
    const = make_constellation(T0, "GR", seed=4)
    sim = ObservationSimulator(const, {"base": BASE, "rover": ROVER}, errors, seed=2)
    nav = sim.store(T0, T0 + n)
    eps = sim.run(T0, n)
    solver = RtkSolver(opts)
    solver.set_base_position(BASE)
    solver.glonass.set_receivers(*receivers)
    sols = [solver.update(r.epoch, b.epoch, nav) for r, b in zip(eps["rover"], eps["base"])]
    return sols, eps, solver


def _n_amb(sol) -> int:
    """DD ambiguities in the epoch's integer resolution ("fix 26/26" -> 26)."""
    return int(sol.quality.split("/")[1].split(",")[0]) if sol.quality.startswith("fix") else 0


def _glonass_dd_errors(solver, eps):
    """Held GLONASS DD ambiguities minus the simulator's integers [cycles]."""
    st = solver.st
    tr, tb = eps["rover"][-1].truth, eps["base"][-1].truth
    by_slot = {}
    for (sat, slot), col in st.amb.items():
        if sat[0] != "R":
            continue
        codes = st.info[(sat, slot)].codes
        by_slot.setdefault(slot, []).append((sat, st.x[col], tr.ambiguity[(sat, codes[0])]
                                             - tb.ambiguity[(sat, codes[1])]))
    out = []
    for rows in by_slot.values():
        _, x0, n0 = rows[0]
        out += [(x - x0) - (n - n0) for _, x, n in rows[1:]]
    return np.array(out)


def test_same_receivers_fix_glonass_from_the_start():
    em = ErrorModel(glonass_phase_icb_m=0.004, glonass_code_ifb_m=0.3)   # shared: cancels
    opts = RtkOptions(systems="GR", tropo=False)
    sols, eps, solver = _glonass_run(em, opts, n=30, receivers=("U-BLOX ZED-F9P", "u-blox ZED-F9P"))
    assert solver.glonass.on and solver.glonass.icb is None
    fixed = [s for s in sols if s.status == Q_FIX]
    assert len(fixed) >= 20
    assert max(np.linalg.norm(s.pos - e.truth.pos) for s, e in zip(sols, eps["rover"])
               if s.status == Q_FIX) < 0.03
    d = _glonass_dd_errors(solver, eps)
    assert len(d) >= 6 and np.all(np.abs(d - np.round(d)) < 0.05) and np.all(np.abs(d) < 0.05)
    # GLONASS is in the integer resolution: more DD ambiguities than with it float
    off = _glonass_run(em, opts.with_(glonass_ar="off"), n=30)[0]
    assert _n_amb(sols[-1]) >= _n_amb(off[-1]) + 6


def test_different_receivers_are_calibrated_before_glonass_is_fixed():
    icb = 0.006   # rover only [m per channel]: 0.032 cycle per channel on G1
    em = {"base": ErrorModel(), "rover": ErrorModel(glonass_phase_icb_m=icb, glonass_code_ifb_m=0.4)}
    sols, eps, solver = _glonass_run(em, RtkOptions(systems="GR", tropo=False))
    g = solver.glonass
    assert g.on and g.icb is not None, "auto never calibrated"
    assert abs(g.icb[0] - icb / LAM1) < 0.004
    assert abs(g.icb[1] - icb / (CLIGHT / 1246.0e6)) < 0.004
    on_at = solver.stats["glonass_ar_on_epoch"]
    assert GLO_CHECK_EPOCHS <= on_at < 40
    late = [s for s, e in zip(sols[on_at:], eps["rover"][on_at:]) if s.status == Q_FIX]
    assert len(late) >= 0.9 * (len(sols) - on_at)
    assert max(np.linalg.norm(s.pos - ROVER) for s in late) < 0.03
    # the held GLONASS DDs are the integers plus the calibrated bias, not bare integers
    d = _glonass_dd_errors(solver, eps)
    assert np.max(np.abs(d - np.round(d))) > 0.05
    off_sols, _, off = _glonass_run(em, RtkOptions(systems="GR", tropo=False, glonass_ar="off"))
    assert not off.glonass.on
    assert _n_amb(sols[-1]) >= _n_amb(off_sols[-1]) + 6
    # taking the biases to cancel ("on") fixes GLONASS to the wrong integers' neighbourhood:
    # the calibrated run stays as accurate as GLONASS float, the blind one does not
    on_sols = _glonass_run(em, RtkOptions(systems="GR", tropo=False, glonass_ar="on"))[0]

    def mean_err(ss):
        return np.mean([np.linalg.norm(s.pos - ROVER) for s in ss[on_at:] if s.status == Q_FIX])

    assert mean_err(sols) < mean_err(off_sols) + 0.001
    # (1.47 x since the post-fit residual test and the fix validation keep the worst of the
    # blind fixes out; 1.5 x before)
    assert mean_err(on_sols) > 1.3 * mean_err(sols)


def test_mixed_make_str_pair_calibrates_and_keeps_every_fix():
    """STR24 (Trimble NetR9, no RTCM 1033) vs STR17 (Septentrio PolaRx5): "auto" measures the
    inter-channel bias difference (-0.048 cycle per channel on G1, -0.024 on G2), then fixes
    GLONASS without losing a fix or fixing wrong."""
    from tests.conftest import read_str_pair

    rover, base = read_str_pair(300)
    solver = RtkSolver(RtkOptions())
    sols = post_process(rover, base, RtkOptions(), solver=solver)
    g = solver.glonass
    assert g.on and g.icb is not None
    assert abs(g.icb[0] + 0.0475) < 0.004 and abs(g.icb[1] + 0.024) < 0.004
    assert solver.stats["glonass_ar_on_epoch"] < 60
    t0 = base.epochs[0].time.seconds
    with_base = [s for s in sols if s.time.seconds >= t0 - 0.01]
    fixed = [s for s in with_base if s.status == Q_FIX]
    assert len(fixed) >= 0.99 * len(with_base)
    truth = np.array([-4467074.3577, 2683011.9038, -3667008.2845])
    assert max(np.linalg.norm(s.pos - truth) for s in fixed) < 0.10
    assert solver.stats["fix_rejected_validation"] == 0


def test_cli_reports_what_became_of_glonass(tmp_path, capsys):
    from tests.conftest import shared_file
    from tools.cli.post_rtk import main, rtk_options
    import argparse

    out = tmp_path / "str.pos"
    rc = main([str(shared_file("swift-gnss-converters/week-rollover-STR24.rtcm3")),
               str(shared_file("swift-gnss-converters/week-rollover-STR17.rtcm3")),
               "--glonass-ar", "auto", "--no-progress", "-o", str(out)])
    assert rc == 0
    head = [ln for ln in out.read_text().splitlines() if ln.startswith("% glonass ar")]
    assert len(head) == 1 and "fixed from epoch" in head[0] and "G1 -0.04" in head[0]
    # it says why it had to calibrate: the logs' RTCM 1033 name two makes
    assert "auto (different receiver types (rover TRIMBLE NETR9, base SEPT POLARX5))" in head[0]
    assert "GLONASS AR: auto (" in capsys.readouterr().err
    assert rtk_options(argparse.Namespace(glonass_ar="off")).glonass_ar == "off"


def test_simulator_bias_fields_are_checked():
    with pytest.raises(ValueError, match="glonass_phase_icb_m"):
        ErrorModel(glonass_phase_icb_m=float("nan"))
    with pytest.raises(ValueError, match="glonass_code_ifb_m"):
        ErrorModel(glonass_code_ifb_m=float("inf"))
