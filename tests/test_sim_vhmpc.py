"""The quad-boat VH-MPC in the closed-loop simulator (issue 23): from the same starts it
reaches the rendezvous before the fixed-horizon MPC and lands no later, within the touchdown
requirements, without passing the deck, on at most two candidate horizons per sample."""
import numpy as np
import pytest

from control.quadboat.controller import QuadBoatSetup, QuadBoatState
from tools.sim import get_scenario, run_landing
from tools.sim.montecarlo import run_seed
from tools.sim.vh_controller import POS_TOL, VHLandingController


def along(trace):
    """Truth relative position along the initial line of sight (m, > 0: not yet at the deck)."""
    dx, dy = trace["dx"], trace["dy"]
    r0 = np.hypot(dx[0], dy[0])
    return (dx * dx[0] + dy * dy[0]) / r0


def first_within(trace, tol=0.3):
    i = np.flatnonzero(np.hypot(trace["dx"], trace["dy"]) <= tol)
    return trace["t"][i[0]]


@pytest.fixture(scope="module")
def pairs():
    sc = get_scenario("quad-boat")
    return [{c: run_landing(sc, c, seed=run_seed(1, k)) for c in ("mpc", "vhmpc")} for k in (0, 4)]


def test_vhmpc_lands_no_later_than_the_mpc(pairs):
    for p in pairs:
        vh, mpc = p["vhmpc"], p["mpc"]
        assert vh.first_attempt and mpc.first_attempt
        assert vh.violation <= 0.05 and vh.touchdown_vz >= -0.5 and vh.touchdown_err <= 0.3
        assert vh.touchdown_t <= mpc.touchdown_t + 0.05
        # the horizontal rendezvous itself comes earlier: the landing then waits on the descent
        assert first_within(vh.trace) < first_within(mpc.trace) - 0.5


def test_vhmpc_approach_does_not_pass_the_deck(pairs):
    for p in pairs:
        a = along(p["vhmpc"].trace)
        i0 = int(np.argmax(a <= 0.0))
        assert -a[i0: i0 + 20].min() <= 0.05  # m: within the estimation noise, no planned overshoot


def test_rendezvous_box_is_kept_on_the_near_side():
    ctrl = VHLandingController(QuadBoatSetup(v_ref=2.0))
    x = ctrl.vh.xs.copy()
    x[0], x[1] = -12.0, 0.02  # behind the deck, already on its centre line
    ctrl.step(QuadBoatState(x, h=8.0, vz=0.0))
    lo, hi = ctrl.vh.mpc.terminal_bounds
    assert lo[0] == pytest.approx(-2 * POS_TOL) and hi[0] == pytest.approx(0.0)
    assert lo[1] == pytest.approx(-POS_TOL) and hi[1] == pytest.approx(POS_TOL)
    plan = ctrl.vh.mpc._prev[0]  # the accepted plan, one sample on
    assert plan[:, 0].max() <= 1e-6  # it never goes past the deck


def test_every_stage_of_a_diagonal_approach_stays_on_the_near_side():
    # approaching diagonally, 1.1 m from the deck in dx and dy at 2.3 and 2.1 m/s (seed 1 k 177
    # of quad-boat, 6.5 s in): a plan bounded at its last stage only reached the box in dx while
    # dy still closed, swinging 0.30 m past the deck in dx on the way (the LQR then took over
    # past the deck, still moving)
    ctrl = VHLandingController(QuadBoatSetup(v_ref=2.0))
    x = ctrl.vh.xs.copy()
    x[0], x[1] = 1.08, 1.12
    x[2] -= 2.3
    x[3] -= 2.1
    ctrl.step(QuadBoatState(x, h=4.0, vz=0.0))
    g_lb, _ = ctrl._g_now
    assert [g_lb[r] for r in ctrl.vh.approach_rows] == [0.0, 0.0]
    plan = ctrl.vh.mpc._prev[0]
    assert plan[:, 0].min() >= -0.05 and plan[:, 1].min() >= -0.05  # m: braking from 2.3 m/s over 1.1 m


def test_at_most_two_candidates_per_sample():
    ctrl = VHLandingController(QuadBoatSetup(v_ref=2.0))
    x = ctrl.vh.xs.copy()
    x[0], x[1] = 15.0, -8.0
    counts = []
    for _ in range(30):
        st = ctrl.step(QuadBoatState(x, h=8.0, vz=0.0))
        counts.append(st.horizontal.extra.get("trials", 0))
        x = ctrl.vh.A @ x + ctrl.vh.B @ st.horizontal.command
    assert max(counts) <= 2 and np.mean(np.array(counts[3:]) == 1) >= 0.7, counts
