"""OSQP's solution polishing on StageOSQP (control.vhmpc.polish) against osqp 1.1.3's own
polish: same active set, same polished point; and the polished point is really more
accurate than the ADMM one (checked against a tight-tolerance solve)."""
import numpy as np
import pytest

from control.quadboat.vhmpc import quadboat_vh
from control.vhmpc import ADMMSettings, StageOSQP, to_sparse
from control.vhmpc.outer import VHConfig
from control.vhmpc.polish import POLISH_FAILED, POLISH_SUCCESS, active_set
from vhmpc_helpers import random_stage_qp, run_osqp



@pytest.mark.parametrize("seed,eq", [(0, 0), (1, 1), (2, 0), (5, 0)])
def test_polish_matches_osqp_polish_on_random_qps(seed, eq):
    d = random_stage_qp(21, seed=seed, eq_rows=eq)
    N = 20
    P, q, A, l, u, mp = to_sparse(d, N)
    ref = run_osqp(P, q, A, l, u, polishing=True)  # default eps 1e-3, as ours
    tight = run_osqp(P, q, A, l, u, eps_abs=1e-10, eps_rel=1e-10, max_iter=200000)
    assert ref.info.status_polish == 1 and tight.info.status == "solved"
    plain = StageOSQP(d, ADMMSettings(), N=N).solve()
    sol = StageOSQP(d, ADMMSettings(polish=True), N=N).solve()
    assert sol.ok and sol.polish_status == POLISH_SUCCESS
    x = mp.stage_to_x(sol.x)
    assert np.abs(x - ref.x).max() < 1e-8 * max(1.0, np.abs(ref.x).max())
    assert np.abs(mp.stage_to_y(sol.yl, sol.yc) - ref.y).max() < 1e-7 * max(1.0, np.abs(ref.y).max())
    assert abs(sol.obj - ref.info.obj_val) < 1e-8 * max(1.0, abs(ref.info.obj_val))
    # polishing pays: the ADMM point is 1e-3-accurate, the polished one near exact
    err_plain = np.abs(mp.stage_to_x(plain.x) - tight.x).max()
    err_pol = np.abs(x - tight.x).max()
    assert err_plain > 1e-5 and err_pol < 1e-7 and sol.prim_res < 1e-8 and sol.dual_res < 1e-8


@pytest.mark.parametrize("N,dx", [(50, -15.0), (30, -5.0)])
def test_landing_problem_same_polish_verdict_asrun_osqp(N, dx):
    """The landing QP is degenerate (slack rows s >= 0 with soft rows at their bounds): the
    guessed active set gives no better point, for osqp as for us; the ADMM solution stays."""
    prob = quadboat_vh(cfg=VHConfig(N_max=60))
    x0 = prob.xs.copy()
    x0[0], x0[1] = dx, 6.0
    lc, uc = prob.mpc.stages.coupling_bounds(x0)
    sols = []
    for pol in (False, True):
        s = StageOSQP(prob.mpc.solver.data, ADMMSettings(eps_abs=1e-4, eps_rel=1e-4, polish=pol), N=N)
        s.update_vectors(lc=lc, uc=uc)
        sols.append(s.solve())
    P, q, A, l, u, mp = to_sparse(s.data, N)
    ref = run_osqp(P, q, A, l, u, eps_abs=1e-4, eps_rel=1e-4, polishing=True)
    assert ref.info.status == "solved" and ref.info.status_polish == -1
    assert sols[1].ok and sols[1].polish_status == POLISH_FAILED
    np.testing.assert_array_equal(sols[1].x, sols[0].x)
    # the guess did select inequality rows beyond the equalities (a real attempt)
    n_eq = int(np.sum(l == u))
    assert np.sum(active_set(s)[0] != 0) > n_eq


def test_polish_moves_the_iterate_for_warm_starts():
    d = random_stage_qp(21, seed=2)
    s = StageOSQP(d, ADMMSettings(polish=True), N=20)
    sol = s.solve()
    assert sol.polish_status == POLISH_SUCCESS
    again = s.solve()  # from the polished point: converged at the first check
    assert again.ok and again.iterations == s.settings.check_termination
    assert np.abs(again.x - sol.x).max() < 1e-6
