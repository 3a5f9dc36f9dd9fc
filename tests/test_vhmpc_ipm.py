"""VH-MPC candidates on the interior-point solver (control.vhmpc.ipm_inner) against the
ADMM of StageOSQP on the same stage QPs, and the real-time horizon search of
control.vhmpc.outer (issue 23): expected-value shortcut, trial budget, growth to
feasibility, the horizon weight as a cruise speed, the rendezvous-time guess."""
import numpy as np
import pytest

from control.fixedwing.controller import FixedWingSetup
from control.fixedwing.vhmpc import FixedWingVHController
from control.quadboat.controller import QuadBoatSetup
from control.quadboat.vhmpc import (horizon_weight, ltv_quadboat_models, quadboat_horizon_weight, quadboat_vh,
                                    quadboat_vh_config)
from control.vhmpc import ADMMSettings, StageOSQP
from control.vhmpc.ipm_inner import INFEASIBLE, NOT_CONVERGED, SOLVED
from control.vhmpc.outer import (INVALID_INPUT, PRIMAL_INFEASIBLE, SEARCH_UNFINISHED, Trial, VHConfig, initial_horizon,
                                 lqr_extend, rendezvous_time)

TIGHT = ADMMSettings(eps_abs=1e-7, eps_rel=1e-7, max_iter=40000)


def start(prob, dx=-15.0, dy=6.0):
    x = prob.xs.copy()
    x[0], x[1] = dx, dy
    return x


def admm_reference(mpc, x0, N):
    lc, uc = mpc.stages.coupling_bounds(x0, mpc._c)
    s = StageOSQP(mpc.solver.data, TIGHT, N=N)
    s.update_vectors(lc=lc, uc=uc)
    sol = s.solve()
    if not sol.ok:
        return sol.status, None, None
    X, U, _ = mpc.stages.split(sol.x, N)
    return sol.status, sol.obj + s.data.constant(N), X


@pytest.mark.parametrize("N", [30, 40, 50, 60, 90])
def test_candidates_match_admm_on_the_rendezvous_qp(N):
    prob = quadboat_vh(cfg=VHConfig(N_max=120))
    x0 = start(prob)
    status, J, X = admm_reference(prob.mpc, x0, N)
    c = prob.mpc.ipm.solve(N, x0)
    if status == PRIMAL_INFEASIBLE:  # the terminal set is out of reach in N samples
        assert c.status == INFEASIBLE and c.miss > 1e-2
        return
    assert status == "solved" and c.status == SOLVED
    assert abs(c.obj - J) <= 1e-5 * J
    assert np.abs(c.X - X).max() < 1e-3  # m, m/s, rad
    # the plan ends inside the rendezvous set
    lo, hi = prob.mpc.terminal_bounds
    y = prob.mpc.stages.T @ c.X[-1]
    assert np.all(y >= lo - 1e-6) and np.all(y <= hi + 1e-6)


def test_only_horizons_at_the_edge_of_feasibility_are_lost_to_the_exact_penalty():
    """N = 45 barely reaches the set from (-15, 6) m: its terminal multipliers exceed the penalty
    weight, so the IPM counts it infeasible; J_N falls so steeply there that no horizon weight
    would stop the search at it (J_45 + 45 c > J_50 + 50 c for any c < 4000)."""
    prob = quadboat_vh(cfg=VHConfig(N_max=120))
    x0 = start(prob)
    _, J45, _ = admm_reference(prob.mpc, x0, 45)
    _, J50, _ = admm_reference(prob.mpc, x0, 50)
    assert J45 is not None and prob.mpc.ipm.solve(45, x0).status == INFEASIBLE
    assert (J45 - J50) / 5 > 4000.0
    assert prob.mpc.ipm.solve(50, x0).ok


def test_time_varying_model_matches_admm():
    psi = np.linspace(0.0, 0.6, 120)
    prob = quadboat_vh(cfg=VHConfig(N_max=120), psi_seq=psi)
    x0 = start(prob, -12.0, 4.0)
    status, J, X = admm_reference(prob.mpc, x0, 60)
    c = prob.mpc.ipm.solve(60, x0)
    assert status == "solved" and c.ok
    assert abs(c.obj - J) <= 1e-5 * J and np.abs(c.X - X).max() < 1e-3
    # a re-linearized tail (set_model from stage j) reaches both solvers
    A, B = ltv_quadboat_models(prob.setup, np.full(120 - 20, 0.9))
    prob.mpc.set_model(A, B, from_stage=20)
    status, J2, X2 = admm_reference(prob.mpc, x0, 60)
    c2 = prob.mpc.ipm.solve(60, x0)
    assert abs(J2 - J) > 1e-3 * J  # the model did change
    assert abs(c2.obj - J2) <= 1e-5 * J2 and np.abs(c2.X - X2).max() < 1e-3


def test_horizon_change_keeps_no_state_and_warm_starts_converge_faster():
    prob = quadboat_vh(cfg=VHConfig(N_max=120))
    ipm = prob.mpc.ipm
    x0 = start(prob)
    a = ipm.solve(55, x0)
    ipm.solve(40, x0)
    ipm.solve(90, x0)
    b = ipm.solve(55, x0)
    assert np.array_equal(a.X, b.X) and a.obj == b.obj
    # the next sample, the plan one sample on: warm from the shifted multipliers
    x1 = prob.A @ x0 + prob.B @ a.U[0]
    cold = ipm.solve(54, x1, a.U[1:])
    warm = ipm.solve(54, x1, a.U[1:], warm=(a, 1))
    assert warm.ok and abs(warm.obj - cold.obj) <= 1e-6 * cold.obj
    assert warm.iterations < cold.iterations
    # a neighbour stretched from this sample's candidate
    nb = ipm.solve(53, x1, warm.U[:53], warm=(warm, 0))
    assert nb.ok and abs(nb.obj - ipm.solve(53, x1).obj) <= 1e-6 * nb.obj


def test_moving_bounds_update_only_the_right_hand_sides():
    ctrl = FixedWingVHController(FixedWingSetup())
    mpc = ctrl.vt
    g_lb, g_ub = ctrl._vertical_rows(np.linspace(4.0, 0.0, mpc.cfg.N_max))
    mpc.set_state_bounds(g_lb, g_ub)
    fast = [p["rows"] for p in mpc.ipm.parts]
    mpc.ipm._rows_key = None  # force the full rebuild
    mpc.set_state_bounds(g_lb, g_ub)
    full = [p["rows"] for p in mpc.ipm.parts]
    assert all(np.array_equal(x, y) for f, g in zip(fast, full) for x, y in zip(f, g))
    # a new floor reaches the plan: 1 m or 2.5 m over the first 20 stages (8 s), then the deck
    x0 = np.array([3.0, 0.0])
    plans = {}
    for f in (1.0, 2.5):
        floor = np.zeros(mpc.cfg.N_max)
        floor[:20] = f
        mpc.set_state_bounds(*ctrl._vertical_rows(floor))
        plans[f] = mpc.ipm.solve(40, x0)
        assert plans[f].ok
    assert plans[1.0].X[1:21, 0].min() < 2.4 and plans[2.5].X[1:21, 0].min() >= 2.5 - 1e-4


def test_terminal_bounds_move_the_rendezvous_box():
    prob = quadboat_vh(cfg=VHConfig(N_max=120), pos_tol=0.05, vel_tol=0.05)
    mpc = prob.mpc
    lo, hi = (np.array(b, float) for b in mpc.terminal_bounds)
    lo[0], hi[0] = -0.1, 0.0  # dx in [-0.1, 0]: the near side of the deck for a start at dx < 0
    mpc.set_terminal_bounds(lo, hi)
    c = mpc.ipm.solve(70, start(prob))
    assert c.ok and -0.1 - 1e-6 <= c.X[-1, 0] <= 1e-6


def closed_loop(prob, x, steps=150, kick_at=None):
    """Linear-model closed loop; per sample (N, candidates, status)."""
    out = []
    for t in range(steps):
        if t == kick_at:
            x = x.copy()
            x[2] -= 3.0  # gust: the drone's velocity pushed back
        r = prob.mpc.step(x, N_guess=initial_horizon(np.hypot(x[0], x[1]), 0.0, 2.5, 6.0, 0.1, 1.0))
        out.append((r.N, len(r.trials), r.status))
        if not r.ok:
            continue
        x = prob.A @ x + prob.B @ r.u0
        if r.N <= prob.mpc.cfg.N_min:  # fly the rest of the last plan
            for u in r.U[1:]:
                x = prob.A @ x + prob.B @ u
            return out, x
    return out, x


def test_real_time_search_shrinks_by_one_on_plan_and_keeps_its_budget():
    prob = quadboat_vh(cfg=quadboat_vh_config(N_max=120, t_max=1e9, t_first=1e9))
    log, x = closed_loop(prob, start(prob))
    N = np.array([r[0] for r in log])
    trials = np.array([r[1] for r in log])
    assert all(r[2] == "solved" for r in log)
    assert trials.max() <= 2  # the budget per sample
    # undisturbed: after the first samples the last plan's prediction holds and one candidate is enough
    assert np.mean(trials[5:] == 1) >= 0.8, trials
    assert np.mean(np.diff(N[5:]) == -1) >= 0.9, N
    assert abs(x[0]) <= 0.3 + 1e-6 and abs(x[1]) <= 0.3 + 1e-6


def test_a_gust_regrows_the_horizon_within_the_budget():
    prob = quadboat_vh(cfg=quadboat_vh_config(N_max=120, t_max=1e9, t_first=1e9))
    log, x = closed_loop(prob, start(prob), kick_at=10)
    N = [r[0] for r in log]
    statuses = [r[2] for r in log]
    assert PRIMAL_INFEASIBLE not in statuses  # out of budget while growing is not a verdict
    assert max(r[1] for r in log) <= 2
    ok = [n for n, s in zip(N, statuses) if s == "solved"]
    assert max(ok[10:15]) > ok[9] + 3  # the rendezvous moved later: the horizon grew
    assert abs(x[0]) <= 0.3 + 1e-6 and abs(x[1]) <= 0.3 + 1e-6


def test_growth_budget_and_infeasibility_verdict():
    prob = quadboat_vh(cfg=quadboat_vh_config(N_max=120, t_max=1e9, t_first=1e9, max_trials=1))
    mpc = prob.mpc
    x = start(prob)
    # no previous plan: the horizon grows until feasible whatever the trial budget
    r = mpc.step(x, N_guess=5)
    assert r.ok and len(r.trials) > 2
    # with a plan to replay, a budget spent growing reports an unfinished search, not infeasibility
    x2 = x.copy()
    x2[0] = -40.0
    r2 = mpc.step(x2)
    assert not r2.ok and r2.status == SEARCH_UNFINISHED
    # ... with the longest horizon's plan, as close to the set as it gets, inside the input limits
    assert r2.u0 is not None and r2.N == r2.trials[-1].N
    assert abs(r2.X[-1, 0]) < abs(x2[0]) and np.all(np.abs(r2.U[:, :2]) <= 0.25 + 1e-6)
    # a terminal set out of reach at N_max is infeasible
    short = quadboat_vh(cfg=quadboat_vh_config(N_max=20, t_max=1e9, t_first=1e9))
    r3 = short.mpc.step(start(short), N_guess=10)
    assert r3.status == PRIMAL_INFEASIBLE


def test_horizon_weight_sets_the_approach_speed():
    w_v = 5.0
    assert horizon_weight(w_v, 6.0) == pytest.approx(180.0)
    assert quadboat_horizon_weight(QuadBoatSetup(), 2.0) == pytest.approx(20.0)
    with pytest.raises(ValueError):
        horizon_weight(0.0, 6.0)
    speeds = {}
    for c in (5.0, quadboat_horizon_weight()):
        prob = quadboat_vh(cfg=VHConfig(N_max=200, c=c, t_max=1e9, t_first=1e9, max_trials=8))
        log, _ = closed_loop(prob, start(prob), steps=300)
        speeds[c] = np.hypot(15.0, 6.0) / (len(log) * 0.1)
    # the thesis' c = 5 against the B.2 velocity weight: ~1 m/s; ours: the fixed MPC's pace
    assert 0.6 <= speeds[5.0] <= 1.5, speeds
    assert speeds[quadboat_horizon_weight()] >= 2.5, speeds


def test_rendezvous_time_is_the_bang_bang_minimum():
    a = 2.5
    assert rendezvous_time(20.0, 0.0, a, 10.0) == pytest.approx(2 * np.sqrt(20.0 / a))
    assert rendezvous_time(100.0, 0.0, a, 10.0) == pytest.approx(14.0)  # 4 s up, 6 s cruise, 4 s down
    # too fast to stop: stop 32.25 m past, then come back rest to rest
    assert rendezvous_time(24.0, 15.0, 2.0, 30.0) == pytest.approx(7.5 + 2 * np.sqrt(32.25 / 2.0))
    # moving away: brake, then the longer way back, as one bang-bang
    assert rendezvous_time(10.0, -3.0, a, 30.0) == pytest.approx(3 / a + 2 * np.sqrt((10 + 9 / (2 * a)) / a))
    # a closing speed that is exactly the stopping one: brake only
    assert rendezvous_time(0.5 * 4.0 ** 2 / a, 4.0, a, 30.0) == pytest.approx(4.0 / a)
    assert initial_horizon(20.0, 0.0, a, 10.0, 0.1, margin=1.0) == 57
    with pytest.raises(ValueError):
        rendezvous_time(1.0, 0.0, 0.0, 1.0)


def test_lqr_extend_is_the_closed_loop_rollout():
    rng = np.random.default_rng(0)
    A = np.eye(3) + 0.1 * rng.normal(size=(3, 3))
    B = rng.normal(size=(3, 2))
    K = 0.3 * rng.normal(size=(2, 3))
    xs, us = rng.normal(size=3), rng.normal(size=2)
    X, U = rng.normal(size=(3, 3)), rng.normal(size=(2, 2))
    Xe, Ue = lqr_extend(X, U, 6, A, B, K, xs, us)
    Xl, Ul = list(X), list(U)
    while len(Ul) < 6:
        Ul.append(us - K @ (Xl[-1] - xs))
        Xl.append(A @ Xl[-1] + B @ Ul[-1])
    assert np.allclose(Xe, Xl) and np.allclose(Ue, Ul)
    assert lqr_extend(X, U, 1, A, B, K, xs, us)[1].shape == (1, 2)
    X0, U0 = lqr_extend(X[:1], np.zeros((0, 2)), 3, A, B, K, xs, us)  # from a state alone
    assert np.allclose(X0, Xl[:1] + [A @ Xl[0] + B @ (us - K @ (Xl[0] - xs))] + list(X0[2:]))
    assert U0.shape == (3, 2)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="inner"):
        VHConfig(inner="simplex")
    with pytest.raises(ValueError):
        VHConfig(c=-1.0)
    # a non-finite state is refused (control.inputs), never handed to the interior-point solver
    mpc = quadboat_vh(cfg=VHConfig(N_max=50)).mpc
    bad = mpc.step(np.full(10, np.nan), N_guess=20)
    assert bad.status == INVALID_INPUT and bad.u0 is None and "x0[0] = nan is not finite" in bad.message
    assert mpc.N_prev is None and mpc._prev is None


def test_stage_weights_match_admm():
    # per-stage weights set after construction (the fixed-wing's b1-scaled height weight) on both
    # paths: the interior-point candidates' new cost vectors against an ADMM built anew
    prob = quadboat_vh(cfg=VHConfig(N_max=120))
    mpc = prob.mpc
    Q = np.broadcast_to(mpc.Q, (121, 10, 10)).copy()
    Q[:, 2, 2] = Q[:, 3, 3] = np.linspace(1.0, 20.0, 121)
    x0 = start(prob)
    before = mpc.ipm.solve(60, x0).obj
    mpc.set_state_weights(Q)
    status, J, X = admm_reference(mpc, x0, 60)
    c = mpc.ipm.solve(60, x0)
    assert status == "solved" and c.ok and abs(c.obj - before) > 1e-3 * before
    assert abs(c.obj - J) <= 1e-5 * J and np.abs(c.X - X).max() < 1e-3


def test_an_unconverged_trial_while_growing_keeps_the_growth(monkeypatch):
    # an unfinished growth to feasibility leaves no N_prev (the growth resumes next sample); a next
    # sample whose only trial does not converge (neither solved nor infeasible) keeps the old plan
    # for the warm start and the growth, as an unfinished search does (it raised on N_prev - 1)
    prob = quadboat_vh(cfg=quadboat_vh_config(N_max=120, t_max=1e9, t_first=1e9, max_trials=1))
    mpc = prob.mpc
    x = start(prob)
    assert mpc.step(x, N_guess=5).ok
    x2 = x.copy()
    x2[0] = -40.0
    assert mpc.step(x2).status == SEARCH_UNFINISHED and mpc.N_prev is None
    resume, plan = mpc._resume, mpc._prev[1]
    real = mpc._evaluate

    def unconverged(N, x0, trials, ref=None, time_left=0.0):
        trials.append(Trial(N, NOT_CONVERGED, np.inf, 40, 0.0))
        return np.inf, None

    monkeypatch.setattr(mpc, "_evaluate", unconverged)
    r = mpc.step(x2)
    assert not r.ok and r.status == NOT_CONVERGED and r.u0 is None
    assert mpc.N_prev is None and mpc._resume == resume and mpc._prev[1].shape[0] == plan.shape[0] - 1
    monkeypatch.setattr(mpc, "_evaluate", real)
    assert mpc.step(x2).trials[0].N == resume  # the growth goes on from where it was
