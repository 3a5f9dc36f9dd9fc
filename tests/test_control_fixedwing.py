"""Fixed-wing drone on a ground vehicle (thesis 4.3/4.4): closed loop on the
nonlinear models with the LTV vertical MPC, MPC1 vs MPC2 (Fig 4.7)."""
import numpy as np
import pytest

from control.fixedwing.controller import (FixedWingLandingController, FixedWingSetup,
                                          simulate_fixedwing_landing)

GAMMA_TD = np.deg2rad(-2.0)


def fly(b1, dx0, w_max=(0.05, 0.005)):
    ctrl = FixedWingLandingController(FixedWingSetup(N=50, b1_scaling=b1, w_max=w_max))
    uav = np.array([dx0, 3.0, 10.0, 20.0, 0, 0, 0, 0])
    ugv = np.array([0.0, 0.0, 20.0, 0, 0])
    return ctrl, simulate_fixedwing_landing(ctrl, uav, ugv, 60.0)


@pytest.fixture(scope="module")
def runs():
    return {b1: fly(b1, -80.0) for b1 in (True, False)}


def test_both_controllers_land_safely(runs):
    for ctrl, log in runs.values():
        assert log.touchdown_time is not None, log.status[-3:]
        zone = ctrl.vertical.cfg.zone
        assert zone.violation(log.dx, log.dy, log.uav[:, 2]).max() <= 0.01
        # touchdown vertical speed respects w_td = v0 gamma_td (3.11, linearised in 4.2.4)
        assert log.touchdown_w >= 20.0 * GAMMA_TD - 0.05
        i = len(log.t) - 1
        assert np.hypot(log.dx[i], log.dy[i]) < zone.dl


def test_mpc1_descends_early_mpc2_only_when_landing_is_reachable(runs):
    _, mpc2 = runs[True]
    _, mpc1 = runs[False]
    i = int(round(4.0 / 0.4))  # 4 s in, still ~60 m behind
    assert mpc1.dx[i] < -50 and mpc2.dx[i] < -50
    assert mpc1.uav[i, 2] < 4.5  # MPC1: down to the safety altitude hs = 4 m
    assert mpc2.uav[i, 2] > 8.5  # MPC2: still high
    assert abs(mpc1.touchdown_time - mpc2.touchdown_time) <= 2.0


def test_without_tightening_mpc1_riding_the_bound_becomes_infeasible():
    # MPC1 rides the hard safety bound at full pull-up; with no back-off the
    # model mismatch makes the next problem infeasible, which is reported (no command)
    ctrl, log = fly(False, -80.0, w_max=None)
    assert log.touchdown_time is None
    assert log.status[-1] in ("infeasible", "bound_violation")


def test_motor_is_cut_at_the_roof_only_while_settling_not_while_ballooning():
    from control.fixedwing.controller import motor_cut
    from control.results import Status
    from control.fixedwing.vhmpc import FixedWingVHController
    x_h = np.array([0.0, 0.05, 20.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0])
    for ctrl in (FixedWingLandingController(FixedWingSetup()), FixedWingVHController()):
        assert ctrl.step(x_h, 0.04, np.deg2rad(-1.5)).status is Status.MOTOR_CUTOFF
        # nose still up: fly it onto the roof (the step solves, or fails and the supervisor
        # replays its last plan; either way the motor keeps running)
        assert ctrl.step(x_h, 0.04, np.deg2rad(1.0)).status is not Status.MOTOR_CUTOFF
    assert motor_cut(0.05, 0.0, 0.05) and not motor_cut(0.06, -0.1, 0.05) and not motor_cut(0.0, 0.01, 0.05)


def test_touchdown_line_is_the_sink_rate_limit_at_the_planned_speed_plus_the_margin():
    from control.fixedwing.controller import touchdown_line
    s = FixedWingSetup()
    w_td = s.v_ref * GAMMA_TD  # (3.11): -0.698 m/s at v0 = 20 m/s
    v = np.array([20.0, 21.0, 25.0])
    line = touchdown_line(s, GAMMA_TD, v) - s.touchdown_margin
    np.testing.assert_allclose(v * line, w_td)  # w = v gamma on the line, whatever the speed
    assert line[0] == pytest.approx(GAMMA_TD) and line[1] > GAMMA_TD
    # the vertical MPC takes it as its per-stage touchdown right-hand side
    ctrl = FixedWingLandingController(s)
    N = ctrl.vertical.N
    _, _, td = ctrl.vertical.bounds(np.zeros(N + 1), np.zeros(N + 1), td_offset=np.full(N + 1, -0.01))
    np.testing.assert_allclose(td, -0.01)
    _, _, td0 = ctrl.vertical.bounds(np.zeros(N + 1), np.zeros(N + 1))
    np.testing.assert_allclose(td0, GAMMA_TD)
