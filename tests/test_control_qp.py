"""QP construction: agreement with an independent cvxpy/clarabel formulation,
stage layout, fixed sparsity for data-only updates, exact-penalty slacks, and
strict handling of solver status and bounds."""
import cvxpy as cp
import numpy as np
import pytest

from control.mpc.linear_model import c2d_zoh
from control.mpc.linear_mpc import LinearMPC
from control.qp.osqp_solver import OSQPSolver, SolverSettings
from control.qp.problem import StageQP, build_qp
from control.quadboat.controller import QuadBoatLandingController, QuadBoatSetup, quadboat_horizontal_config
from control.quadboat.model import quad_vertical_continuous
from control.results import Status

TIGHT = SolverSettings(eps_abs=1e-9, eps_rel=1e-9, max_iter=200000, time_limit=0, first_time_limit=0,
                       polishing=True, check_dualgap=True)  # reference solves: every stopping test on
BACKENDS = pytest.mark.parametrize("backend", ["osqp", "ipm"])


def tight(backend: str) -> SolverSettings:
    return SolverSettings(**{**TIGHT.__dict__, "backend": backend})


def cvxpy_mpc(A, B, N, x0, Q, R, QN, xr, ur, c, u_lb, u_ub, G, g_lb, g_ub, soft, l1, l2):
    """The same MPC written directly from its definition (no shared code)."""
    nx, nu = B.shape
    X, U = cp.Variable((N + 1, nx)), cp.Variable((N, nu))
    ns = int(np.sum(soft))
    S = cp.Variable((N + 1, max(ns, 1)))
    Gh, Gs = G[~soft], G[soft]
    cons = [X[0] == x0, S >= 0]
    cost = 0
    for k in range(N):
        cons += [X[k + 1] == A @ X[k] + B @ U[k] + c, U[k] >= u_lb, U[k] <= u_ub]
        cost += cp.quad_form(X[k] - xr, Q) + cp.quad_form(U[k] - ur, R)
    for k in range(1, N + 1):
        lo, hi = g_lb[k - 1], g_ub[k - 1]
        if Gh.shape[0]:
            fh = np.isfinite(lo[~soft])
            if fh.any():
                cons.append(Gh[fh] @ X[k] >= lo[~soft][fh])
            fh = np.isfinite(hi[~soft])
            if fh.any():
                cons.append(Gh[fh] @ X[k] <= hi[~soft][fh])
        if ns:
            s = S[k, :ns]
            lo_s, hi_s = lo[soft], hi[soft]
            fl, fu = np.isfinite(lo_s), np.isfinite(hi_s)
            if fl.any():
                cons.append(Gs[fl] @ X[k] + s[fl] >= lo_s[fl])
            if fu.any():
                cons.append(Gs[fu] @ X[k] - s[fu] <= hi_s[fu])
            cost += l1 * cp.sum(s) + l2 * cp.sum_squares(s)
    cost += cp.quad_form(X[N] - xr, QN)
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    assert prob.status == "optimal"
    return X.value, U.value, prob.value


@BACKENDS
def test_horizontal_qp_agrees_with_clarabel(backend):
    s = QuadBoatSetup(N=30, v_ref=2.0, offset_free=True, settings=tight(backend))
    ctrl = QuadBoatLandingController(s)
    h = ctrl.horizontal
    x0 = np.array([-25.0, 6.0, 0.5, -0.3, 0.1, -0.05, 0, 0, 1.0, 0.2])
    d = np.linspace(-0.02, 0.02, h.Bd.shape[1])
    res = h.solve(x0, ctrl.r, d)
    assert res.status is Status.SOLVED
    cfg = quadboat_horizontal_config(s)
    xs, us = h.target(ctrl.r, d)
    N = s.N
    X, U, _ = cvxpy_mpc(h.model.A, h.model.B, N, x0, cfg.Q, cfg.R, h.QN, xs, us, h.Bd @ d, cfg.u_lb, cfg.u_ub,
                        cfg.G, np.tile(cfg.g_lb, (N, 1)), np.tile(cfg.g_ub, (N, 1)), cfg.soft,
                        cfg.slack_l1, cfg.slack_l2)
    # the attitude limit is active in this plan, so the comparison covers constraints
    assert np.isclose(np.abs(U[:, :2]).max(), 0.25, atol=1e-4)
    np.testing.assert_allclose(res.u_pred, U, atol=2e-4)
    np.testing.assert_allclose(res.x_pred, X, atol=2e-3)


@BACKENDS
def test_vertical_qp_agrees_with_clarabel_with_active_safety_bound(backend):
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=40, settings=tight(backend)))
    v = ctrl.vertical
    N = 40
    dx = np.linspace(-8.0, 0.0, N + 1)
    dy = np.zeros(N + 1)
    heave = 0.3 * np.sin(np.linspace(0, 3, N + 1))
    res = v.solve([4.6, -1.5], dx, dy, heave, np.zeros(N + 1))
    assert res.status is Status.SOLVED
    h_min, b1, td = v.bounds(dx, dy, heave, np.zeros(N + 1))
    cfg = v.cfg
    # independent: stage-varying weights need an explicit loop
    X, U = cp.Variable((N + 1, 2)), cp.Variable((N, 1))
    S = cp.Variable((N + 1, 2))
    cons = [X[0] == np.array([4.6, -1.5]), S >= 0]
    cost = 0
    A, B = ctrl.v_model.A, ctrl.v_model.B
    for k in range(N):
        cons += [X[k + 1] == A @ X[k] + B @ U[k], U[k] >= cfg.u_min, U[k] <= cfg.u_max]
        cost += cfg.q_h * b1[k] * cp.square(X[k, 0] - heave[k]) + cfg.q_rate * cp.square(X[k, 1]) \
            + cfg.r * cp.sum_squares(U[k])
    for k in range(1, N + 1):
        cons += [X[k, 0] >= h_min[k], X[k, 1] + S[k, 0] >= cfg.rate_min, X[k, 1] - S[k, 0] <= cfg.rate_max,
                 X[k, 1] - cfg.k1 * X[k, 0] + S[k, 1] >= td[k]]
        cost += cfg.slack_l1 * cp.sum(S[k]) + cfg.slack_l2 * cp.sum_squares(S[k])
    cost += cfg.q_h * b1[N] * cp.square(X[N, 0] - heave[N]) + cfg.q_rate * cp.square(X[N, 1])
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == "optimal"
    np.testing.assert_allclose(res.u_pred[:, 0], U.value[:, 0], atol=1e-4)
    assert np.any(np.isclose(res.x_pred[1:, 0], h_min[1:], atol=1e-4)), "safety bound should be active"


def test_layout_split_join_and_row_order():
    sq = StageQP(4, 3, 2, np.eye(3), [True, False, True])
    L = sq.lay
    rng = np.random.default_rng(0)
    z = rng.normal(size=L.n_var)
    X, U, S = L.split(z)
    assert X.shape == (5, 3) and U.shape == (4, 2) and S.shape == (5, 2)
    np.testing.assert_array_equal(L.join(X, U, S), z)
    np.testing.assert_array_equal(z[L.x(2)], X[2])
    np.testing.assert_array_equal(z[L.u(3)], U[3])
    Acon = sq.constraint_matrix(np.eye(3) * 0.5, np.ones((3, 2)))
    assert Acon.shape == (L.n_con, L.n_var)
    # dynamics rows of stage 1: x_2 - A x_1 - B u_1
    r = Acon[L.dyn_rows(1)].toarray()
    np.testing.assert_allclose(r[:, L.x(2)], np.eye(3))
    np.testing.assert_allclose(r[:, L.x(1)], -0.5 * np.eye(3))
    np.testing.assert_allclose(r[:, L.u(1)], -np.ones((3, 2)))


def test_pattern_is_fixed_for_data_only_updates():
    A1 = np.array([[1.0, 0.1], [0.0, 0.9]])
    A2 = np.stack([A1, np.array([[1.0, 0.0], [0.0, 0.8]])])  # a zero inside the pattern
    sq = StageQP(2, 2, 1, None, None, A1 != 0, np.ones((2, 1), bool))
    M1 = sq.constraint_matrix(A1, np.ones((2, 1)))
    M2 = sq.constraint_matrix(A2, np.ones((2, 1)))
    np.testing.assert_array_equal(M1.indices, M2.indices)
    np.testing.assert_array_equal(M1.indptr, M2.indptr)
    P1 = sq.cost_matrix(np.eye(2), np.eye(1), np.eye(2), 1.0)
    P2 = sq.cost_matrix(np.diag([0.0, 1.0]), np.eye(1), np.eye(2), 1.0)
    assert P1.nnz == P2.nnz
    with pytest.raises(ValueError, match="pattern"):
        sq.constraint_matrix(np.ones((2, 2)), np.ones((2, 1)))


def test_soft_constraints_exact_when_feasible_and_keep_qp_feasible_otherwise():
    d = c2d_zoh(quad_vertical_continuous(), 0.1)
    G = np.array([[0.0, 1.0]])
    kw = dict(N=20, nx=2, nu=1, G=G, soft=[True], settings=TIGHT, slack_l1=100.0, slack_l2=1.0)
    mpc = LinearMPC(**kw)
    Q, R = np.diag([1.0, 3.0]), np.array([[5.0]])
    # feasible: descend from 5 m with the speed limit active
    r = mpc.solve([5.0, 0.0], d.A, d.B, Q, R, Q, np.zeros(2), np.zeros(1), None, [-2.5], [2.5], [-0.5], [0.5])
    assert r.ok and r.max_slack < 1e-6
    assert r.x_pred[1:, 1].min() >= -0.5 - 1e-6
    # infeasible as hard constraints (already falling at 2 m/s): the slacks absorb it
    mpc2 = LinearMPC(**kw)
    r2 = mpc2.solve([5.0, -2.0], d.A, d.B, Q, R, Q, np.zeros(2), np.zeros(1), None, [-2.5], [2.5], [-0.5], [0.5])
    assert r2.ok and r2.max_slack > 0.1


def test_unsolved_results_are_never_commands():
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=50, settings=SolverSettings(max_iter=25, first_time_limit=0, backend="osqp")))
    x0 = np.array([-30.0, 5.0, 0, 0, 0, 0, 0, 0, 2.0, 0])
    res = ctrl.horizontal.solve(x0, ctrl.r)
    assert res.status is Status.MAX_ITER and res.command is None and not res.ok
    # infeasible hard safety bound: 0.5 m above the deck far outside the landing area, falling
    v = ctrl.vertical
    res = v.solve([0.5, -2.5], np.full(51, -10.0), np.zeros(51))
    assert res.status in (Status.INFEASIBLE, Status.MAX_ITER) and res.command is None


def test_loose_tolerance_bound_violations_are_caught():
    """With loose OSQP tolerances the returned inputs can exceed their own limits:
    the verification must report that instead of passing the command on."""
    d = c2d_zoh(quad_vertical_continuous(), 0.1)
    found = 0
    for eps in (1e-1, 3e-1, 1.0):
        mpc = LinearMPC(40, 2, 1, None, None, settings=SolverSettings(eps_abs=eps, eps_rel=eps, polishing=False,
                                                                      backend="osqp"),
                        u_tol=1e-6)
        r = mpc.solve([20.0, 0.0], d.A, d.B, np.diag([10.0, 0.0]), np.array([[0.01]]), np.diag([10.0, 0]),
                      np.zeros(2), np.zeros(1), None, [-1.0], [1.0])
        if r.status is Status.BOUND_VIOLATION:
            found += 1
            assert r.command is None and r.bound_violation > 1e-6
        else:
            assert r.ok and abs(r.command[0]) <= 1.0
            assert np.all(np.abs(r.u_pred) <= 1.0)
    assert found >= 1


def test_build_qp_one_shot_matches_osqp_objective():
    d = c2d_zoh(quad_vertical_continuous(), 0.1)
    qp = build_qp(d.A, d.B, 10, np.array([3.0, 0.0]), np.diag([1.0, 3.0]), np.array([[5.0]]), np.diag([1.0, 3.0]),
                  u_lb=[-2.5], u_ub=[2.5])
    sol = OSQPSolver(qp, TIGHT).solve()
    assert sol.status is Status.SOLVED
    X, U, _ = qp.layout.split(sol.x)
    cost = sum(X[k] @ np.diag([1.0, 3.0]) @ X[k] + 5.0 * U[k] @ U[k] for k in range(10)) + \
        X[10] @ np.diag([1.0, 3.0]) @ X[10]
    assert qp.objective(sol.x) == pytest.approx(cost, rel=1e-9)
