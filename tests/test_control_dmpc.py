"""Distributed horizontal MPC (control.quadboat.dmpc, tools.sim.dmpc_controller): agreement with the
centralized problem, plan shifting/extrapolation, and behaviour when plans stop arriving."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from control.mpc.horizontal import HorizontalMPC
from control.mpc.linear_model import c2d_zoh
from control.quadboat.controller import QuadBoatSetup, QuadBoatState, quadboat_horizontal_config
from control.quadboat.dmpc import (BoatHorizontalMPC, DroneHorizontalMPC, PlanStore, SharedPlan, boat_plan,
                                   constant_velocity_plan, drone_plan, exchange_iterations)
from control.quadboat.model import quadboat_horizontal_continuous, quadboat_horizontal_reduced
from control.quadboat.supervisor import SupervisorInput
from control.results import Status

SETUP = QuadBoatSetup(N=50, offset_free=False)
R_REF = np.array([0.0, 0.0, SETUP.v_ref, 0.0])
X0 = np.array([-12.0, 6.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0])  # dx, dy, ..., v_usv, dchi


def _models():
    full = c2d_zoh(quadboat_horizontal_continuous(SETUP.quad, SETUP.boat, psi0=SETUP.psi0, v0=SETUP.v_ref),
                   SETUP.dt)
    return full, quadboat_horizontal_reduced(full)


def _central():
    # the same split-able cost: stage weight as terminal weight (see control.quadboat.dmpc docstring)
    _, red = _models()
    return HorizontalMPC(red, replace(quadboat_horizontal_config(SETUP), terminal="stage"))


def test_exchange_converges_to_centralized_solution():
    rc = _central().solve(X0, R_REF)
    assert rc.ok
    hist = exchange_iterations(DroneHorizontalMPC(SETUP), BoatHorizontalMPC(SETUP), X0, 0.0, SETUP.dt, 15)

    def gaps(rd, rb):
        U = np.hstack([rd.u_pred, rb.u_pred])
        rel = rd.x_pred[:, 0:2] - rb.x_pred[:, 0:2]
        return np.abs(U[0] - rc.u_pred[0]).max(), np.abs(U - rc.u_pred).max(), np.abs(rel - rc.x_pred[:, 0:2]).max()

    first = gaps(*hist[0])
    last = gaps(*hist[-1])
    # one solve against a constant-velocity guess of the other is far from the joint optimum
    # (the boat's speed command differs by 0.55 m/s) ...
    assert first[0] > 0.1 and first[2] > 0.5
    # ... the exchanged plans reach it. Measured after 15 exchanges: first input 4e-6,
    # whole input plan 6e-3 (OSQP's eps_rel 1e-4 on the 200-weighted boat inputs),
    # relative-position plan 1.2e-3 m.
    assert last[0] < 1e-4
    assert last[1] < 2e-2
    assert last[2] < 5e-3


def _reduce(z):
    return np.array([z[0] - z[8], z[1] - z[9], *z[2:8], z[10], z[11]])


def _closed_loop_linear(distributed: bool, lag: int = 0, steps: int = 100):
    """Linear 12-state plant (absolute positions); plans exchanged once per sample, each node
    using the other's plan from `lag + 1` samples ago (lag 0: made at the previous sample)."""
    full, _ = _models()
    z = np.zeros(12)
    z[0:2], z[2], z[10] = [-12.0, 6.0], 1.0, 2.0
    c = None if distributed else _central()
    d, b = DroneHorizontalMPC(SETUP), BoatHorizontalMPC(SETUP)
    dq, bq, boat_pos, out = [], [], [], []
    dt, N = SETUP.dt, SETUP.N
    for k in range(steps):
        t, xh = k * dt, _reduce(z)
        boat_pos.append(z[8:10].copy())
        if not distributed:
            u = c.solve(xh, R_REF).command
        else:
            bp = bq[-1 - lag] if len(bq) > lag else constant_velocity_plan("boat", t, dt, N, [0, 0], [z[10], 0],
                                                                         b.us)
            rd = d.solve(xh[0:8], d.target(bp, t, N))
            ub = np.array([z[10], 0.0])
            if len(dq) > lag:
                dp = dq[-1 - lag]
                shift = z[8:10] - boat_pos[int(round(dp.t0 / dt))]
                rb = b.solve(np.array([0.0, 0.0, z[10], z[11]]), b.target(dp, t, N, shift))
                assert rb.ok
                ub = rb.command
                bq.append(boat_plan(t, dt, rb, b))
            assert rd.ok
            dq.append(drone_plan(t, dt, rd))
            u = np.concatenate([rd.command, ub])
        z = full.A @ z + full.B @ u
        out.append(_reduce(z))
    return np.array(out)


def test_closed_loop_distributed_tracks_centralized():
    C = _closed_loop_linear(False)
    D = _closed_loop_linear(True)
    D3 = _closed_loop_linear(True, lag=2)
    gap = np.hypot(*(D[:, 0:2] - C[:, 0:2]).T)
    gap3 = np.hypot(*(D3[:, 0:2] - C[:, 0:2]).T)
    # measured: 0.026 m (plans one sample old) and 0.07 m (three samples old) at most over the
    # 13.4 m approach; both meet within 0.1 m at the same sample as the centralized loop (69)
    assert gap.max() < 0.05
    assert gap3.max() < 0.15
    first = [int(np.argmax(np.hypot(*X[:, 0:2].T) < 0.1)) for X in (C, D, D3)]
    assert abs(first[1] - first[0]) <= 2 and abs(first[2] - first[0]) <= 2
    assert np.hypot(*D[-1, 0:2]) < 0.05


def _plan(t0=10.0, N=20, dt=0.1):
    k = np.arange(N + 1) * dt
    pos = np.column_stack([1.0 + 2.0 * k + 0.5 * k**2, -3.0 * k])  # accelerating in x
    vel = np.column_stack([2.0 + k, np.full(N + 1, -3.0)])
    u = np.column_stack([np.arange(N), -np.arange(N)]).astype(float)
    return SharedPlan("boat", t0, dt, pos, vel, u)


def test_plan_shift_and_extrapolation():
    p = _plan()
    pos, vel = p.window(10.3, 10)  # 3 samples elapsed: the plan shifted by 3 stages
    np.testing.assert_allclose(pos, p.pos[3:14])
    np.testing.assert_allclose(vel, p.vel[3:14])
    # 15 samples elapsed, 10 ahead: stages 15..20 from the plan, 21..25 at the end velocity
    pos, vel = p.window(11.5, 10)
    np.testing.assert_allclose(pos[:6], p.pos[15:])
    j = np.arange(1, 6)[:, None] * 0.1
    np.testing.assert_allclose(pos[6:], p.pos[-1] + j * np.array([4.0, -3.0]))  # x' = 2 + t at t = 2 s
    np.testing.assert_allclose(vel[6:], np.tile([4.0, -3.0], (5, 1)))
    # between samples: linear; inputs held per sample and after the end
    np.testing.assert_allclose(p.pos_at(10.05), 0.5 * (p.pos[0] + p.pos[1]))
    assert p.u_at(10.25)[0] == 2.0 and p.u_at(15.0)[0] == 19.0 and p.u_at(9.0)[0] == 0.0
    # the drone's target is the boat's plan relative to where the boat plans to be now
    tgt = DroneHorizontalMPC.target(p, 10.3, 10)
    np.testing.assert_allclose(tgt[0], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(tgt[4], p.pos[7] - p.pos[3])
    # the boat's target: the drone's plan minus the boat's own displacement since t0
    np.testing.assert_allclose(BoatHorizontalMPC.target(p, 10.3, 10, [1.0, 2.0]), p.window(10.3, 10)[0] - [1, 2])


def test_plan_validation_and_store():
    p = _plan()
    with pytest.raises(ValueError, match="sender"):
        SharedPlan("ship", 0.0, 0.1, p.pos, p.vel, p.u)
    with pytest.raises(ValueError, match="non-finite"):
        SharedPlan("boat", 0.0, 0.1, np.where(p.pos > 5, np.nan, p.pos), p.vel, p.u)
    with pytest.raises(ValueError, match=r"\(N\+1, 2\)"):
        SharedPlan("boat", 0.0, 0.1, p.pos[:-1], p.vel, p.u)
    st = PlanStore()
    assert st.put(p)
    older = replace(p, t0=9.9)
    assert not st.put(older) and st.plan is p and st.stale_dropped == 1  # late delivery ignored
    assert st.valid(12.9, 3.0) and not st.valid(13.1, 3.0)
    bad = DroneHorizontalMPC(SETUP).solve(np.zeros(8), np.zeros((10, 2)))
    assert bad.status == Status.INVALID_INPUT and "other_pos" in bad.message


def test_boat_node_holds_the_last_plan_then_gives_up():
    from tools.sim.dmpc_controller import BoatNode, PlanCancel
    node = BoatNode(SETUP, hold_s=3.0)
    assert node.step(0.0, [0.0, 0.0, 2.0, 0.0]) == (None, [])  # no drone plan yet: follow commands
    # a drone plan 10 m ahead of the boat, flying along at 2 m/s
    dp = constant_velocity_plan("drone", 0.1, SETUP.dt, SETUP.N, [10.0, 0.0], [2.0, 0.0], [0.0, 0.0])
    node.receive(0.15, dp)
    u, out = node.step(0.2, [0.2, 0.0, 2.0, 0.0])
    assert u is not None and len(out) == 1 and out[0].sender == "boat" and out[0].t0 == 0.2
    assert u[0] > 2.0  # the boat speeds up towards the drone ahead of it
    np.testing.assert_allclose(out[0].pos[0], [0.0, 0.0])
    # link down: no new plans; the boat keeps acting on the old one for hold_s
    x = [0.2, 0.0, 2.0, 0.0]
    for k in range(3, 31):
        x = [x[0] + 0.2, 0.0, 2.0, 0.0]
        u, _ = node.step(0.1 * k, x)
        assert u is not None, k
    assert node.counts["on_old_plan"] > 20
    u, out = node.step(3.2, x)  # 3.1 s old: beyond the hold
    assert u is None and out == []
    node.receive(3.3, replace(dp, t0=3.3))
    assert node.step(3.4, x)[0] is not None
    node.receive(3.45, PlanCancel(3.4))  # the drone aborted: the boat follows its commands again
    assert node.step(3.5, x) == (None, [])


class _V:
    def __init__(self, pos):
        self.pos = np.asarray(pos, float)


class _Out:
    def __init__(self, pos):
        self.drone = _V(pos)


def test_drone_dead_reckons_along_the_boat_plan_during_loss():
    from tools.sim.dmpc_controller import DR_SIGMA_RATE, DistributedLandingController, PlanCancel
    ctrl = DistributedLandingController(SETUP, hold_s=3.0)
    x = X0.copy()
    st = QuadBoatState(x, 6.0, 0.0)
    fresh = SupervisorInput(1.0, st, 1.0, True, 0.02, other_age_s=0.1)
    assert ctrl.before_step(1.0, fresh, _Out([100.0, 50.0, 6.0])) is fresh
    step = ctrl.step(st)
    assert step.ok and step.horizontal.u_pred.shape == (SETUP.N, 4) and step.vertical is not None
    assert isinstance(ctrl.outbox(1.0)[0], SharedPlan)
    # the boat's plan: it accelerates east at 0.5 m/s^2 from 2 m/s
    k = np.arange(SETUP.N + 1) * SETUP.dt
    bp = SharedPlan("boat", 0.9, SETUP.dt, np.column_stack([2 * k + 0.25 * k**2, 0 * k]),
                    np.column_stack([2 + 0.5 * k, 0 * k]), np.zeros((SETUP.N, 2)))
    ctrl.receive(0.95, bp)
    # link down for 2 s: the EKF says unreliable; the drone moved (+3, -1, -2) m meanwhile
    stale = SupervisorInput(3.0, st, 3.0, False, np.inf, other_age_s=2.0)
    got = ctrl.before_step(3.0, stale, _Out([103.0, 49.0, 4.0]))
    db = bp.pos_at(3.0) - bp.pos_at(1.0)  # 0.1..2.1 s into the plan: 4 + 0.25 (4.41 - 0.01) = 5.1 m
    np.testing.assert_allclose(db, [5.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(got.state.x_h[0:2], X0[0:2] + [3.0, -1.0] - db, atol=1e-12)
    assert got.state.x_h[8] == pytest.approx(2.0 + 0.5 * 2.1) and got.state.x_h[9] == pytest.approx(0.0)
    assert got.state.h == pytest.approx(4.0)  # 6 m minus the drone's own 2 m descent
    assert got.other_reliable and got.rel_sigma_m == pytest.approx(0.02 + DR_SIGMA_RATE * 2.0)
    assert ctrl.step(got.state).ok
    # beyond the hold the stale estimate goes to the supervisor untouched (it aborts)
    late = SupervisorInput(4.5, st, 4.5, False, np.inf, other_age_s=3.5)
    assert ctrl.before_step(4.5, late, _Out([104.0, 49.0, 4.0])) is late
    assert isinstance(ctrl.outbox(4.5)[0], PlanCancel)  # no controller step this sample


def test_commloss_break_distributed_lands_centralized_aborts():
    """One seed of quad-boat-commloss-2.5s (thesis Fig 6.13) in the closed-loop simulator."""
    from tools.sim.engine import run_landing
    from tools.sim.scenarios import SCENARIOS
    sc = SCENARIOS["quad-boat-commloss-2.5s"]
    d = run_landing(sc, "dmpc", seed=1, record=False)
    c = run_landing(sc, "mpc", seed=1, record=False)
    assert d.link_stats["lost_outage"] > 20  # the break happened (both directions silent)
    assert d.landed and d.aborts == 0 and d.violation <= 0.05 and d.touchdown_err < 0.3
    # the centralized controller's boat gets no commands and the drone's estimate of the boat is
    # extrapolated: the supervisor aborts the landing (stale data / relative-position sigma)
    assert c.aborts >= 1 and not c.first_attempt


def test_commloss_break_with_stopping_boat_centralized_hold_violates():
    """The thesis' boat (no commands: throttle cut) with the centralized MPC flown through the
    break on its own prediction of the boat (Fig 6.13a) and the distributed one (Fig 6.13b)."""
    from tools.sim.engine import VIOLATION_TOL_M, run_landing
    from tools.sim.scenarios import SCENARIOS
    sc = SCENARIOS["quad-boat-commloss-2.5s-stop"]
    h = run_landing(sc, "mpc-hold", seed=1, record=False)
    d = run_landing(sc, "dmpc", seed=1, record=False)
    # measured: 0.77 m deep inside the danger zone 7.1 s into the landing (the boat fell behind
    # the drone that descended expecting it to keep up), then an abort
    assert h.violation > VIOLATION_TOL_M and 4.0 <= h.violation_at[0] <= 9.0
    assert h.aborts >= 1
    assert d.landed and d.aborts == 0 and d.violation <= VIOLATION_TOL_M


def test_centralized_boat_prediction_as_plan():
    from types import SimpleNamespace

    from tools.sim.central_hold import predicted_boat_plan
    N, dt = SETUP.N, SETUP.dt
    X = np.zeros((N + 1, 10))
    X[:, 8] = 2.0 + 0.1 * np.arange(N + 1)  # speeding up by 1 m/s^2
    X[:, 9] = math.pi / 2  # heading north (dchi from psi0 = 0)
    U = np.tile([3.0, 0.2, 2.5, 0.1], (N, 1))
    p = predicted_boat_plan(4.0, SETUP, SimpleNamespace(horizontal=SimpleNamespace(x_pred=X, u_pred=U)))
    k = np.arange(N + 1) * dt
    np.testing.assert_allclose(p.pos[:, 1], 2.0 * k + 0.5 * k**2, atol=1e-9)  # exact for linear speed
    np.testing.assert_allclose(p.pos[:, 0], 0.0, atol=1e-9)
    np.testing.assert_allclose(p.vel[:, 1], X[:, 8])
    assert p.t0 == 4.0 and p.sender == "boat" and np.array_equal(p.u, U[:, 2:4])
