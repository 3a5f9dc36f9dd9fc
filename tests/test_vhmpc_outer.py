"""Outer VH-MPC problem (thesis 5.4) and closed-loop horizon behaviour on the
quadcopter/boat model (thesis Figs 6.8, 6.9, 7.13, 7.14)."""
import numpy as np
import pytest

from control.quadboat.vhmpc import quadboat_vh
from control.vhmpc import ADMMSettings, StageOSQP
from control.vhmpc.outer import INVALID_INPUT, VHConfig, initial_horizon

# Budget by trial count rather than wall time so the tests are deterministic.
CFG = dict(N_max=120, c=200.0, t_max=1e9, t_first=1e9, max_trials=8)


def start_state(prob, dx=-15.0, dy=6.0):
    x = prob.xs.copy()
    x[0], x[1] = dx, dy
    return x


def test_initial_horizon_bang_bang_estimate():
    # 20 m at 2.5 m/s^2 is below the 10 m/s cap: t = 2 sqrt(20 / 2.5) = 5.657 s
    assert initial_horizon(20.0, 0.0, 2.5, 10.0, 0.1, margin=1.0) == 57
    # 100 m: 10 s accelerating phases + cruise: t = 100/10 + 10/2.5 = 14 s
    assert initial_horizon(100.0, 0.0, 2.5, 10.0, 0.1, margin=1.0) == 140
    with pytest.raises(ValueError):
        initial_horizon(10.0, 0.0, 0.0, 10.0, 0.1)


@pytest.mark.parametrize("inner", ["ipm", "admm"])
def test_search_returns_the_minimum_of_a_full_scan(inner):
    prob = quadboat_vh(cfg=VHConfig(N_max=80, c=200.0, t_max=10.0, max_trials=60, inner=inner,
                                    settings=ADMMSettings(eps_abs=1e-6, eps_rel=1e-6, max_iter=20000)))
    x0 = start_state(prob)
    lc, uc = prob.mpc.stages.coupling_bounds(x0)
    prob.mpc.solver.update_vectors(lc=lc, uc=uc)
    scan = StageOSQP(prob.mpc.solver.data, ADMMSettings(eps_abs=1e-6, eps_rel=1e-6, max_iter=20000), N=30)
    V = {}
    for N in range(30, 81):
        scan.set_horizon(N)
        sol = scan.solve()
        V[N] = sol.obj + scan.data.constant(N) + 200.0 * N if sol.ok else np.inf
    feas = [N for N in V if np.isfinite(V[N])]
    J = np.array([V[N] - 200.0 * N for N in feas])
    # Prop. 1: with the Riccati terminal cost J_N does not increase with N
    assert np.all(np.diff(J) <= 1e-3 * np.abs(J[1:]) + 1e-3)
    best = min(V, key=V.get)
    res = prob.mpc.step(x0, N_guess=40)
    assert res.ok
    assert abs(res.N - best) <= 1 and res.value <= V[best] * (1 + 1e-4)
    # the plan reaches the terminal set at its horizon
    X = res.X
    assert abs(X[-1, 0]) <= 0.3 + 1e-3 and abs(X[-1, 1]) <= 0.3 + 1e-3


def closed_loop(prob, N_guess, kick_at=None, steps=120):
    x = start_state(prob)
    Ns = []
    for t in range(steps):
        if t == kick_at:
            x[0] -= 4.0  # gust: the drone is pushed 4 m back
        r = prob.mpc.step(x, N_guess=N_guess)
        assert r.ok, f"step {t}: {r.status}"
        Ns.append(r.N)
        x = prob.A @ x + prob.B @ r.u0
        if r.N <= prob.mpc.cfg.N_min:
            for u in r.U[1:]:
                x = prob.A @ x + prob.B @ u
            return np.array(Ns), x, t + r.N
    raise AssertionError(f"no rendezvous in {steps} samples, horizons {Ns}")


@pytest.mark.parametrize("inner", ["ipm", "admm"])
def test_horizon_shrinks_by_one_per_sample_and_regrows_after_a_gust(inner):
    prob = quadboat_vh(cfg=VHConfig(**CFG, inner=inner))
    Ns, x, _ = closed_loop(prob, N_guess=60, kick_at=15)
    dN = np.diff(Ns)
    before, after = dN[1:14], dN[17:]
    assert np.mean(before == -1) >= 0.9, Ns[:16]
    assert Ns[15] > Ns[14] + 5, Ns[10:20]  # the gust makes the rendezvous later: the horizon grows
    assert np.mean(after == -1) >= 0.85, Ns[16:]
    # the rendezvous set is reached (relative position and velocity)
    assert abs(x[0]) <= 0.35 and abs(x[1]) <= 0.35
    assert abs(x[2] - x[8]) <= 0.35


def test_landing_time_does_not_depend_on_the_initial_guess():
    times = []
    for guess in (25, 60, 110):
        prob = quadboat_vh(cfg=VHConfig(**CFG))
        _, _, t_land = closed_loop(prob, N_guess=guess)
        times.append(t_land)
    assert max(times) - min(times) <= 2, times


def test_model_update_from_a_stage_and_bad_input():
    # the stage-wise factorization (thesis Alg. 3) of the ADMM candidates
    prob = quadboat_vh(cfg=VHConfig(**CFG, inner="admm"))
    mpc = prob.mpc
    r = mpc.step(start_state(prob), N_guess=60)
    assert r.ok
    N = mpc.solver.N
    j = N - 10
    before = mpc.solver.stages_factored
    A2 = np.broadcast_to(prob.A, (mpc.cfg.N_max - j, 10, 10)).copy()
    A2[:, 0, 2] *= 1.01  # the model changes from stage j on
    mpc.set_model(A2, np.broadcast_to(prob.B, (mpc.cfg.N_max - j, 10, 4)), from_stage=j)
    mpc.solver.factorize()
    # stages j..N-1 and the terminal one
    assert mpc.solver.stages_factored - before == N - j + 1
    bad = mpc.step(np.zeros(9))  # a wrong shape is refused like a non-finite state
    assert not bad.ok and bad.status == INVALID_INPUT and "x0 must have shape (10,)" in bad.message
    with pytest.raises(ValueError, match="N_guess"):
        quadboat_vh(cfg=VHConfig(**CFG)).mpc.step(start_state(prob))


def test_growth_from_a_flown_plan_strides_by_grow_step():
    # A gust after a plan: N_prev - 1 is infeasible and the horizon grows. The default strides
    # N // 4 (N 40 -> 50: samples of slack the next plan spends); grow_step 1 strides 1, 2, 4 ...
    # and ends on a horizon no longer than the default's, whose predecessor was infeasible.
    grown = {}
    for g in (0, 1):
        prob = quadboat_vh(cfg=VHConfig(**CFG, grow_step=g))
        x = start_state(prob)
        r = prob.mpc.step(x, N_guess=60)
        assert r.ok
        x = prob.A @ x + prob.B @ r.u0
        x[0] -= 4.0
        r2 = prob.mpc.step(x)
        assert r2.ok, r2.status
        Ns = [t.N for t in r2.trials]
        feasible = [bool(np.isfinite(t.value)) for t in r2.trials]
        assert Ns[0] == r.N - 1 and not feasible[0]
        first_ok = feasible.index(True)
        growth = np.diff(Ns[: first_ok + 1])
        if g == 0:
            assert all(d == max(2, n // 4) for d, n in zip(growth, Ns)), Ns
        else:
            assert list(growth) == [2 ** i for i in range(growth.size)], Ns
        grown[g] = Ns[first_ok]
    assert grown[1] <= grown[0]
    with pytest.raises(ValueError, match="grow_step"):
        VHConfig(grow_step=-1)
