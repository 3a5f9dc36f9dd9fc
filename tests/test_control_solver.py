"""OSQP wrapper: physical-unit scaling is invisible to the caller, the
per-sample iteration budget and the explicit replay of the last plan."""
import numpy as np
import pytest

from control.mpc.linear_model import c2d_zoh
from control.mpc.linear_mpc import LinearMPC
from control.qp.osqp_solver import OSQPSolver, SolverSettings
from control.qp.problem import StageQP, build_qp, stage_scales
from control.quadboat.controller import QuadBoatLandingController, QuadBoatSetup
from control.quadboat.model import quad_vertical_continuous
from control.quadboat.sim import simulate_landing
from control.results import Status

TIGHT = SolverSettings(eps_abs=1e-10, eps_rel=1e-10, max_iter=200000, time_limit=0, first_time_limit=0,
                       polishing=True, check_dualgap=True)


def _vertical_qp():
    d = c2d_zoh(quad_vertical_continuous(), 0.1)
    G = np.array([[1.0, 0.0], [0.0, 1.0]])
    return d, build_qp(d.A, d.B, 30, np.array([12.0, -1.0]), np.diag([1.0, 3.0]), np.array([[5.0]]),
                       np.diag([1.0, 3.0]), u_lb=[-2.5], u_ub=[2.5], G=G, g_lb=[2.0, -2.0], g_ub=[np.inf, 2.0],
                       soft=np.array([False, True]), slack_l1=100.0, slack_l2=1.0)


def test_scaled_solve_returns_the_same_kkt_point_in_user_units():
    _, qp = _vertical_qp()
    rng = np.random.default_rng(1)
    D = 10.0 ** rng.uniform(-2, 2, qp.A.shape[1])
    E = 10.0 ** rng.uniform(-2, 2, qp.A.shape[0])
    plain = OSQPSolver(qp, TIGHT).solve()
    scaled = OSQPSolver(qp, TIGHT, var_scale=D, con_scale=E).solve()
    assert plain.status is Status.SOLVED and scaled.status is Status.SOLVED
    x, y = scaled.x, scaled.y
    # KKT conditions of the *unscaled* problem hold for the returned (x, y)
    np.testing.assert_allclose(qp.P @ x + qp.q + qp.A.T @ y, 0.0, atol=1e-6)
    Ax = qp.A @ x
    assert np.all(Ax >= qp.l - 1e-7) and np.all(Ax <= qp.u + 1e-7)
    np.testing.assert_allclose(x, plain.x, atol=1e-6)
    np.testing.assert_allclose(y, plain.y, atol=1e-5 * max(1.0, np.abs(plain.y).max()))
    # the lower altitude bound (h >= 2 m) is active somewhere, so y is not trivially zero
    assert np.abs(y).max() > 1e-3


def test_scaled_warm_start_and_updates_are_in_user_units():
    d, qp = _vertical_qp()
    s = OSQPSolver(qp, TIGHT, var_scale=np.full(qp.A.shape[1], 3.0), con_scale=np.full(qp.A.shape[0], 0.2))
    first = s.solve()
    # new initial state: a data-only bound update, then the exact solution as warm start
    l, u = qp.l.copy(), qp.u.copy()
    l[:2] = u[:2] = [8.0, 0.5]
    ref = OSQPSolver(type(qp)(qp.P, qp.q, qp.A, l, u, qp.layout), TIGHT).solve()
    s.update(l=l, u=u)
    s.warm_start(x=ref.x, y=ref.y)
    again = s.solve()
    assert first.status is Status.SOLVED and again.status is Status.SOLVED
    np.testing.assert_allclose(again.x, ref.x, atol=1e-6)
    assert again.iterations <= 50  # started at the solution: only the termination checks


def test_scale_vectors_are_validated():
    _, qp = _vertical_qp()
    with pytest.raises(ValueError, match="entries"):
        OSQPSolver(qp, var_scale=np.ones(3))
    with pytest.raises(ValueError, match="positive"):
        OSQPSolver(qp, con_scale=np.zeros(qp.A.shape[0]))
    sq = StageQP(5, 2, 1, np.eye(2), np.array([False, True]))
    with pytest.raises(ValueError, match="x_scale"):
        stage_scales(sq, [1.0], [1.0])
    with pytest.raises(ValueError, match="positive"):
        stage_scales(sq, [1.0, -1.0], [1.0])
    var, con = stage_scales(sq, [10.0, 2.0], [2.5], slack_scale=0.01)
    assert var.shape == (sq.lay.n_var,) and con.shape == (sq.lay.n_con,)
    assert var[sq.lay.x(3)].tolist() == [10.0, 2.0] and var[sq.lay.u(3)].tolist() == [2.5]
    assert var[sq.lay.s(3)].tolist() == [0.01]


def test_horizontal_mpc_scaled_and_unscaled_agree():
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=30, settings=TIGHT))
    h = ctrl.horizontal
    assert h.cfg.x_scale is not None  # the quadcopter/boat controller runs scaled
    from control.mpc.horizontal import HorizontalConfig, HorizontalMPC
    plain = HorizontalMPC(h.model, HorizontalConfig(**{**h.cfg.__dict__, "x_scale": None, "u_scale": None}))
    x0 = np.array([-25.0, 6.0, 3.0, -1.0, 0.1, -0.2, 0.5, 0.0, 1.5, 0.2])
    a, b = h.solve(x0, ctrl.r), plain.solve(x0, ctrl.r)
    assert a.status is Status.SOLVED and b.status is Status.SOLVED
    np.testing.assert_allclose(a.u_pred, b.u_pred, atol=1e-6)


def test_iteration_budget_reports_unfinished_solves_and_keeps_the_iterate():
    d = c2d_zoh(quad_vertical_continuous(), 0.1)
    st = SolverSettings(eps_abs=1e-9, eps_rel=1e-9, iter_budget=3, first_time_limit=0, time_limit=0, backend="osqp")
    mpc = LinearMPC(40, 2, 1, None, None, settings=st)
    args = (d.A, d.B, np.diag([10.0, 1.0]), np.array([[0.1]]), np.diag([10.0, 1.0]), np.zeros(2), np.zeros(1),
            None, [-2.5], [2.5])
    first = mpc.solve([20.0, 0.0], *args)
    assert first.status is Status.SOLVED  # the budget does not apply to the first (cold) solve
    r = mpc.solve([19.0, -1.0], *args)
    assert r.status is Status.MAX_ITER and not r.ok
    assert r.command is None and r.x_pred is None and r.u_pred is None
    assert r.iterations <= 3
    assert mpc._z_prev is not None  # the unfinished iterate seeds the next sample's warm start


def test_unfinished_steps_are_replayed_explicitly_then_aborted():
    """Supervisor fallback (6.2.1): a step that is not solved in time gives no
    command; the last verified plan is replayed for a bounded number of
    samples, and each replay is counted as such in the log."""
    st = SolverSettings(iter_budget=1, first_time_limit=0, time_limit=0, backend="osqp")
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=30, settings=st))
    drone = np.zeros(12)
    drone[0], drone[2], drone[3] = -20.0, 10.0, 2.0
    boat = np.array([0.0, 0.0, 2.0, 0.0])
    plan = {}
    orig = ctrl.step

    def step(*a, **k):
        out = orig(*a, **k)
        if out.ok and "h" not in plan:
            plan["h"], plan["v"] = out.horizontal.u_pred.copy(), out.vertical.u_pred.copy()
        return out

    ctrl.step = step
    log = simulate_landing(ctrl, drone, boat, T=3.0, replay_steps=4)
    assert log.status[0] == "solved"
    assert all(s == "max_iter" for s in log.status[1:])
    assert log.replays == 3 and log.failures == 4 and log.aborted
    assert log.extra["replayed"].tolist() == [False, True, True, True]
    for age in (1, 2, 3):
        c = log.commands[age]
        assert c.phi == pytest.approx(plan["h"][age][0]) and c.theta == pytest.approx(plan["h"][age][1])
        assert c.vz == pytest.approx(plan["v"][age][0])


def test_rollout_is_the_model_recursion():
    from control.mpc.linear_mpc import rollout
    rng = np.random.default_rng(4)
    N, nx, nu = 30, 5, 2
    As, Bs = rng.normal(size=(N, nx, nx)) * 0.4, rng.normal(size=(N, nx, nu))
    U, x0, c = rng.normal(size=(N, nu)), rng.normal(size=nx), rng.normal(size=(N, nx))
    X = rollout(As, Bs, c, x0, U)
    x = x0.copy()
    np.testing.assert_array_equal(X[0], x0)
    for k in range(N):
        x = As[k] @ x + Bs[k] @ U[k] + c[k]
        np.testing.assert_allclose(X[k + 1], x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(rollout(As, Bs, None, x0, U)[1], As[0] @ x0 + Bs[0] @ U[0], atol=1e-12)


def test_check_termination_interval_reaches_osqp():
    _, qp = _vertical_qp()
    for interval in (5, 10, 25):
        sol = OSQPSolver(qp, SolverSettings(check_termination=interval, polishing=False)).solve()
        assert sol.status is Status.SOLVED
        assert sol.iterations % interval == 0  # OSQP can only stop at a check
    # an explicit extra setting overrides the field
    s = OSQPSolver(qp, SolverSettings(check_termination=10, polishing=False, extra=(("check_termination", 7),)))
    assert s.solve().iterations % 7 == 0
