"""StageOSQP against stock osqp 1.1.3: same solutions, same verdicts."""
import numpy as np
import pytest

from control.qp.problem import build_qp
from control.quadboat.controller import QuadBoatLandingController, QuadBoatSetup
from control.quadboat.vhmpc import quadboat_vh
from control.vhmpc import ADMMSettings, StageOSQP, from_qpdata, to_sparse
from control.vhmpc.admm import DUAL_INFEASIBLE, PRIMAL_INFEASIBLE, SOLVED
from control.vhmpc.mpc import MPCStages
from control.vhmpc.outer import VHConfig
from vhmpc_helpers import random_stage_qp, run_osqp

TIGHT = dict(eps_abs=1e-7, eps_rel=1e-7, max_iter=50000)



@pytest.mark.parametrize("seed,eq", [(0, 0), (1, 1), (2, 2), (3, 0)])
def test_random_stage_qps_match_osqp(seed, eq):
    d = random_stage_qp(21, seed=seed, eq_rows=eq)
    N = 20
    P, q, A, l, u, mp = to_sparse(d, N)
    r = run_osqp(P, q, A, l, u, **TIGHT)
    assert r.info.status == "solved"
    s = StageOSQP(d, ADMMSettings(**TIGHT), N=N)
    sol = s.solve()
    assert sol.status == SOLVED
    scale = max(1.0, np.abs(r.x).max())
    assert np.abs(mp.stage_to_x(sol.x) - r.x).max() < 1e-5 * scale
    assert np.abs(mp.stage_to_y(sol.yl, sol.yc) - r.y).max() < 1e-4 * max(1.0, np.abs(r.y).max())
    assert abs(sol.obj - r.info.obj_val) < 1e-6 * max(1.0, abs(r.info.obj_val))


def test_same_iteration_count_as_osqp_at_default_settings():
    """Same ADMM steps, scaling and rho rule: the iteration counts agree (termination every 25)."""
    d = random_stage_qp(31, seed=9)
    P, q, A, l, u, mp = to_sparse(d, 30)
    r = run_osqp(P, q, A, l, u, eps_abs=1e-5, eps_rel=1e-5, adaptive_rho_interval=50)
    sol = StageOSQP(d, ADMMSettings(eps_abs=1e-5, eps_rel=1e-5), N=30).solve()
    assert sol.status == SOLVED and r.info.status == "solved"
    assert abs(sol.iterations - r.info.iter) <= 25


def _landing_qp(N):
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=N))
    hm = ctrl.horizontal
    cfg = hm.cfg
    xs, us = hm.target(ctrl.r)
    x0 = xs.copy()
    x0[0], x0[1], x0[8] = -15.0, 5.0, 0.0
    qp = build_qp(hm.model.A, hm.model.B, N, x0, cfg.Q, cfg.R, hm.QN, xs, us, None, cfg.u_lb, cfg.u_ub, cfg.G,
                  cfg.g_lb, cfg.g_ub, cfg.soft, cfg.slack_l1, cfg.slack_l2)
    return qp, (hm, cfg, xs, us, x0)


def test_landing_qp_of_control_qp_matches_osqp():
    qp, _ = _landing_qp(30)
    d, maps = from_qpdata(qp)
    r = run_osqp(qp.P, qp.q, qp.A, qp.l, qp.u, **TIGHT)
    sol = StageOSQP(d, ADMMSettings(**TIGHT), N=30).solve()
    assert sol.status == SOLVED and r.info.status == "solved"
    x = maps.stage_to_x(sol.x)
    assert np.abs(x - r.x).max() < 1e-4
    assert abs(qp.objective(x) - r.info.obj_val) < 1e-6 * abs(r.info.obj_val)


def test_stage_builder_reproduces_control_qp():
    """MPCStages (all horizons at once) gives exactly control.qp's QP at each horizon."""
    N = 12
    qp, (hm, cfg, xs, us, x0) = _landing_qp(N)
    ref, _ = from_qpdata(qp)
    ms = MPCStages(20, 10, 4, cfg.G, cfg.soft, slack_l1=cfg.slack_l1, slack_l2=cfg.slack_l2)
    d = ms.build(hm.model.A, hm.model.B, cfg.Q, cfg.R, hm.QN, x0, xs, us, None, cfg.u_lb, cfg.u_ub, cfg.g_lb, cfg.g_ub)
    P1, q1, A1, l1, u1, _ = to_sparse(ref, N)
    P2, q2, A2, l2, u2, _ = to_sparse(d, N)
    assert abs(P1 - P2).max() == 0 and abs(A1 - A2).max() == 0
    assert np.array_equal(q1, q2) and np.array_equal(l1, l2) and np.array_equal(u1, u2)


def test_infeasible_random_qp_same_verdict():
    d = random_stage_qp(21, seed=4, infeasible=True)
    P, q, A, l, u, _ = to_sparse(d, 20)
    r = run_osqp(P, q, A, l, u)
    sol = StageOSQP(d, ADMMSettings(), N=20).solve()
    assert r.info.status == "primal infeasible"
    assert sol.status == PRIMAL_INFEASIBLE and sol.x is None


def test_dual_infeasible_same_verdict():
    d = random_stage_qp(11, seed=2)
    d.P[:] = 0.0
    d.Pt[:] = 0.0
    d.l[:] = -np.inf
    d.u[:] = np.inf
    d.lt[:] = -np.inf
    d.ut[:] = np.inf
    P, q, A, l, u, _ = to_sparse(d, 10)
    r = run_osqp(P, q, A, l, u)
    sol = StageOSQP(d, ADMMSettings(), N=10).solve()
    assert r.info.status == "dual infeasible"
    assert sol.status == DUAL_INFEASIBLE


def test_terminal_set_too_far_for_short_horizon_both_infeasible():
    """The VH-MPC rendezvous QP: 15 m away the terminal set is out of reach in 5 samples
    (attitude +-0.25 rad) but reachable in 60; both solvers agree on both."""
    prob = quadboat_vh(cfg=VHConfig(N_max=60))
    x0 = prob.xs.copy()
    x0[0], x0[1] = -15.0, 6.0
    lc, uc = prob.mpc.stages.coupling_bounds(x0)
    prob.mpc.solver.update_vectors(lc=lc, uc=uc)
    d = prob.mpc.solver.data
    for N, want in ((5, "primal infeasible"), (60, "solved")):
        P, q, A, l, u, mp = to_sparse(d, N)
        r = run_osqp(P, q, A, l, u, eps_abs=1e-6, eps_rel=1e-6, max_iter=20000)
        sol = StageOSQP(d, ADMMSettings(eps_abs=1e-6, eps_rel=1e-6, max_iter=20000), N=N).solve()
        assert r.info.status == want and sol.status == want
        if want == "solved":
            assert np.abs(mp.stage_to_x(sol.x) - r.x).max() < 1e-2


def test_time_varying_landing_qp_matches_osqp():
    """LTV rendezvous QP (model re-linearized along a turning heading) against osqp."""
    psi = 0.02 * np.arange(40)
    prob = quadboat_vh(cfg=VHConfig(N_max=40), psi_seq=psi)
    x0 = prob.xs.copy()
    x0[0], x0[1] = -8.0, 3.0
    lc, uc = prob.mpc.stages.coupling_bounds(x0)
    prob.mpc.solver.update_vectors(lc=lc, uc=uc)
    d = prob.mpc.solver.data
    assert not np.allclose(d.F[1], d.F[39])  # really time-varying
    P, q, A, l, u, mp = to_sparse(d, 40)
    r = run_osqp(P, q, A, l, u, **TIGHT)
    sol = StageOSQP(d, ADMMSettings(**TIGHT), N=40).solve()
    assert r.info.status == "solved" and sol.status == SOLVED
    assert np.abs(mp.stage_to_x(sol.x) - r.x).max() < 1e-3
