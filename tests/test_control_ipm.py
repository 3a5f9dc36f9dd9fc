"""The stage-structured interior-point solver (control/qp/ipm.py): same solutions as an
independent cvxpy/clarabel formulation on random stage QPs (hard and soft state rows,
infinite bounds, time-varying models), exact decoupling into independent subsystems,
and OSQP's verdict whenever it does not converge."""
import numpy as np
import pytest

from control.mpc.linear_mpc import LinearMPC
from control.qp.ipm import StageIPM, subsystems
from control.qp.osqp_solver import SolverSettings
from control.qp.problem import StageQP
from control.quadboat.controller import QuadBoatLandingController, QuadBoatSetup
from control.results import Status
from tests.test_control_qp import cvxpy_mpc

IPM = SolverSettings(backend="ipm", time_limit=0, first_time_limit=0, ipm_eps=1e-9)  # reference accuracy


def random_problem(rng, N=12, nx=4, nu=2, ltv=False):
    A = np.eye(nx) + 0.1 * rng.normal(size=(nx, nx))
    B = rng.normal(size=(nx, nu))
    Q = np.diag(rng.uniform(0.5, 2.0, nx))
    R = np.diag(rng.uniform(0.1, 1.0, nu))
    QN = 3 * Q
    G = np.vstack([np.eye(nx)[:2], rng.normal(size=(1, nx))])
    soft = np.array([True, False, True])
    g_lb = np.tile([-1.0, -np.inf, -2.0], (N, 1))
    g_ub = np.tile([1.0, 1.5, np.inf], (N, 1))
    x0 = rng.normal(size=nx) * np.array([3.0, 1.0, 1.0, 1.0])[:nx]
    xr = np.zeros(nx)
    ur = np.zeros(nu)
    c = 0.05 * rng.normal(size=nx)
    u_lb, u_ub = -0.6 * np.ones(nu), np.array([0.6] + [np.inf] * (nu - 1))
    As = np.stack([A + (0.02 * k * np.eye(nx) if ltv else 0) for k in range(N)])
    return dict(N=N, A=As, B=B, Q=Q, R=R, QN=QN, G=G, soft=soft, g_lb=g_lb, g_ub=g_ub, x0=x0, xr=xr, ur=ur, c=c,
                u_lb=u_lb, u_ub=u_ub)


def reference(p, l1, l2):
    """cvxpy/clarabel on the same problem (per-stage A through a loop of constant-A models)."""
    A = p["A"]
    if np.allclose(A, A[0]):
        return cvxpy_mpc(A[0], p["B"], p["N"], p["x0"], p["Q"], p["R"], p["QN"], p["xr"], p["ur"], p["c"],
                         p["u_lb"], p["u_ub"], p["G"], p["g_lb"], p["g_ub"], p["soft"], l1, l2)
    return None


@pytest.mark.parametrize("seed", range(6))
def test_random_stage_qps_agree_with_clarabel(seed):
    rng = np.random.default_rng(seed)
    p = random_problem(rng)
    l1, l2 = 50.0, 1.0
    mpc = LinearMPC(p["N"], 4, 2, p["G"], p["soft"], settings=IPM, slack_l1=l1, slack_l2=l2)
    res = mpc.solve(p["x0"], p["A"], p["B"], p["Q"], p["R"], p["QN"], p["xr"], p["ur"], p["c"], p["u_lb"], p["u_ub"],
                    p["g_lb"], p["g_ub"])
    assert res.status is Status.SOLVED and res.solver_status == "solved (ipm)"
    X, U, _ = reference(p, l1, l2)
    np.testing.assert_allclose(res.u_pred, U, atol=2e-6)
    np.testing.assert_allclose(res.x_pred, X, atol=2e-5)


def test_time_varying_model_matches_osqp():
    rng = np.random.default_rng(7)
    p = random_problem(rng, ltv=True)
    tight = dict(eps_abs=1e-9, eps_rel=1e-9, max_iter=100000, polishing=True, time_limit=0, first_time_limit=0)
    out = {}
    for backend in ("ipm", "osqp"):
        mpc = LinearMPC(p["N"], 4, 2, p["G"], p["soft"], settings=SolverSettings(backend=backend, **tight),
                        slack_l1=50.0, slack_l2=1.0)
        out[backend] = mpc.solve(p["x0"], p["A"], p["B"], p["Q"], p["R"], p["QN"], p["xr"], p["ur"], p["c"],
                                 p["u_lb"], p["u_ub"], p["g_lb"], p["g_ub"])
        assert out[backend].status is Status.SOLVED
    np.testing.assert_allclose(out["ipm"].u_pred, out["osqp"].u_pred, atol=1e-5)


def test_quadboat_horizontal_splits_into_two_axes_only_when_aligned():
    for psi0, n_parts in ((0.0, 2), (0.7, 1)):
        ctrl = QuadBoatLandingController(QuadBoatSetup(N=20, psi0=psi0))
        h = ctrl.horizontal
        N = 20
        As = np.broadcast_to(h.model.A, (N, 10, 10))
        Bs = np.broadcast_to(h.model.B, (N, 10, 4))
        Qs = np.broadcast_to(h.cfg.Q, (N, 10, 10))
        parts = subsystems(As, Bs, Qs, h.cfg.R, h.QN, h.cfg.G)
        assert len(parts) == n_parts
        if n_parts == 2:
            # along course: dx, vx, theta, theta rate, boat speed with pitch and speed commands
            along = [p for p in parts if 0 in p[0]][0]
            assert along[0].tolist() == [0, 2, 5, 7, 8] and along[1].tolist() == [1, 2]


def test_split_solution_equals_the_coupled_solve():
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=40, settings=IPM))
    h = ctrl.horizontal
    x0 = np.array([-25.0, 6.0, 0.5, -0.3, 0.1, -0.05, 0, 0, 1.0, 0.2])
    xs, us = h.target(ctrl.r)
    mpc = h.mpc
    var = mpc._scales[0]
    L = mpc.lay
    args = (x0, np.broadcast_to(h.model.A, (40, 10, 10)), np.broadcast_to(h.model.B, (40, 10, 4)), None,
            np.broadcast_to(h.cfg.Q, (40, 10, 10)), h.cfg.R, h.QN, xs, us, h._u_lb, h._u_ub, h._g_lb, h._g_ub,
            h.cfg.slack_l1, h.cfg.slack_l2)
    split = StageIPM(mpc.sq, var[:L.nx], var[L.nx + L.ns:L.nx + L.ns + L.nu])
    one = StageIPM(mpc.sq, var[:L.nx], var[L.nx + L.ns:L.nx + L.ns + L.nu])
    r1 = split.solve(*args)
    one._partition = [(np.arange(10), np.arange(4), np.arange(5), np.arange(5), np.arange(5))]
    one._mask = one._partition_mask(one._partition)
    r2 = one.solve(*args)
    assert len(split._partition) == 2 and r1.converged and r2.converged
    np.testing.assert_allclose(r1.U, r2.U, atol=1e-7)
    assert np.isclose(np.abs(r1.U[:, :2]).max(), 0.25, atol=1e-6), "attitude limit active in this plan"


def test_infeasible_problem_gets_osqps_verdict_and_no_command():
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=50, settings=IPM))
    # 0.5 m above the deck far outside the landing area, falling: the hard safety bound cannot hold
    res = ctrl.vertical.solve([0.5, -2.5], np.full(51, -10.0), np.zeros(51))
    assert res.status in (Status.INFEASIBLE, Status.MAX_ITER) and res.command is None
    assert "ipm" not in res.solver_status


def test_iteration_limit_falls_back_to_osqp():
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=30, settings=SolverSettings(backend="ipm", ipm_max_iter=2,
                                                                                 time_limit=0, first_time_limit=0)))
    x0 = np.array([-25.0, 6.0, 0.5, -0.3, 0.1, -0.05, 0, 0, 1.0, 0.2])
    res = ctrl.horizontal.solve(x0, ctrl.r)
    assert res.status is Status.SOLVED and "ipm" not in res.solver_status
    ref = QuadBoatLandingController(QuadBoatSetup(N=30, settings=IPM)).horizontal.solve(x0, ctrl.r)
    assert ref.solver_status == "solved (ipm)"
    np.testing.assert_allclose(res.command, ref.command, atol=2e-3)


def test_a_late_solution_is_not_a_command():
    s = SolverSettings(backend="ipm", time_limit=1e-9, first_time_limit=1e-9)
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=30, settings=s))
    res = ctrl.horizontal.solve(np.array([-25.0, 6.0, 0.5, -0.3, 0.1, -0.05, 0, 0, 1.0, 0.2]), ctrl.r)
    assert res.status is Status.TIME_LIMIT and res.command is None and not res.ok


def test_stage_ipm_rejects_bad_scales():
    sq = StageQP(5, 2, 1, np.eye(2), [True, False])
    with pytest.raises(ValueError, match="x_scale"):
        StageIPM(sq, x_scale=[1.0, -1.0])


def _solve(mpc, p, x0, warm=True):
    return mpc.solve(x0, p["A"], p["B"], p["Q"], p["R"], p["QN"], p["xr"], p["ur"], p["c"], p["u_lb"], p["u_ub"],
                     p["g_lb"], p["g_ub"], warm=warm)


def test_warm_start_gives_the_cold_solution_in_fewer_iterations():
    """Closed loops (x0: the plan's next state plus a small disturbance) on random stage QPs."""
    settings = SolverSettings(backend="ipm", time_limit=0, first_time_limit=0, ipm_eps=1e-8)
    it_w, it_c = [], []
    for seed in range(6):
        p = random_problem(np.random.default_rng(100 + seed), N=30)
        warm = LinearMPC(p["N"], 4, 2, p["G"], p["soft"], settings=settings, slack_l1=50.0, slack_l2=1.0)
        cold = LinearMPC(p["N"], 4, 2, p["G"], p["soft"], settings=settings, slack_l1=50.0, slack_l2=1.0)
        x0, noise = p["x0"], np.random.default_rng(seed)
        for k in range(15):
            rw, rc = _solve(warm, p, x0), _solve(cold, p, x0, warm=False)
            assert rw.status is Status.SOLVED and rc.status is Status.SOLVED
            assert rw.solver_status == rc.solver_status == "solved (ipm)"
            np.testing.assert_allclose(rw.u_pred, rc.u_pred, atol=1e-5)
            if k == 0:
                assert rw.iterations == rc.iterations  # nothing to start from yet
            else:
                it_w.append(rw.iterations)
                it_c.append(rc.iterations)
            x0 = rc.x_pred[1] + 0.02 * noise.normal(size=x0.size)
    assert np.mean(it_w) < 0.85 * np.mean(it_c)


def test_a_warm_start_far_from_the_solution_still_converges_and_reset_goes_cold():
    rng = np.random.default_rng(5)
    p = random_problem(rng, N=20)
    settings = SolverSettings(backend="ipm", time_limit=0, first_time_limit=0, ipm_eps=1e-8, ipm_max_iter=40)
    mpc = LinearMPC(p["N"], 4, 2, p["G"], p["soft"], settings=settings, slack_l1=50.0, slack_l2=1.0)
    ref = LinearMPC(p["N"], 4, 2, p["G"], p["soft"], settings=settings, slack_l1=50.0, slack_l2=1.0)
    _solve(mpc, p, p["x0"])
    far = -5.0 * p["x0"] + 3.0  # the previous plan's multipliers belong to a very different problem
    r, c = _solve(mpc, p, far), _solve(ref, p, far, warm=False)
    assert r.status is Status.SOLVED and r.solver_status == "solved (ipm)"
    np.testing.assert_allclose(r.u_pred, c.u_pred, atol=1e-5)
    mpc.reset_warm_start()
    again = _solve(mpc, p, far)
    assert again.iterations == c.iterations
    np.testing.assert_allclose(again.u_pred, c.u_pred, atol=1e-9)


@pytest.mark.parametrize("where", ["control.qp.ipm_riccati", "estimation.kernels"])
def test_kernel_assign_copies_and_refuses_a_size_mismatch(where):
    import importlib

    assign = importlib.import_module(where).assign
    dst, src = np.zeros((2, 3, 4)), np.arange(24.0).reshape(2, 3, 4)
    assign(dst[1], src[0])
    np.testing.assert_array_equal(dst[1], src[0])
    assert not dst[0].any()
    with pytest.raises(ValueError, match="different sizes"):
        assign(dst[0], src[0, 0])
