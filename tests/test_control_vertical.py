"""Vertical MPC: safety bound forms, plans never enter the danger zone,
touchdown constraint, b1-scaled altitude penalty, heave reference, motor
cut-off, infeasibility reporting, fixed-wing LTV variant, attitude correction."""
import numpy as np
import pytest

from control.fixedwing.model import fixedwing_vertical_ltv
from control.mpc.linear_model import c2d_zoh
from control.mpc.safety import SafetyZone
from control.mpc.vertical import VerticalConfig, VerticalMPC, fixedwing_vertical_config
from control.qp.osqp_solver import SolverSettings
from control.quadboat.attitude import G, correct_attitude
from control.quadboat.model import quad_vertical_continuous
from control.results import Status

TIGHT = SolverSettings(eps_abs=1e-8, eps_rel=1e-8, max_iter=200000, time_limit=0, first_time_limit=0,
                       polishing=True, check_dualgap=True)  # reference solves: every stopping test on
QV = c2d_zoh(quad_vertical_continuous(), 0.1)


def make(N=50, **kw):
    return VerticalMPC(VerticalConfig(N=N, settings=TIGHT, **kw), QV.A, QV.B)


def test_safety_bound_values():
    sq = SafetyZone()
    ci = SafetyZone(shape="circle")
    # thesis values ds = 2, hs = 4, dl = 0.5
    assert sq.h_min(2.0, 0.0) == pytest.approx(4.0)
    assert sq.h_min(5.0, -1.0) == pytest.approx(4.0)
    assert sq.h_min(1.25, 0.3) == pytest.approx(4.0 * 0.75 / 1.5)
    assert sq.h_min(0.3, -1.25) == pytest.approx(2.0)  # square: max over the four half-planes
    assert sq.h_min(0.5, 0.5) == pytest.approx(0.0)
    assert ci.h_min(0.5, 0.5) == pytest.approx(4.0 * (np.sqrt(0.5) - 0.5) / 1.5)
    assert ci.h_min(3.0, 4.0) == pytest.approx(4.0)
    assert sq.b1(1.9, -1.9) == 1.0 and sq.b1(2.1, 0.0) == 0.0
    assert ci.b1(1.5, 1.5) == 0.0  # outside the circle, inside the square
    with pytest.raises(ValueError, match="shape"):
        SafetyZone(shape="hexagon")


@pytest.mark.parametrize("shape", ["square", "circle"])
def test_plan_never_enters_danger_zone_and_respects_touchdown(shape):
    N = 60
    v = make(N, zone=SafetyZone(shape=shape))
    cfg = v.cfg
    # horizontal plan: approaching from 6 m behind and 1 m to the side, converging
    t = np.arange(N + 1) * 0.1
    dx, dy = -6.0 * np.exp(-t / 1.2), 1.0 * np.exp(-t / 0.8)
    for x0 in ([8.0, 0.0], [4.5, -1.5], [5.0, -2.0]):
        r = v.solve(x0, dx, dy)
        assert r.status is Status.SOLVED
        h, vz = r.x_pred[:, 0], r.x_pred[:, 1]
        viol = cfg.zone.violation(dx[1:], dy[1:], h[1:])
        assert viol.max() <= 1e-6
        assert np.all(vz[1:] - cfg.k1 * h[1:] >= cfg.td_rate - 1e-6)
        assert np.all(vz[1:] >= cfg.rate_min - 1e-6) and np.all(vz[1:] <= cfg.rate_max + 1e-6)
        assert np.all(np.abs(r.u_pred) <= 2.5 + 1e-12)
        assert r.max_slack < 1e-6


def test_touchdown_constraint_limits_speed_near_the_deck():
    v = make(40, q_h=5.0, q_rate=0.5, r=0.5)
    # inside the landing area the whole horizon, with weights that want a fast descent
    r = v.solve([2.0, -1.5], np.zeros(41), np.zeros(41))
    assert r.ok
    h, vz = r.x_pred[:, 0], r.x_pred[:, 1]
    # the bound -0.5 + k1 h is active somewhere on the way down
    gap = vz[1:] - (-0.5 + v.cfg.k1 * h[1:])
    assert gap.min() == pytest.approx(0.0, abs=1e-5) and r.max_slack < 1e-6
    low = h[1:] < 0.2
    assert np.all(vz[1:][low] >= -0.5 + v.cfg.k1 * 0.2 - 1e-6)


def test_b1_scaling_holds_altitude_until_landing_is_reachable():
    N = 50
    far = np.full(N + 1, -30.0)  # the horizontal plan never reaches the landing area
    mpc2, mpc1 = make(N, b1_scaling=True), make(N, b1_scaling=False)
    r2, r1 = mpc2.solve([10.0, 0.0], far, np.zeros(N + 1)), mpc1.solve([10.0, 0.0], far, np.zeros(N + 1))
    assert r2.ok and r1.ok
    assert np.all(r2.extra["b1"] == 0)
    assert np.abs(r2.x_pred[:, 0] - 10.0).max() < 1e-4  # MPC2 keeps its altitude
    assert r1.x_pred[-1, 0] < 6.0  # MPC1 descends towards the safety altitude
    assert r1.x_pred[:, 0].min() >= 4.0 - 1e-6
    # landing reachable at the end of the horizon: MPC2 starts to descend
    reach = np.concatenate([np.linspace(-30, 0, 30), np.zeros(N - 29)])
    r = mpc2.solve([10.0, 0.0], reach, np.zeros(N + 1))
    assert r.x_pred[-1, 0] < 9.0


def test_heave_reference_and_relative_touchdown_constraint():
    N = 50
    v = make(N)
    t = np.arange(N + 1) * 0.1
    heave, rate = 0.8 * np.sin(2 * np.pi * t / 10), 0.8 * 2 * np.pi / 10 * np.cos(2 * np.pi * t / 10)
    r = v.solve([1.5, 0.0], np.zeros(N + 1), np.zeros(N + 1), heave, rate)
    assert r.ok
    h, vz = r.x_pred[:, 0], r.x_pred[:, 1]
    assert np.all(h[1:] >= heave[1:] - 1e-6)  # never below the deck
    rel_h, rel_v = h - heave, vz - rate
    assert np.all(rel_v[1:] >= -0.5 + v.cfg.k1 * rel_h[1:] - 1e-6)
    assert abs(rel_h[-1]) < abs(rel_h[0])  # heading for the moving deck
    # without the heave prediction the plan ignores the deck motion
    r0 = v.solve([1.5, 0.0], np.zeros(N + 1), np.zeros(N + 1))
    assert not np.allclose(r0.x_pred[:, 0], h, atol=1e-2)


def test_motor_cutoff_at_5cm_above_the_deck():
    v = make(20)
    z = np.zeros(21)
    assert v.solve([0.05, -0.2], z, z).status is Status.MOTOR_CUTOFF
    assert v.solve([0.36, -0.2], z, z, heave=np.full(21, 0.32)).status is Status.MOTOR_CUTOFF
    assert v.solve([0.06, -0.2], z, z).status is Status.SOLVED


def test_unreachable_safety_bound_is_reported_not_commanded():
    v = make(30)
    r = v.solve([1.0, -2.5], np.full(31, -10.0), np.zeros(31))
    assert r.status is Status.INFEASIBLE and r.command is None
    assert "safety" in r.message


def test_bad_inputs_are_clear_errors():
    v = make(10)
    with pytest.raises(ValueError, match="dx_pred"):
        v.solve([3.0, 0.0], np.zeros(5), np.zeros(11))
    with pytest.raises(ValueError, match="initial state"):
        v.solve([np.nan, 0.0], np.zeros(11), np.zeros(11))


def test_fixedwing_ltv_vertical_with_flight_path_touchdown():
    N, dt = 40, 0.4
    cfg = fixedwing_vertical_config(N, settings=TIGHT)
    v = VerticalMPC(cfg, ltv=True)
    v_star = np.linspace(22.0, 18.0, N)
    A, B = fixedwing_vertical_ltv(v_star, dt)
    t = np.arange(N + 1) * dt
    dx = -40.0 * np.exp(-t / 3.0)
    r = v.solve([12.0, 0.0], dx, np.zeros(N + 1), A_seq=A, B_seq=B)
    assert r.status is Status.SOLVED and r.max_slack < 1e-6
    h, gam = r.x_pred[:, 0], r.x_pred[:, 1]
    assert np.all(gam[1:] >= cfg.k1 * h[1:] + cfg.td_rate - 1e-6)
    assert np.all(gam[1:] >= np.deg2rad(-10) - 1e-6)
    assert cfg.zone.violation(dx[1:], 0 * dx[1:], h[1:]).max() <= 1e-6
    assert h[-1] < 2.0  # lands within the horizon
    # the k of 4.2.4: gamma bound rises from gamma_min at h_f = 5 m to gamma_td at h = 0
    assert cfg.k1 * 5.0 + cfg.td_rate == pytest.approx(np.deg2rad(-10))
    # a different speed profile changes the plan (the LTV model is used)
    A2, B2 = fixedwing_vertical_ltv(np.full(N, 30.0), dt)
    r2 = v.solve([12.0, 0.0], dx, np.zeros(N + 1), A_seq=A2, B_seq=B2)
    assert r2.ok and not np.allclose(r2.u_pred, r.u_pred, atol=1e-4)


@pytest.mark.parametrize("vz_dot", [-2.5, -1.0, 0.0, 1.5, 2.5])
def test_attitude_correction_restores_planned_horizontal_acceleration(vz_dot):
    phi, theta = 0.15, -0.2
    ph2, th2, sat = correct_attitude(phi, theta, vz_dot)
    # accelerations of 3.19d-e (psi = 0) with the corrected angles and the vertical acceleration ...
    ax = (G + vz_dot) * np.tan(th2)
    ay = -(G + vz_dot) * np.tan(ph2) / np.cos(th2)
    # ... equal the ones the horizontal MPC planned with v_z' = 0
    assert ax == pytest.approx(G * np.tan(theta), rel=1e-12)
    assert ay == pytest.approx(-G * np.tan(phi) / np.cos(theta), rel=1e-12)
    assert not sat
    if vz_dot == 0.0:
        assert (ph2, th2) == pytest.approx((phi, theta))
    _, th3, sat3 = correct_attitude(0.0, 0.25, -2.5, limit=0.25)
    assert sat3 and th3 == 0.25


def test_descent_command_right_after_a_climb_gives_a_limited_attitude():
    """Climbing at 1.5 m/s, then commanded -2.5 m/s: the first-order speed model asks for
    -10 m/s^2, more than gravity can give; the correction assumes -0.9 g and saturates."""
    from control.quadboat.controller import QuadBoatSetup, QuadBoatState, compose_command
    s = QuadBoatSetup()
    st = QuadBoatState(np.zeros(10), h=3.0, vz=1.5, psi=0.0)
    assert (s.quad.k_w * -2.5 - 1.5) / s.quad.tau_w < -G  # the case that used to raise
    cmd = compose_command(s, st, np.array([0.1, -0.2, 2.0, 0.0]), -2.5)
    assert cmd.vz == -2.5 and cmd.attitude_saturated
    assert abs(cmd.theta) == pytest.approx(s.attitude_limit) and abs(cmd.phi) <= s.attitude_limit
