"""RTK filter on simulated two-antenna data: exact recovery without errors, integer DD
ambiguities equal to the simulator's, slips, late base data, moving base with a length."""

import math

import numpy as np
import pytest

from gnss.geodesy import enu_to_ecef, geodetic_to_ecef
from gnss.rtk import RtkOptions, RtkSolver
from gnss.sim.constellation import make_constellation
from gnss.sim.observations import ObservationSimulator
from gnss.sim.receiver import ErrorModel
from gnss.sim.trajectory import boat_path
from gnss.solution.model import Q_FIX, Q_FLOAT, Q_SINGLE
from gnss.time import GPSTime

T0 = GPSTime(2410, 36000.0)
BASE = geodetic_to_ecef([math.radians(59.35), math.radians(18.07), 30.0])
ROVER = enu_to_ecef([25.0, -40.0, 3.0], BASE)


@pytest.fixture(scope="module")
def const():
    return make_constellation(T0, "GEC", seed=3)


def _run(const, antennas, errors, n, opts, seed=1, base_every=1, set_base=True):
    sim = ObservationSimulator(const, antennas, errors, seed=seed)
    nav = sim.store(T0, T0 + n)
    eps = sim.run(T0, n)
    solver = RtkSolver(opts)
    if set_base and opts.mode != "moving-base":
        solver.set_base_position(BASE)
    sols = []
    for k, (r, b) in enumerate(zip(eps["rover"], eps["base"])):
        sols.append(solver.update(r.epoch, b.epoch if k % base_every == 0 else None, nav))
    return sols, eps, solver


def test_exact_without_errors_fixes_to_the_truth(const):
    opts = RtkOptions(systems="GEC", tropo=False)
    sols, eps, solver = _run(const, {"base": BASE, "rover": ROVER}, ErrorModel.off(), 15, opts)
    st = [s.status for s in sols]
    assert st[0] in (Q_FIX, Q_FLOAT) and st[-5:] == [Q_FIX] * 5
    for s in sols:
        if s.status == Q_FIX:
            assert np.linalg.norm(s.pos - ROVER) < 1e-3
    # The held double-differenced ambiguities are the simulator's integers.
    st_ = solver.st
    truth_r, truth_b = eps["rover"][-1].truth, eps["base"][-1].truth
    checked = 0
    by_group = {}
    for (sat, slot), col in st_.amb.items():
        codes = st_.info[(sat, slot)].codes
        n_true = truth_r.ambiguity[(sat, codes[0])] - truth_b.ambiguity[(sat, codes[1])]
        by_group.setdefault((sat[0], slot), []).append((st_.x[col], n_true))
    for rows in by_group.values():
        x0, n0 = rows[0]
        for x, n in rows[1:]:
            assert abs((x - x0) - (n - n0)) < 0.01
            checked += 1
    assert checked >= 15


def test_noise_and_atmosphere_kinematic_boat(const):
    boat = boat_path(BASE, T0, centre_enu=(40.0, 20.0, 0.0), speed_mps=3.0)
    opts = RtkOptions(systems="GEC")
    sols, eps, _ = _run(const, {"base": BASE, "rover": boat}, ErrorModel(), 40, opts, seed=5)
    fixed = [s for s in sols if s.status == Q_FIX]
    assert len(fixed) >= 30
    err = [np.linalg.norm(s.pos - e.truth.pos) for s, e in zip(sols, eps["rover"])
           if s.status == Q_FIX]
    assert max(err) < 0.05
    # the float epochs are honestly worse or similar, not a copy of the truth
    assert np.mean(err) > 1e-4


def test_random_slips_are_flagged_and_survived(const):
    errors = ErrorModel(slip_rate=0.01)
    opts = RtkOptions(systems="GEC")
    sols, eps, solver = _run(const, {"base": BASE, "rover": ROVER}, errors, 40, opts, seed=2)
    flagged = sum(1 for se in eps["rover"] + eps["base"] for _, sig in se.epoch.iter_signals()
                  if sig.slip)
    assert flagged > 0 and solver.stats["slips"] > 0
    late = [s for s in sols[10:] if s.status == Q_FIX]
    assert len(late) >= 25
    assert all(np.linalg.norm(s.pos - ROVER) < 0.05 for s in late)


@pytest.mark.parametrize("flag", [True, False])
def test_injected_slip_resets_only_that_satellite(const, flag):
    """A 7-cycle jump on one L2 phase from epoch 12 on, with the LLI flag (loss of lock) or
    without it (then the geometry-free test must catch it)."""
    from gnss.obs import LLI_SLIP

    sim = ObservationSimulator(const, {"base": BASE, "rover": ROVER}, ErrorModel.off(), seed=1)
    nav = sim.store(T0, T0 + 20)
    eps = sim.run(T0, 20)
    solver = RtkSolver(RtkOptions(systems="GEC", tropo=False))
    solver.set_base_position(BASE)
    victim = None
    for k, (r, b) in enumerate(zip(eps["rover"], eps["base"])):
        if k == 11:
            locks = {key: inf.lock for key, inf in solver.st.info.items()}
            victim = sorted(key for key in locks if key[1] == 1 and key[0][0] == "G")[0]
        if victim is not None:
            sig = r.epoch.sats[victim[0]].signals[solver.st.info[victim].codes[0]
                                                  if victim in solver.st.info else "2W"]
            sig.cp += 7.0
            if k == 12 and flag:
                sig.lli |= LLI_SLIP
        sol = solver.update(r.epoch, b.epoch, nav)
        if k >= 12:
            assert sol.status == Q_FIX
            assert np.linalg.norm(sol.pos - ROVER) < 1e-3
    after = {key: inf.lock for key, inf in solver.st.info.items()}
    # the victim (and, for the geometry-free test, its L1 partner) restarted; nothing else did
    restarted = {key for key in after if after[key] < locks.get(key, 0)}
    assert victim in restarted
    assert restarted <= {victim, (victim[0], 0)}
    assert solver._slip_r.counts["gf" if not flag else "lli"] >= 1


def test_base_every_five_seconds_tracks_age_and_limit(const):
    opts = RtkOptions(systems="GEC")
    sols, _, _ = _run(const, {"base": BASE, "rover": ROVER}, ErrorModel(), 20, opts,
                      base_every=5)
    ages = [round(s.age_s) for s in sols]
    assert ages[:10] == [0, 1, 2, 3, 4, 0, 1, 2, 3, 4]
    assert sum(s.status == Q_FIX for s in sols[5:]) >= 12
    strict = opts.with_(max_age_s=2.5)
    sols, _, _ = _run(const, {"base": BASE, "rover": ROVER}, ErrorModel(), 10, strict,
                      base_every=5)
    assert [s.status == Q_SINGLE for s in sols] == [a > 2.5 for a in ages[:10]]


def test_moving_base_relative_vector_and_length(const):
    deck = boat_path(BASE, T0, centre_enu=(100.0, 50.0, 0.0), speed_mps=4.0)
    offset = np.array([1.2, -0.8, 0.5])

    def mast(t):
        return deck(t) + offset

    length = float(np.linalg.norm(offset))
    opts = RtkOptions(mode="moving-base", systems="GEC", baseline_length_m=length)
    sols, eps, solver = _run(const, {"base": deck, "rover": mast}, ErrorModel(), 30, opts,
                             seed=4)
    assert solver.stats["length_updates"] >= 20
    fixed = [(s, e) for s, e in zip(sols, eps["rover"]) if s.status == Q_FIX]
    assert len(fixed) >= 20
    for s, _ in fixed:
        b = s.pos - s.base_pos
        assert abs(np.linalg.norm(b) - length) < 0.005
        assert np.linalg.norm(b - offset) < 0.03
    # the base is its own SPP (metres from the truth), the vector is still centimetric
    base_err = [np.linalg.norm(s.base_pos - deck(e.truth.t_true)) for s, e in fixed]
    assert max(base_err) > 0.05



def test_filter_restarts_when_the_rover_jumps(const):
    """A rover that teleports 200 m (e.g. a log spliced from two sites) must not stay lost:
    the code DDs disagree with the prediction, the filter restarts from SPP and fixes again."""
    far = enu_to_ecef([200.0, 150.0, 0.0], BASE)
    sim = ObservationSimulator(const, {"base": BASE, "a": ROVER, "b": far}, ErrorModel(), seed=1)
    nav = sim.store(T0, T0 + 30)
    eps = sim.run(T0, 30)
    solver = RtkSolver(RtkOptions(systems="GEC"))
    solver.set_base_position(BASE)
    sols = []
    for k in range(30):
        rover = eps["a"][k] if k < 15 else eps["b"][k]
        sols.append(solver.update(rover.epoch, eps["base"][k].epoch, nav))
    assert solver.stats["restarts"] >= 1
    late = [s for s in sols[20:] if s.status == Q_FIX]
    assert len(late) >= 8
    assert all(np.linalg.norm(s.pos - far) < 0.05 for s in late)
