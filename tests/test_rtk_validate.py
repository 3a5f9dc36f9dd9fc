"""Never a wrong fix: the checks a fix passes before it is output or held, the reason of every
float epoch (in the .pos and counted by the report), every epoch with a solution output,
slip tests that cannot reset ambiguities epoch after epoch, u-blox RAWX phase rules."""

import dataclasses
import math
import struct

import numpy as np
import pytest

from gnss.geodesy import enu_to_ecef, geodetic_to_ecef
from gnss.obs import LLI_HALF_CYCLE, LLI_SLIP
from gnss.rtk import RtkOptions, RtkSolver, load_options
from gnss.rtk.dd import SingleDiff, dd_operator, references
from gnss.rtk.fixing import REASONS
from gnss.rtk.slipdetect import MONITOR_EPOCHS, SlipDetector
from gnss.rtk.validate import CodeMonitor, fixed_float_distance, jump_distance
from gnss.rtk.zd import ZdObs
from gnss.sim.constellation import make_constellation
from gnss.sim.observations import ObservationSimulator
from gnss.sim.receiver import ErrorModel
from gnss.solution.model import Q_FIX, Q_FLOAT, Q_SINGLE
from gnss.time import GPSTime

T0 = GPSTime(2410, 36000.0)
BASE = geodetic_to_ecef([math.radians(59.35), math.radians(18.07), 30.0])
ROVER = enu_to_ecef([400.0, -250.0, 3.0], BASE)


@pytest.fixture(scope="module")
def const():
    return make_constellation(T0, "GEC", seed=3)


@pytest.fixture(scope="module")
def static_run(const):
    sim = ObservationSimulator(const, {"base": BASE, "rover": ROVER}, ErrorModel(), seed=4)
    return sim.store(T0, T0 + 400), sim.run(T0, 400)


def _solve(opts, nav, eps, tamper=None):
    solver = RtkSolver(opts)
    solver.set_base_position(BASE)
    sols = []
    for k, (r, b) in enumerate(zip(eps["rover"], eps["base"])):
        ep = r.epoch if tamper is None else tamper(k, r)
        sols.append(solver.update(ep, b.epoch, nav))
    return sols, solver


def test_fixed_float_distance_is_in_sigma_of_their_difference():
    P = np.diag([0.04, 0.04, 0.09, 1.0])        # float: 20 cm, 20 cm, 30 cm
    Pa = np.diag([1e-4, 1e-4, 1e-4, 0.0])
    x = np.zeros(4)
    d = fixed_float_distance(x, P, np.array([0.2, 0.0, 0.0, 0.0]), Pa)
    assert d == pytest.approx(0.2 / math.sqrt(0.04 - 1e-4 + 1e-6), rel=1e-6)
    assert fixed_float_distance(x, P, np.array([0.0, 0.0, 1.5, 0.0]), Pa) > 4.0
    # held (P ~ Pa): the 1 mm floor keeps it finite
    assert fixed_float_distance(x, Pa, np.array([5e-4, 0, 0, 0]), Pa) < 1.0


def test_jump_distance_tolerance():
    c = np.eye(3) * 1e-4
    jump, tol = jump_distance(np.array([0.3, 0.0, 0.0]), c, np.zeros(3), c, 4.0, 0.05)
    assert jump == pytest.approx(0.3) and tol == pytest.approx(4.0 * math.sqrt(2e-4) + 0.05)


def _geometry(n=10, seed=1):
    rng = np.random.default_rng(seed)
    az = rng.uniform(0, 2 * np.pi, n)
    el = rng.uniform(np.radians(20), np.radians(85), n)
    los = np.column_stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)])
    return los, el


def _code_epoch(los, el, offset, rng, sigma=0.5):
    """SD code residuals of a rover whose code says it is ``offset`` (ENU-like, m) away from
    the fixed position (linearisation point 0)."""
    n = len(el)
    sd_p = -los @ offset + rng.normal(0, sigma, n)
    sd = SingleDiff(np.arange(n), np.arange(n), np.array([f"G{i + 1:02d}" for i in range(n)]),
                    np.zeros(n, int), np.full(n, 0.19), np.zeros(n), sd_p, np.full(n, 1e-5),
                    np.full(n, 2 * sigma ** 2), el, los, np.zeros(n, int), [("G", 0, "1C", "1C")])
    ref = references(sd, np.ones(n, bool))
    Dp, rows = dd_operator(sd, np.ones(n, bool), ref)
    return sd, {"Dp": Dp, "rows_p": rows, "n_p": len(rows), "xlin": np.zeros(3)}


@pytest.mark.parametrize("offset,fires", [((1.0, 0.0, 0.0), True), ((0.0, 0.0, 0.0), False),
                                          ((0.25, 0.0, 0.0), False)])
def test_code_monitor_sees_a_fixed_solution_the_code_disagrees_with(offset, fires):
    los, el = _geometry()
    rng = np.random.default_rng(5)
    mon = CodeMonitor(5.0, 0.5, 30.0)
    fired_at = None
    for k in range(900):
        sd, dd = _code_epoch(los, el, np.array(offset), rng)
        if mon.add(np.zeros(3), sd, dd, float(k)) and fired_at is None:
            fired_at = k
    assert (fired_at is not None) == fires
    if fires:
        assert 150 <= fired_at <= 600        # needs a few independent (60 s) samples


def _receiver_to_sat_units(nav, eps):
    """Per rover epoch: satellite -> unit vector satellite -> receiver (range grows along it)."""
    from gnss.models.orbit import satellite_states

    out = []
    for r in eps["rover"]:
        sats = sorted(r.epoch.sats)
        pos = satellite_states([nav.select(s, r.truth.t_true) for s in sats], r.truth.t_true).pos
        d = ROVER - pos
        out.append(dict(zip(sats, d / np.linalg.norm(d, axis=1)[:, None])))
    return out


def test_held_fix_the_code_contradicts_is_reset(static_run):
    """From epoch 60 on, when the fix is held, the rover's code says 1.5 m east of where its
    phase puts it (the situation of a held wrong fix: the held ambiguities and the phases
    agree with each other, only the code disagrees). The code check rejects the fix and
    resets every ambiguity (here the phases were right: they fix again at once); with a
    0.2 m disagreement it never fires."""
    import copy

    nav, eps = static_run
    east = enu_to_ecef([1.0, 0.0, 0.0], ROVER) - ROVER
    units = _receiver_to_sat_units(nav, eps)

    def shifted(metres):
        def tamper(k, r):
            for sat, so in r.epoch.sats.items():
                for sig in so.signals.values():
                    sig.pr += (metres if k >= 60 else 0.0) * float(units[k][sat] @ east)
            return r.epoch
        return tamper

    sols, solver = _solve(RtkOptions(systems="GEC"), nav, copy.deepcopy(eps), shifted(1.5))
    assert solver.stats["code_check_resets"] >= 1
    first = next(k for k, s in enumerate(sols) if s.reason.startswith(
        "code check: the code puts the fixed solution"))
    assert 60 + 90 < first < 60 + 300     # a few independent (60 s) code samples
    sols, solver = _solve(RtkOptions(systems="GEC"), nav, copy.deepcopy(eps), shifted(0.2))
    assert solver.stats["code_check_resets"] == 0
    assert sum(s.status == Q_FIX for s in sols) >= 390


def test_every_float_epoch_has_a_reason_of_a_known_category(const):
    errors = ErrorModel(slip_rate=0.03, outage_rate=0.02, multipath_code_m=1.5)
    sim = ObservationSimulator(const, {"base": BASE, "rover": ROVER}, errors, seed=9)
    nav, eps = sim.store(T0, T0 + 80), sim.run(T0, 80)
    sols, _ = _solve(RtkOptions(systems="G", frequencies=1, ratio=6.0), nav, eps)
    floats = [s for s in sols if s.status != Q_FIX]
    assert len(floats) >= 10
    assert all(s.reason.split(":")[0] in REASONS for s in floats), \
        {s.reason for s in floats if s.reason.split(":")[0] not in REASONS}


def test_hold_starts_after_consecutive_validated_fixes_in_static_mode(static_run):
    nav, eps = static_run
    eps = {k: v[:40] for k, v in eps.items()}
    sols, solver = _solve(RtkOptions(systems="GEC", mode="static", hold_after=7), nav, eps)
    fixed = [k for k, s in enumerate(sols) if s.status == Q_FIX]
    held = [k for k, s in enumerate(sols) if s.quality.endswith("held")]
    assert held and held[0] == fixed[6] and fixed[:7] == list(range(fixed[0], fixed[0] + 7))
    assert solver.stats["hold_updates"] == len(held)


def test_min_lock_delays_the_first_fix(static_run):
    nav, eps = static_run
    eps = {k: v[:30] for k, v in eps.items()}
    base, _ = _solve(RtkOptions(systems="GEC"), nav, eps)
    late, _ = _solve(RtkOptions(systems="GEC", min_lock_epochs=8), nav, eps)
    first = [next(k for k, s in enumerate(x) if s.status == Q_FIX) for x in (base, late)]
    # an ambiguity counts the epochs it was used in, this one included
    assert first[1] == 7 and first[0] < 7
    assert all(s.reason.startswith("satellites:") for s in late[:7])


def test_no_double_differences_falls_back_to_spp_flagged(static_run):
    """One satellite per system in common (a base that lost most of the sky): no DD can be
    formed, the epoch still gets the rover's SPP, flagged single, with the reason."""
    nav, eps = static_run
    solver = RtkSolver(RtkOptions(systems="GEC"))
    solver.set_base_position(BASE)
    r, b = eps["rover"][0].epoch, eps["base"][0].epoch
    keep = {}
    for sat in sorted(b.sats):
        keep.setdefault(sat[0], sat)
    b = type(b)(b.time, {s: b.sats[s] for s in keep.values()}, station_id=b.station_id)
    sol = solver.update(r, b, nav)
    assert sol.status == Q_SINGLE and sol.ok
    assert sol.reason.startswith("satellites: no double differences")
    assert np.linalg.norm(sol.pos - ROVER) < 30.0


def test_new_options_from_toml(tmp_path):
    p = tmp_path / "rtk.toml"
    p.write_text("[rtk]\nmin-lock-epochs = 3\nar_elev_mask_deg = 20.0\nmin_fix_sats = 6\n"
                 "min_hold_sats = 7\nhold_after = 10\nfix_float_sigma = 3.5\njump_sigma = 5.0\n"
                 "jump_min_m = 0.1\ncode_check_sigma = 0.0\n"
                 'rover_receiver = "u-blox ZED-F9P"\nbase_receiver = "u-blox ZED-F9P"\n')
    o = load_options(p)
    assert (o.min_lock_epochs, o.ar_elev_mask_deg, o.min_fix_sats, o.min_hold_sats,
            o.hold_after, o.fix_float_sigma, o.jump_sigma, o.jump_min_m,
            o.code_check_sigma) == (3, 20.0, 6, 7, 10, 3.5, 5.0, 0.1, 0.0)
    assert o.rover_receiver == o.base_receiver == "u-blox ZED-F9P"


def _zd(t, cp, dop, lli=None, lock=None):
    n = len(cp)
    return ZdObs(GPSTime(2000, t), np.array([f"G{i + 1:02d}" for i in range(n)]),
                 np.zeros(n, int), np.array(["1C"] * n), np.full(n, 2e7), np.array(cp, float),
                 np.array(dop, float), np.full(n, 0.19),
                 np.zeros(n, int) if lli is None else np.array(lli), np.full(n, math.nan)
                 if lock is None else np.array(lock, float), np.full(n, 45.0),
                 np.zeros((n, 3)), np.zeros(n), {})


def test_doppler_of_the_wrong_sign_switches_its_test_off():
    det = SlipDetector(gf_m=0.05, doppler_cycles=5.0)
    rates = np.array([-800.0, 300.0, 1500.0, -2200.0, 50.0])
    fired = []
    for k in range(60):
        cp = 1000.0 + rates * k            # phase rate = -Doppler (RINEX) ...
        fired.append(len(det.detect(_zd(float(k), cp, rates))))   # ... but Doppler = +rate
    assert "doppler" in det.disabled
    assert sum(fired[MONITOR_EPOCHS + 1:]) == 0       # no more resets once off
    assert 0 < det.counts["doppler"] <= 5 * MONITOR_EPOCHS


def test_half_cycle_flag_change_is_a_slip():
    det = SlipDetector()
    det.detect(_zd(0.0, [1.0, 2.0, 3.0], [0, 0, 0], lli=[LLI_HALF_CYCLE, 0, 0]))
    got = det.detect(_zd(1.0, [1.0, 2.0, 3.0], [0, 0, 0], lli=[0, 0, 0]))
    assert got == {("G01", 0)} and det.counts["half"] == 1


def _rawx(tow, meas, version=1):
    body = b"".join(struct.pack("<ddfBBBBHBBBBBx", *m) for m in meas)
    payload = struct.pack("<dHbBBB2x", tow, 2300, 18, len(meas), 1, version) + body
    from gnss.io.ubx_encode import ubx_frame
    return ubx_frame(0x02, 0x15, payload)


def test_ublox_rawx_phase_rules():
    """RTKLIB demo5's u-blox rules: cpStdev beyond 5 (Gen8) not used, index 15 flags the next
    phase as slipped, a change of the half-cycle-subtracted bit is a slip, BeiDou GEO phases
    are half a cycle off."""
    from gnss.io.ubx import UbxDecoder

    dec = UbxDecoder()
    trk = 1 | 2 | 4

    def meas(sat_gnss, sv, cp, cpstd, t, lock=5000):
        return (2.2e7, cp, -100.0, sat_gnss, sv, 0, 0, lock, 45, 5, cpstd, 4, t)

    eps = []
    for k in range(4):
        m = [meas(0, 1, 1000.0 + k, 2, trk), meas(0, 2, 2000.0 + k, 6 if k == 1 else 2, trk),
             meas(0, 3, 3000.0 + k, 15 if k == 1 else 2, trk),
             meas(0, 4, 4000.0 + k, 2, trk | (8 if k >= 2 else 0), lock=5000 + 1000 * k),
             meas(3, 2, 5000.0 + k, 2, trk)]
        (ep,) = dec.decode(_rawx(100.0 + k, m, version=0))
        eps.append(ep)
    s = {sat: eps[k].sats[sat].signals for k in range(4) for sat in eps[k].sats}
    assert math.isnan(eps[1].sats["G02"].signals["1C"].cp)              # cpStdev 6 > 5
    assert eps[2].sats["G02"].signals["1C"].cp == 2002.0
    assert math.isnan(eps[1].sats["G03"].signals["1C"].cp)
    assert eps[2].sats["G03"].signals["1C"].lli & LLI_SLIP              # after index 15
    assert eps[2].sats["G04"].signals["1C"].lli & LLI_SLIP              # halfc 0 -> 1
    assert not eps[3].sats["G04"].signals["1C"].lli & LLI_SLIP
    assert eps[0].sats["C02"].signals["2I"].cp == 5000.5                # BeiDou GEO
    assert not eps[0].sats["G01"].signals["1C"].lli
    assert s and dec.counts["rawx_phase_std_too_large"] == 2


@pytest.fixture(scope="module")
def gps_l1_run(const):
    """120 s of GPS L1 only, with the rover's satellites ordered by elevation (all visible
    throughout): a sky whose ambiguity sets can be made as weak as a single-frequency u-blox's."""
    from gnss.models.orbit import satellite_states

    sim = ObservationSimulator(const, {"base": BASE, "rover": ROVER}, ErrorModel(), seed=4)
    nav, eps = sim.store(T0, T0 + 120), sim.run(T0, 120)
    r0 = eps["rover"][0]
    gps = sorted(s for s in r0.epoch.sats
                 if s[0] == "G" and all(s in r.epoch.sats for r in eps["rover"]))
    pos = satellite_states([nav.select(s, r0.truth.t_true) for s in gps], r0.truth.t_true).pos
    up = enu_to_ecef([0.0, 0.0, 1.0], ROVER) - ROVER
    el = [float((p - ROVER) @ up / np.linalg.norm(p - ROVER)) for p in pos]
    return nav, eps, [s for _, s in sorted(zip(el, gps), reverse=True)]


def _sky(sats, fewer=None, from_epoch=None):
    """Rover epochs with only ``sats`` (the first ``fewer`` of them from ``from_epoch`` on)."""
    def tamper(k, r):
        e = r.epoch
        use = sats if from_epoch is None or k < from_epoch else sats[:fewer]
        return type(e)(e.time, {s: e.sats[s] for s in use}, station_id=e.station_id)
    return tamper


def test_a_run_of_fixes_starts_only_from_a_strong_set(gps_l1_run):
    """The first fix of a run needs first_fix_min_ambiguities and first_fix_ratio (a walking
    u-blox pair's wrong fixes began as 5-7 ambiguity sets at ratio 3.7-5.1); fixes that
    continue a run need only min_fix_ambiguities, since the jump test checks them against the
    previous fix."""
    nav, eps, sats = gps_l1_run
    opts = RtkOptions(systems="G", frequencies=1, first_fix_min_ambiguities=7)
    # 8 satellites: 7 DD ambiguities, the run starts
    sols, _ = _solve(opts, nav, eps, _sky(sats[:8]))
    fixed = [k for k, s in enumerate(sols) if s.status == Q_FIX]
    assert len(fixed) >= 60
    # 7 satellites: 6 ambiguities pass LAMBDA but may not start a run
    sols, _ = _solve(opts, nav, eps, _sky(sats[:7]))
    assert not any(s.status == Q_FIX for s in sols)
    weak = [s.reason for s in sols if s.reason.startswith("validation: a first fix needs")]
    assert len(weak) >= 30 and "needs >= 7 ambiguities, ratio >= 5 and success rate >= " \
        "0.9999 (got 6," in weak[0]
    loose = dataclasses.replace(opts, first_fix_min_ambiguities=6)
    sols, _ = _solve(loose, nav, eps, _sky(sats[:7]))
    assert sum(s.status == Q_FIX for s in sols) >= 60
    # a run started with 8 satellites goes on fixing after one of them sets at epoch 90
    sols, _ = _solve(opts, nav, eps, _sky(sats[:8], 7, from_epoch=90))
    assert fixed[0] < 90 and all(s.status == Q_FIX for s in sols[90:])
    assert {s.ns for s in sols[90:]} == {7}
    # the ratio a run starts from is the larger of first_fix_ratio and ratio, the success
    # rate the larger of first_fix_success and min_success
    for strict in ({"first_fix_ratio": 1e9}, {"ratio": 1e9}):
        sols, _ = _solve(dataclasses.replace(opts, **strict), nav, eps, _sky(sats[:8]))
        assert not any(s.status == Q_FIX for s in sols), strict


def test_a_first_fix_needs_a_higher_success_rate_than_one_that_continues_a_run():
    """first_fix_success (0.9999, or min_success if higher) gates the start of a run only."""
    from types import SimpleNamespace

    from gnss.rtk.ar import ArOutcome
    from gnss.rtk.fixing import Fixer
    from gnss.rtk.glonass import GlonassAr

    opts = RtkOptions(code_check_sigma=0.0)
    st = SimpleNamespace(x=np.zeros(8), P=np.eye(8))
    out = ArOutcome(True, np.zeros(8), 0.5 * np.eye(8), np.zeros((0, 8)), np.zeros(0), 8, 8,
                    10.0, 0.99985, "")
    fixer = Fixer(opts, GlonassAr(opts.glonass_ar), {})
    why = fixer._validate(st, None, out, None, 0.0, clean=True)
    assert why.startswith("validation: a first fix needs") and "success rate 0.999850" in why
    fixer.nfix = 3        # the same set continuing a run: min_success (0.999) applies
    assert fixer._validate(st, None, out, None, 1.0, clean=True) == ""
    fixer.nfix = 0
    loose = Fixer(dataclasses.replace(opts, first_fix_success=0.999), GlonassAr(opts.glonass_ar), {})
    assert loose._validate(st, None, out, None, 0.0, clean=True) == ""
    strict = Fixer(dataclasses.replace(opts, first_fix_success=0.0, min_success=0.99999),
                   GlonassAr(opts.glonass_ar), {})
    assert "success rate >= 0.99999" in strict._validate(st, None, out, None, 0.0, clean=True)
