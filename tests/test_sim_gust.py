"""Closed loop through a wind gust stronger than the drone's attitude authority (quad-boat-waves-gust):
the supervisor's unexplained-acceleration pause keeps the first attempt (control.quadboat.supervisor)."""
import numpy as np

from tools.sim import get_scenario, run_landing
from tools.sim.engine import VIOLATION_TOL_M


def test_gust_low_over_the_deck_pauses_and_climbs_instead_of_aborting():
    # seed 140: a 3 m/s^2 gust (the drone's 0.25 rad authority is 2.45 m/s^2) sets in at 1.7 m and
    # pushes the drone 1.1 m out. Descending on the wind-free plan, the vertical QP turned infeasible
    # 0.8 s later and the estimate entered the planning zone by 0.17 m at 1.39 m: an abort, landed on
    # the retry 10 s later. The pause on the plan's prediction error holds and climbs instead.
    r = run_landing(get_scenario("quad-boat-waves-gust"), "mpc", seed=140)
    assert r.first_attempt and r.aborts == 0 and r.climbs == 0
    assert r.violation <= VIOLATION_TOL_M and r.touchdown_vz >= -0.5 and r.touchdown_err <= 0.3
    tr = r.trace
    paused = tr["mode"] == "pause"
    assert paused.any() and r.pauses == 1
    assert (tr["rel_sigma"][paused] <= 0.1).all()  # not a GNSS pause: the fix is there throughout
    # held, then climbed while pushed out: the ~0.7 m/s sink of the descent dies out with the
    # velocity loop's tau_w = 0.4 s (~0.2 m); descending on, it had lost 0.5 m by the infeasibility
    i0 = int(np.flatnonzero(paused)[0])
    i1 = i0 + int(np.flatnonzero(~paused[i0:])[0])
    assert tr["h_rel"][i0:i1].min() >= tr["h_rel"][i0] - 0.25
    assert tr["h_rel"][i1 - 1] > tr["h_rel"][i0] + 1.0
    assert np.hypot(tr["dx"], tr["dy"])[i0:i1].max() > 1.0  # it was pushed out over the slope


def test_no_unexplained_acceleration_pause_without_a_gust():
    r = run_landing(get_scenario("quad-boat"), "mpc", seed=140)
    assert r.first_attempt and r.pauses == 0


def test_gust_along_the_approach_climbs_with_the_vertical_plan_while_paused():
    # seed 218: the gust sets in as the drone enters the descent area at 2.3 m/s relative and pushes
    # it across the deck towards the far edge. The horizontal plan predicts the overshoot and the
    # vertical MPC climbs for it; a pause holding its height alone entered the zone there (abort).
    r = run_landing(get_scenario("quad-boat-waves-gust"), "mpc", seed=218, record=False)
    assert r.first_attempt and r.pauses >= 1 and r.violation <= VIOLATION_TOL_M
