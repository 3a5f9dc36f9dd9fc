"""Horizontal MPC: steady-state target, constraint satisfaction of the plans,
LQR hand-over inside the terminal set, offset-free disturbance rejection,
constraint tightening, fixed-wing/UGV variant."""
import itertools

import numpy as np
import pytest

from control.fixedwing.model import fw_ugv_horizontal_continuous, fw_ugv_horizontal_reduced
from control.mpc.horizontal import HorizontalConfig, HorizontalMPC
from control.mpc.linear_model import c2d_zoh, rk4_step
from control.mpc.tightening import tightening_margins
from control.qp.osqp_solver import SolverSettings
from control.quadboat.controller import QuadBoatLandingController, QuadBoatSetup
from control.quadboat.model import boat_nonlinear, quad_nonlinear
from control.quadboat.sim import measure
from control.results import Status

TIGHT = SolverSettings(eps_abs=1e-9, eps_rel=1e-9, max_iter=200000, time_limit=0, first_time_limit=0,
                       polishing=True, check_dualgap=True)  # reference solves: every stopping test on


@pytest.fixture(scope="module")
def ctrl():
    return QuadBoatLandingController(QuadBoatSetup(N=40, v_ref=2.0, psi0=0.3, settings=TIGHT))


def test_target_is_a_steady_state_with_the_disturbance(ctrl):
    h = ctrl.horizontal
    d = np.random.default_rng(3).normal(size=h.Bd.shape[1]) * 0.05
    xs, us = h.target(ctrl.r, d)
    A, B = h.model.A, h.model.B
    np.testing.assert_allclose(A @ xs + B @ us + h.Bd @ d, xs, atol=1e-10)
    np.testing.assert_allclose(h.cfg.H @ (xs + h.Cd @ d), ctrl.r, atol=1e-10)


def test_plans_satisfy_all_constraints(ctrl):
    h = ctrl.horizontal
    cfg = h.cfg
    rng = np.random.default_rng(7)
    for i in range(10):
        span = 10.0 if i < 5 else 40.0
        x0 = np.array([rng.uniform(-span, span), rng.uniform(-span, span) / 2, rng.uniform(-3, 3),
                       rng.uniform(-3, 3), rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), 0, 0, rng.uniform(0, 4),
                       rng.uniform(-1, 1)])
        r = h.solve(x0, ctrl.r)
        assert r.status is Status.SOLVED
        # with the default (speed-friendly) penalty weight the soft attitude
        # limits can be exceeded by at most a few mrad; see the exactness test
        assert r.max_slack < 0.02
        tol = 1e-5 + r.max_slack
        assert np.all(r.u_pred >= cfg.u_lb - 1e-9) and np.all(r.u_pred <= cfg.u_ub + 1e-9)
        GX = r.x_pred[1:] @ cfg.G.T
        assert np.all(GX >= cfg.g_lb - tol) and np.all(GX <= cfg.g_ub + tol)
        # the plan is the model rollout of its inputs
        x = x0
        for k in range(h.N):
            x = h.model.A @ x + h.model.B @ r.u_pred[k]
        np.testing.assert_allclose(x, r.x_pred[-1], atol=1e-9)


def test_exact_penalty_reproduces_the_hard_constrained_plan(ctrl):
    cfg = ctrl.horizontal.cfg
    model = ctrl.horizontal.model
    hard = HorizontalMPC(model, HorizontalConfig(**{**cfg.__dict__, "soft": np.zeros(5, bool)}))
    soft = HorizontalMPC(model, HorizontalConfig(**{**cfg.__dict__, "slack_l1": 1e7, "slack_l2": 0.0}))
    x0 = np.array([-12.0, 4.0, 1.0, -1.0, 0.1, -0.1, 0, 0, 1.0, 0.3])
    rh, rs = hard.solve(x0, ctrl.r), soft.solve(x0, ctrl.r)
    assert rh.status is Status.SOLVED and rs.status is Status.SOLVED
    assert rs.max_slack < 1e-6
    np.testing.assert_allclose(rs.u_pred, rh.u_pred, atol=1e-5)
    # and the soft problem stays solvable where the hard one is not (attitude already past its limit)
    x_bad = x0.copy()
    x_bad[4], x_bad[6] = 0.24, 3.0  # rolling fast towards the limit
    assert hard.solve(x_bad, ctrl.r).status is Status.INFEASIBLE
    r = soft.solve(x_bad, ctrl.r)
    assert r.ok and r.max_slack > 1e-3


def test_lqr_handover_gives_the_mpc_first_input_inside_terminal_set(ctrl):
    h = ctrl.horizontal
    xs, us = h.target(ctrl.r)
    c = h.terminal_level(xs, us)
    assert 0 < c < np.inf
    rng = np.random.default_rng(11)
    n_in = 0
    for _ in range(6):
        e = rng.normal(size=10)
        e *= np.sqrt(0.8 * c / (e @ h.lqr.P @ e))  # inside the ellipsoid
        x0 = xs + e
        assert h.in_terminal_set(x0, ctrl.r)
        mpc = h.solve(x0, ctrl.r)
        lqr = h.lqr_command(x0, ctrl.r)
        assert mpc.status is Status.SOLVED and lqr.status is Status.LQR
        np.testing.assert_allclose(mpc.command, lqr.command, atol=1e-6)
        n_in += 1
    far = xs.copy()
    far[0] += 30.0
    assert not h.in_terminal_set(far, ctrl.r)
    mpc, lqr = h.solve(far, ctrl.r), h.lqr_command(far, ctrl.r)
    assert not np.allclose(mpc.command, us - h.lqr.K @ (far - xs), atol=1e-3)


def test_terminal_set_is_invariant_and_admissible_under_lqr(ctrl):
    h = ctrl.horizontal
    cfg = h.cfg
    xs, us = h.target(ctrl.r)
    c = h.terminal_level(xs, us)
    Acl = h.model.A - h.model.B @ h.lqr.K
    rng = np.random.default_rng(5)
    for _ in range(20):
        e = rng.normal(size=10)
        e *= np.sqrt(c / (e @ h.lqr.P @ e))  # on the boundary
        for _ in range(100):
            u = us - h.lqr.K @ e
            assert np.all(u >= cfg.u_lb - 1e-9) and np.all(u <= cfg.u_ub + 1e-9)
            gx = cfg.G @ (xs + e)
            assert np.all(gx >= cfg.g_lb - 1e-9) and np.all(gx <= cfg.g_ub + 1e-9)
            e_next = Acl @ e
            assert e_next @ h.lqr.P @ e_next <= e @ h.lqr.P @ e + 1e-9
            e = e_next


def test_observer_design_properties(ctrl):
    obs = ctrl.observer
    A, C = obs.A, obs.C
    nx = A.shape[0]
    Z = np.vstack([obs.Bd, obs.Cd])
    np.testing.assert_allclose(Z.T @ Z, np.eye(Z.shape[1]), atol=1e-10)
    M = np.block([[A - np.eye(nx), obs.Bd], [C, obs.Cd]])
    assert np.linalg.matrix_rank(M) == nx + obs.Bd.shape[1]
    assert max(abs(np.linalg.eigvals(obs.error_dynamics))) < 1.0


def _hover_tracking(offset_free: bool, wind):
    """Horizontal MPC only (altitude held), nonlinear drone + boat, constant wind."""
    s = QuadBoatSetup(N=30, v_ref=1.5, offset_free=offset_free)
    c = QuadBoatLandingController(s)
    drone = np.zeros(12)
    drone[0], drone[1], drone[2], drone[3] = -6.0, 3.0, 20.0, 1.5
    boat = np.array([0.0, 0.0, 1.5, 0.0])
    dt = s.dt
    for i in range(400):
        m = measure(c, drone, boat)
        x_h = m.x_h
        d = None
        if c.observer is not None:
            if i == 0:
                c.observer.reset(x_h)
            x_h, d = c.observer.correct(x_h)
        r = c.horizontal.solve(x_h, c.r, d)
        assert r.ok, r.message
        u = r.command
        if c.observer is not None:
            c.observer.predict(u)
        drone = rk4_step(lambda x, uu, t: quad_nonlinear(x, uu, t, s.quad, lambda t: wind), drone,
                         np.array([u[0], u[1], 0.0, 0.0]), dt)
        boat = rk4_step(lambda x, uu, t: boat_nonlinear(x, uu, t, s.boat), boat, np.array([u[2], u[3]]), dt)
    return drone[0] - boat[0], drone[1] - boat[1], boat[2]


def test_constant_wind_leaves_no_offset_with_disturbance_observer():
    wind = np.array([0.3, -0.25, 0.0])  # m/s^2 on the drone (thesis Fig 4.3)
    dx, dy, v = _hover_tracking(True, wind)
    assert abs(dx) < 0.02 and abs(dy) < 0.02
    assert v == pytest.approx(1.5, abs=0.02)
    dx0, dy0, _ = _hover_tracking(False, wind)
    assert np.hypot(dx0, dy0) > 0.1  # the plain MPC keeps a steady offset


def test_tightening_margins_equal_brute_force_support():
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.005], [0.1]])
    K = -np.array([[3.0, 2.5]])
    G = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, -1.0]])
    w = np.array([0.02, 0.05])
    N = 4
    nu_x, nu_u = tightening_margins(A, B, K, G, w, N)
    Acl = A + B @ K
    verts = np.array(list(itertools.product([-1, 1], repeat=2))) * w
    for i in range(N + 1):
        best = np.zeros(G.shape[0])
        best_u = 0.0
        # W_i = sum_{j<i} Acl^(i-1-j) W: enumerate all vertex combinations
        for combo in itertools.product(range(4), repeat=i):
            e = sum((np.linalg.matrix_power(Acl, i - 1 - j) @ verts[v] for j, v in enumerate(combo)), np.zeros(2))
            best = np.maximum(best, G @ e)
            best_u = max(best_u, abs((K @ e)[0]))
        np.testing.assert_allclose(nu_x[i], best, atol=1e-12)
        if i < N:
            assert nu_u[i][0] == pytest.approx(best_u, abs=1e-12)
    assert np.all(np.diff(nu_x, axis=0) >= -1e-15) and np.all(nu_x[0] == 0)
    # the constant-gain fast path equals the general time-varying recursion
    nx2, nu2 = tightening_margins(A, B, [K, K], G, w, N)
    np.testing.assert_allclose(nx2, nu_x, atol=1e-15)
    np.testing.assert_allclose(nu2, nu_u, atol=1e-15)


def test_tightened_mpc_plans_inside_tightened_limits():
    s = QuadBoatSetup(N=20, settings=TIGHT)
    base = QuadBoatLandingController(s).horizontal
    cfg = base.cfg
    w = np.full(10, 1e-3)
    tight = HorizontalMPC(base.model, HorizontalConfig(**{**cfg.__dict__, "w_max": w}))
    x0 = np.array([-30.0, 0, 0, 0, 0, 0, 0, 0, 2.0, 0])
    r = tight.solve(x0, np.array([0, 0, 2.0, 0]))
    assert r.ok
    nu_x, nu_u = tightening_margins(base.model.A, base.model.B, -base.lqr.K, cfg.G, w, cfg.N)
    assert np.all(r.u_pred <= cfg.u_ub - nu_u + 1e-7) and np.all(r.u_pred >= cfg.u_lb + nu_u - 1e-7)
    assert np.abs(r.u_pred[:, :2]).max() > 0.2  # the (tightened) attitude limit is reached
    with pytest.raises(ValueError, match="tightening"):
        HorizontalMPC(base.model, HorizontalConfig(**{**cfg.__dict__, "w_max": np.full(10, 10.0)}))


def test_fixedwing_ugv_horizontal_mpc_rendezvous_plan():
    v0 = 20.0
    m = fw_ugv_horizontal_reduced(c2d_zoh(fw_ugv_horizontal_continuous(v0=v0), 0.4))
    H = np.zeros((4, 9))
    H[0, 0] = H[1, 1] = H[2, 6] = H[3, 8] = 1.0
    idx = [2, 3, 6, 7]  # v_uav, a_uav, v_ugv, a_ugv
    G = np.zeros((4, 9))
    G[np.arange(4), idx] = 1.0
    cfg = HorizontalConfig(N=40, Q=np.diag([1, 1, 1, 0.1, 1, 0.1, 1, 0.1, 10.0]), R=np.diag([1.0, 10, 1, 10]),
                           H=H, G=G, g_lb=np.array([15.0, -3, 0, -3]), g_ub=np.array([30.0, 3, 30, 3]),
                           soft=np.ones(4, bool), u_lb=np.array([-3.0, -0.5, -3, -0.5]),
                           u_ub=np.array([3.0, 0.5, 3, 0.5]), settings=TIGHT)
    mpc = HorizontalMPC(m, cfg)
    x0 = np.array([-40.0, 5.0, 20.0, 0, 0, 0, 20.0, 0, 0])
    r = mpc.solve(x0, np.array([0.0, 0.0, v0, 0.0]))
    assert r.status is Status.SOLVED and r.max_slack < 1e-6
    assert np.all(r.x_pred[:, 2] >= 15.0 - 1e-5)  # fixed-wing minimum speed
    assert abs(r.x_pred[-1, 0]) < abs(x0[0]) / 4  # closing the gap within 16 s


def test_cached_target_follows_the_disturbance_estimate(ctrl):
    # the per-sample cache must never hand out the target of another (r, d)
    h = ctrl.horizontal
    rng = np.random.default_rng(8)
    A, B = h.model.A, h.model.B
    for _ in range(4):
        d = rng.normal(size=h.Bd.shape[1]) * 0.1
        r = ctrl.r + rng.normal(size=4) * 0.2
        for _ in range(2):  # second call is served from the cache
            xs, us = h.target(r, d)
            np.testing.assert_allclose(A @ xs + B @ us + h.Bd @ d, xs, atol=1e-10)
            np.testing.assert_allclose(h.cfg.H @ (xs + h.Cd @ d), r, atol=1e-10)
        xs[:] = 99.0  # callers may modify what they get
        assert not np.any(h.target(r, d)[0] == 99.0)


def test_terminal_level_touches_the_binding_limit(ctrl):
    # independent check of the ellipsoid level: the boundary point maximising the
    # binding row reaches that row's limit exactly, and no row is exceeded
    h = ctrl.horizontal
    cfg = h.cfg
    xs, us = h.target(ctrl.r)
    c = h.terminal_level(xs, us)
    P = h.lqr.P
    rows = np.vstack([cfg.G, -h.lqr.K])
    lo = np.concatenate([cfg.g_lb - cfg.G @ xs, cfg.u_lb - us])
    hi = np.concatenate([cfg.g_ub - cfg.G @ xs, cfg.u_ub - us])
    reach = []
    for r_ in rows:
        # maximiser of r'e on {e' P e <= c}: e = sqrt(c) P^-1 r / sqrt(r' P^-1 r)
        v = np.linalg.solve(P, r_)
        e = np.sqrt(c) * v / np.sqrt(r_ @ v)
        np.testing.assert_allclose(e @ P @ e, c, rtol=1e-9)
        reach.append(r_ @ e)
    reach = np.array(reach)
    slack = np.minimum(hi - reach, -lo - reach)  # symmetric ellipsoid: -e reaches -reach
    assert np.all(slack >= -1e-9)
    assert np.min(slack) == pytest.approx(0.0, abs=1e-9)


def test_lqr_plan_is_the_closed_loop_recursion(ctrl):
    h = ctrl.horizontal
    xs, us = h.target(ctrl.r)
    x0 = xs + np.r_[0.2, -0.1, 0.05, 0.0, 0.01, -0.01, 0.0, 0.0, 0.1, 0.01]
    res = h.lqr_command(x0, ctrl.r)
    X = np.empty((h.N + 1, 10))
    X[0] = x0
    for k in range(h.N):
        u = us - h.lqr.K @ (X[k] - xs)
        np.testing.assert_allclose(res.u_pred[k], u, atol=1e-12)
        X[k + 1] = h.model.A @ X[k] + h.model.B @ u
    np.testing.assert_allclose(res.x_pred, X, atol=1e-12)
