"""Fixed-wing VH-MPC (control.fixedwing.vhmpc) closed loop on the nonlinear fixed-wing and
UGV models of control.fixedwing.controller: it lands inside the safety zone, both horizons shrink by
one per sample, and the LTV vertical model is refactored only from its first changed stage."""
import numpy as np
import pytest

from control.fixedwing.controller import FixedWingSetup, simulate_fixedwing_landing
from control.fixedwing.vhmpc import FixedWingVHConfig, FixedWingVHController, fixedwing_horizon_weight
from control.quadboat.vhmpc import horizon_weight
from control.results import Status
from control.vhmpc.outer import VHConfig


def deterministic_cfg():
    # budget by trial count only (no wall-clock limit: a cold numba cache compiles during the first
    # sample), so the run does not depend on the machine
    return FixedWingVHConfig(horizontal=VHConfig(N_max=100, c=fixedwing_horizon_weight(), t_max=1e9, t_first=1e9, max_trials=8),
                             vertical=VHConfig(N_max=120, c=10.0, t_max=1e9, t_first=1e9, max_trials=8))


def test_horizon_weight_is_the_largest_relative_speed():
    # c = w_v v^2 at v = v_max - v_min (15 m/s) with the plan's speed weight 1: 225 per sample
    s = FixedWingSetup()
    assert fixedwing_horizon_weight(s) == pytest.approx(horizon_weight(1.0, s.v_max - s.v_min)) == pytest.approx(225.0)
    assert FixedWingVHConfig().horizontal.c == pytest.approx(225.0)
    slow = FixedWingSetup(v_min=18.0)
    assert fixedwing_horizon_weight(slow) == pytest.approx(144.0)


@pytest.fixture(scope="module")
def landing():
    ctrl = FixedWingVHController(FixedWingSetup(), deterministic_cfg())
    steps = []
    step = ctrl.step

    def logged(*a, **k):
        steps.append(step(*a, **k))
        return steps[-1]

    ctrl.step = logged
    uav = np.array([-80.0, 3.0, 10.0, 20.0, 0, 0, 0, 0])  # 80 m behind, 3 m beside, 10 m up, same speed
    ugv = np.array([0.0, 0.0, 20.0, 0, 0])
    return ctrl, simulate_fixedwing_landing(ctrl, uav, ugv, 60.0), steps


def test_lands_on_the_platform(landing):
    ctrl, log, steps = landing
    assert log.touchdown_time is not None, [s.status.value for s in steps[-3:]]
    zone = ctrl.setup.zone
    assert abs(log.dx[-1]) <= zone.dl and abs(log.dy[-1]) <= zone.dl  # inside the landing square
    assert -0.8 <= log.touchdown_w <= 0.0  # m/s: not above the touchdown flight-path angle (-2 deg at 20 m/s)
    assert log.touchdown_time < 25.0
    # the safety zone: never below its floor (small tolerance for the nonlinear plant vs the plan)
    floor = np.maximum(zone.h_min(log.dx, log.dy), 0.0)
    assert np.all(log.uav[:, 2] >= floor - 0.15)
    assert ctrl.replays == 0


def test_horizons_shrink_by_one_per_sample(landing):
    ctrl, log, steps = landing
    Nh = np.array([s.horizontal.extra["N"] for s in steps if s.status is not Status.MOTOR_CUTOFF])
    Nv = np.array([s.vertical.extra["N"] for s in steps if s.status is not Status.MOTOR_CUTOFF])
    n_min = ctrl.hz.cfg.N_min
    for N in (Nh, Nv):
        k = int(np.argmax(N <= n_min))  # first sample at the minimum horizon
        assert k > 10 and np.mean(np.diff(N[: k + 1]) == -1) >= 0.9, N
    # the vertical horizon is not shorter than the horizontal one (it must wait for the alignment)
    assert np.all(Nv >= np.minimum(Nh, Nv[0]))


def test_vertical_model_refactored_from_the_first_changed_stage():
    ctrl = FixedWingVHController(FixedWingSetup(), deterministic_cfg())
    s = ctrl.vt.solver
    s.set_horizon(40)
    s.factorize()
    v = np.full(ctrl.vt.cfg.N_max, 20.0)
    assert ctrl._relinearize(v) == ctrl.vt.cfg.N_max  # unchanged speeds: no new model
    assert s.factorize() == 0
    v[30:] = 21.0  # the plan's speed changes from stage 30 on
    assert ctrl._relinearize(v) == 30
    # the model of stage 30 (its coupling into stage 31) enters stage 30's pivot first:
    # stages 30..39 and the terminal one are redone, 0..29 are kept
    assert s.factorize() == 40 - 30 + 1
    v[30:] = 21.01  # below the linearization grid: same model
    assert ctrl._relinearize(v) == ctrl.vt.cfg.N_max and s.factorize() == 0
    # the new speed is in the model: h' = v gamma over one sample
    A = ctrl.vt._A
    assert A[30, 0, 1] > A[29, 0, 1] * 21.0 / 20.0 * (1 - 1e-12)


def test_an_unfinished_vertical_search_flies_its_plan():
    """A vertical search that ran out of budget while its horizon grew brings the plan of its
    longest horizon (short of the terminal set only): that plan's first input is flown, not the
    next input of a replayed one."""
    from control.vhmpc.outer import SEARCH_UNFINISHED, VHResult

    ctrl = FixedWingVHController(FixedWingSetup(), deterministic_cfg())
    x_h = np.array([-60.0, 2.0, 20.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0])
    assert ctrl.step(x_h, 10.0, 0.0).ok
    real = ctrl.vt.step
    seen = {}

    def unfinished(*a, **k):
        r = real(*a, **k)
        seen["r"] = r
        return VHResult(SEARCH_UNFINISHED, r.N, r.u0, r.X, r.U, np.inf, r.trials, r.seconds)

    ctrl.vt.step = unfinished
    step = ctrl.step(x_h, 9.9, 0.0)
    r = seen["r"]
    assert step.ok and not step.vertical.extra.get("replayed", False)
    vc = ctrl.vcfg
    assert step.command[1] == pytest.approx(float(np.clip(r.u0[0], vc.u_min, vc.u_max)))
    assert r.U.shape[0] > 1 and r.U[1, 0] != pytest.approx(r.U[0, 0], abs=1e-9)


def test_a_floor_out_of_reach_is_infeasible_not_a_replay():
    """Below the plateau's floor after a dive (JSBSim, seed 3 k 5: h 4.10 m under the 4.15 m floor
    of stage 1, gamma -2.75 deg), no horizon is feasible. The two-candidate search only shows
    'unfinished'; it used to replay the old plan's next input (-6.6 deg, 0.34 m into the danger
    zone). It must report INFEASIBLE, on which the supervisor climbs on the horizontal plan."""
    from tools.sim.fixedwing.controllers import make_fw_controller

    ctrl, _ = make_fw_controller("vhmpc", 0.4)  # the simulator's real-time budget: two candidates
    x_h = np.array([-6.0, 0.0, 25.0, 0.0, 0.0, 0.0, 27.0, 0.0, 0.0])  # 6 m behind: the plateau
    first = ctrl.step(x_h, 6.0, np.radians(-3.0))
    assert first.ok and ctrl.vt._prev is not None  # a plan to replay
    A, B = ctrl._v_model
    plateau = ctrl.vcfg.zone.hs + ctrl._nu_h[1]
    climb = ctrl.floor_out_of_reach
    g = np.radians(-2.75)
    assert climb(4.10, g, np.full(A.shape[0], plateau)) == 1
    assert climb(plateau + 0.3, g, np.full(A.shape[0], plateau)) == 0
    # the steepest climb reaches the floor from just above it: not out of reach
    assert climb(plateau + 0.05, np.radians(-1.0), np.full(A.shape[0], plateau)) == 0
    step = ctrl.step(x_h, 4.10, g)
    assert step.status is Status.INFEASIBLE and step.command is None
    assert step.horizontal.ok and "out of reach at stage 1" in step.vertical.message
    assert not step.vertical.extra.get("replayed", False)


def test_height_weight_is_zero_outside_the_descent_area():
    # 40 m behind, closing at 10 m/s, 10 m up: the height weight on the stages is b1 (4.11) of the
    # horizontal plan, as in the fixed-horizon MPC, so the vertical plan does not dive at its
    # -10 deg limit from the first sample (q_h at every stage did: on JSBSim the Rascal turned the
    # dive into speed and passed the car further than under the MPC); the braking rows of
    # level_while_braking off, as they hold the dive too (test_no_descent_planned_while_braking)
    x = np.array([-40.0, 0.5, 25.0, 0, 0, 0, 15.0, 0, 0])
    first = {}
    for b1 in (True, False):
        cfg = deterministic_cfg()
        cfg.b1_height_weight = b1
        cfg.level_while_braking = False
        ctrl = FixedWingVHController(FixedWingSetup(), cfg)
        st = ctrl.step(x, 10.0, 0.0)
        assert st.status is Status.SOLVED
        first[b1] = np.rad2deg(st.command[1])
        if b1:
            q = ctrl.vt.Q[:, 0, 0]
            X = st.horizontal.x_pred
            outside = np.flatnonzero(ctrl.setup.zone.b1(X[:, 0], X[:, 1]) == 0)
            assert outside.size and np.all(q[outside[outside < q.size]] == 0.0)
            assert np.any(q > 0)
    assert first[False] == pytest.approx(-10.0, abs=0.01)  # the old dive
    assert first[True] > -8.0


def test_no_descent_planned_while_braking():
    # 4.7 m behind closing at 15 m/s: the horizontal plan brakes at -3 m/s^2 for its first stages.
    # The vertical plan holds the flight path at >= 0 over them (a fixed-wing at full deceleration
    # has no energy for a dive: on JSBSim the Rascal turned it into speed), and descends after;
    # without the rows it descends through the braking. Stage 1 is left out: the plan passes over
    # the car there (b1 = 1), and the soft row gives way to that stage's height weight.
    x = np.array([-4.7, -1.1, 25.0, 0, 0, 0, 10.0, 0, 0])
    lowest = {}
    for on in (True, False):
        cfg = deterministic_cfg()
        cfg.level_while_braking = on
        ctrl = FixedWingVHController(FixedWingSetup(), cfg)
        st = ctrl.step(x, 20.0, 0.0)
        assert st.status is Status.SOLVED
        braking = np.flatnonzero(st.horizontal.u_pred[:, 0] <= -0.95 * ctrl.setup.accel_limit)
        assert braking.size >= 4 and braking[0] == 0
        gamma = st.vertical.x_pred[:, 1]
        stages = braking[1:] + 1  # the stage after each braking input
        lowest[on] = float(np.rad2deg(gamma[stages].min()))
        if on:
            after = np.arange(stages[-1] + 1, gamma.size)
            assert np.rad2deg(gamma[after].min()) < -2.0  # the descent comes after the braking
    assert lowest[True] >= -0.01
    assert lowest[False] < -2.0
