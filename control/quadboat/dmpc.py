"""Distributed horizontal MPC of thesis 6.6 (problem 6.3, Algorithms 6 and 7) for the
quadcopter/boat: each vehicle solves for its own inputs only, with the other
vehicle's last shared predicted trajectory as the rendezvous target.

The cost is the centralized horizontal cost of control.quadboat.controller (weights of B.2)
split by vehicle: the only coupling term, |p_drone - p_boat|^2_Qp, appears in both
problems, every other term in the problem of the vehicle it belongs to. A fixed
point of the plan exchange (each node optimal against the other's plan) then
satisfies the centralized KKT conditions, i.e. it is the centralized solution
(block coordinate descent on a convex QP with separable constraints). The
terminal weight is the stage weight in both halves: the centralized Riccati
weight couples the vehicles in every state and has no such split.

Frames: horizontal ENU axes, metres, with the origin at the boat's position at
the time a plan is made ("F(t)"). A drone plan holds drone positions relative
to the boat at its t0, a boat plan the boat's displacement from its own t0
position (so it starts at 0). Each node re-expresses the other's plan in its
own F(t) (see DroneHorizontalMPC.target / BoatHorizontalMPC.target). Times in
seconds, velocities m/s, angles rad (boat course as the offset from psi0).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from control.inputs import check_finite, check_plan_arrays
from control.mpc.linear_model import c2d_zoh
from control.mpc.linear_mpc import LinearMPC
from control.mpc.target import steady_state_target
from control.quadboat.controller import QuadBoatSetup, quadboat_horizontal_config
from control.quadboat.model import (boat_continuous, quad_horizontal_continuous,
                                    quadboat_horizontal_continuous, quadboat_horizontal_reduced)
from control.results import MPCResult, Status

# index maps into the centralized reduced state [dx, dy, vx, vy, phi, theta, w1, w2, v_usv, dchi]
DRONE_IDX = np.arange(8)
BOAT_IDX = np.array([0, 1, 8, 9])


@dataclass(frozen=True)
class SharedPlan:
    """A predicted trajectory one vehicle sends to the other.

    sender: "drone" or "boat"; t0: time (s) of stage 0; dt: sample time (s);
    pos (N+1, 2): positions (m) in F(t0); vel (N+1, 2): ENU velocities (m/s);
    u (N, nu): the planned inputs (drone [phi, theta] rad; boat [v m/s, dchi rad]).
    """

    sender: str
    t0: float
    dt: float
    pos: np.ndarray
    vel: np.ndarray
    u: np.ndarray

    def __post_init__(self):
        if self.sender not in ("drone", "boat"):
            raise ValueError(f"SharedPlan.sender must be 'drone' or 'boat', got {self.sender!r}")
        if not self.dt > 0:
            raise ValueError(f"SharedPlan.dt must be > 0, got {self.dt}")
        n = self.pos.shape[0]
        if n < 2 or self.pos.shape != (n, 2) or self.vel.shape != (n, 2) or self.u.shape[0] != n - 1:
            raise ValueError(f"SharedPlan: pos/vel must be (N+1, 2) and u (N, nu), got {self.pos.shape}, "
                             f"{self.vel.shape}, {self.u.shape}")
        why = check_plan_arrays(self.pos, self.vel, self.u, self.t0, self.dt)
        if why:
            raise ValueError(f"SharedPlan from the {self.sender} at t0 = {self.t0}: {why}")

    @property
    def N(self) -> int:
        return self.pos.shape[0] - 1

    def _tau(self, t) -> np.ndarray:
        return (np.asarray(t, float) - self.t0) / self.dt

    def pos_at(self, t) -> np.ndarray:
        """Positions (..., 2) at times t: the plan between its samples (linear), and beyond
        its ends extrapolated at the end velocity (the other vehicle is assumed to keep
        its last planned velocity; before t0 its first one)."""
        tau = np.atleast_1d(self._tau(t))
        out = np.empty(tau.shape + (2,))
        lo, hi = tau < 0, tau > self.N
        mid = ~(lo | hi)
        k = np.clip(np.floor(tau[mid]).astype(int), 0, self.N - 1)
        f = (tau[mid] - k)[:, None]
        out[mid] = (1 - f) * self.pos[k] + f * self.pos[k + 1]
        out[lo] = self.pos[0] + self.vel[0] * (tau[lo, None] * self.dt)
        out[hi] = self.pos[-1] + self.vel[-1] * ((tau[hi, None] - self.N) * self.dt)
        return out if np.ndim(t) else out[0]

    def vel_at(self, t) -> np.ndarray:
        """Velocities (..., 2) at times t (held constant beyond the ends)."""
        tau = np.clip(np.atleast_1d(self._tau(t)), 0.0, self.N)
        k = np.clip(np.floor(tau).astype(int), 0, self.N - 1)
        f = (tau - k)[:, None]
        out = (1 - f) * self.vel[k] + f * self.vel[k + 1]
        return out if np.ndim(t) else out[0]

    def u_at(self, t) -> np.ndarray:
        """The input planned for the sample containing t (last input held beyond the end)."""
        k = int(np.clip(math.floor(float(self._tau(t)) + 1e-9), 0, self.N - 1))
        return self.u[k].copy()

    def window(self, t: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(pos (n+1, 2), vel (n+1, 2)) at t, t+dt, ..., t+n dt: the plan shifted by the
        samples elapsed since t0 and extrapolated beyond its end."""
        tk = t + self.dt * np.arange(n + 1)
        return self.pos_at(tk), self.vel_at(tk)

    def age(self, t: float) -> float:
        return float(t - self.t0)


class PlanStore:
    """The other vehicle's newest plan (by t0; a late, older message never replaces it)."""

    def __init__(self):
        self.plan: SharedPlan | None = None
        self.received = 0
        self.stale_dropped = 0  # messages older than the held plan (out of order on the link)
        self.refused = 0        # messages whose content control.inputs refuses (kept out of the store)
        self.last_refusal = ""

    def put(self, plan: SharedPlan) -> bool:
        """Keep ``plan`` if it is newer than the held one; False (and counted) if it is older or
        its content is not plausible (the arrays of a frozen plan can still be changed)."""
        self.received += 1
        why = check_plan_arrays(plan.pos, plan.vel, plan.u, plan.t0, plan.dt) if isinstance(plan, SharedPlan) else \
            f"not a SharedPlan: {type(plan).__name__}"
        if why:
            self.refused += 1
            self.last_refusal = why
            return False
        if self.plan is not None and plan.t0 <= self.plan.t0:
            self.stale_dropped += 1
            return False
        self.plan = plan
        return True

    def clear(self) -> None:
        self.plan = None

    def valid(self, t: float, hold_s: float) -> bool:
        """A plan is held and is at most hold_s old at time t."""
        return self.plan is not None and -1e-9 <= self.plan.age(t) <= hold_s + 1e-9


def constant_velocity_plan(sender: str, t0: float, dt: float, N: int, pos0, vel0, u0) -> SharedPlan:
    """The assumption before any plan has arrived: the other vehicle keeps its current velocity."""
    pos0, vel0 = np.asarray(pos0, float), np.asarray(vel0, float)
    k = np.arange(N + 1)[:, None]
    return SharedPlan(sender, float(t0), float(dt), pos0 + vel0 * (k * dt), np.broadcast_to(vel0, (N + 1, 2)).copy(),
                      np.broadcast_to(np.asarray(u0, float), (N, len(u0))).copy())


def _split_weights(setup: QuadBoatSetup):
    """Centralized config, its reduced model and steady state (x_s, u_s) for r = [0, 0, v_ref, 0]."""
    cfg = quadboat_horizontal_config(setup)
    full = quadboat_horizontal_continuous(setup.quad, setup.boat, psi0=setup.psi0, v0=setup.v_ref)
    red = quadboat_horizontal_reduced(c2d_zoh(full, setup.dt))
    xs, us = steady_state_target(red.A, red.B, cfg.H, np.array([0.0, 0.0, setup.v_ref, 0.0]))
    return cfg, xs, us


class _Half:
    """One vehicle's part of problem (6.3) on LinearMPC: own dynamics, the other's
    positions as a stage-wise reference of the own position rows."""

    def __init__(self, A, B, idx_x, idx_u, cfg, xs, us, soft_rows):
        self.A, self.B = A, B
        self.N = cfg.N
        Q = np.asarray(cfg.Q, float)[np.ix_(idx_x, idx_x)]
        self.Q, self.R = Q, np.asarray(cfg.R, float)[np.ix_(idx_u, idx_u)]
        self.QN = Q  # see the module docstring: the centralized Riccati weight does not split
        nx = len(idx_x)
        G = np.zeros((len(soft_rows), nx))
        G[np.arange(len(soft_rows)), [r for r, _ in soft_rows]] = 1.0
        cg = np.asarray(cfg.G, float)
        rows = [int(np.flatnonzero(cg[:, c])[0]) for _, c in soft_rows]
        self.g_lb, self.g_ub = np.asarray(cfg.g_lb, float)[rows], np.asarray(cfg.g_ub, float)[rows]
        self.u_lb, self.u_ub = np.asarray(cfg.u_lb, float)[idx_u], np.asarray(cfg.u_ub, float)[idx_u]
        xsc = None if cfg.x_scale is None else np.asarray(cfg.x_scale, float)[idx_x]
        usc = None if cfg.u_scale is None else np.asarray(cfg.u_scale, float)[idx_u]
        self.mpc = LinearMPC(cfg.N, nx, len(idx_u), G, np.ones(len(rows), bool), A != 0, B != 0, cfg.settings,
                             cfg.slack_l1, cfg.slack_l2, x_scale=xsc, u_scale=usc)
        self.xs, self.us = np.asarray(xs, float)[idx_x], np.asarray(us, float)[idx_u]

    def solve(self, x0, other_pos, warm: bool = True) -> MPCResult:
        """x0: own state in F(t); other_pos (N+1, 2): the other vehicle's positions in F(t).
        A non-finite one is refused (Status.INVALID_INPUT) before the solver is touched."""
        why = check_finite("x0", x0, (self.A.shape[0],)) or check_finite("other_pos", other_pos, (self.N + 1, 2))
        if why:
            return MPCResult(Status.INVALID_INPUT, None, None, None, 0.0, message="input refused: " + why)
        other_pos = np.asarray(other_pos, float)
        x_ref = np.broadcast_to(self.xs, (self.N + 1, self.xs.size)).copy()
        x_ref[:, 0:2] = other_pos  # the rendezvous target (the centralized dx, dy -> 0)
        return self.mpc.solve(x0, self.A, self.B, self.Q, self.R, self.QN, x_ref, self.us, None, self.u_lb,
                              self.u_ub, self.g_lb, self.g_ub, warm=warm)

    def reset(self) -> None:
        self.mpc.reset_warm_start()


class DroneHorizontalMPC(_Half):
    """The UAV's problem (6.3): state [px, py, vx, vy, phi, theta, w1, w2] (px, py relative to the
    boat now), inputs [phi_cmd, theta_cmd] (rad); the boat's shared positions are the target."""

    def __init__(self, setup: QuadBoatSetup):
        cfg, xs, us = _split_weights(setup)
        m = c2d_zoh(quad_horizontal_continuous(setup.quad, setup.psi0), setup.dt)
        # soft rows (own state index, centralized state index): vx, vy, phi, theta
        super().__init__(m.A, m.B, DRONE_IDX, np.array([0, 1]), cfg, xs, us, [(2, 2), (3, 3), (4, 4), (5, 5)])

    @staticmethod
    def target(plan: SharedPlan, t: float, N: int) -> np.ndarray:
        """The boat's planned positions at t..t+N dt relative to where it plans to be at t (F(t))."""
        pos, _ = plan.window(t, N)
        return pos - plan.pos_at(t)


class BoatHorizontalMPC(_Half):
    """The USV's problem (6.3): state [px, py, v, dchi] (px, py from its own position now, so 0 at
    stage 0), inputs [v_cmd m/s, dchi_cmd rad]; the drone's shared positions are the target."""

    def __init__(self, setup: QuadBoatSetup):
        cfg, xs, us = _split_weights(setup)
        m = c2d_zoh(boat_continuous(setup.boat, setup.v_ref, setup.psi0), setup.dt)
        super().__init__(m.A, m.B, BOAT_IDX, np.array([2, 3]), cfg, xs, us, [(2, 8)])
        self.psi0 = setup.psi0

    @staticmethod
    def target(plan: SharedPlan, t: float, N: int, own_shift) -> np.ndarray:
        """The drone's planned positions at t..t+N dt in the boat's F(t): own_shift (2,) is the
        boat's own displacement (m) from the plan's t0 to t, from its own navigation."""
        pos, _ = plan.window(t, N)
        return pos - np.asarray(own_shift, float)

    def velocities(self, X: np.ndarray) -> np.ndarray:
        """ENU velocities (N+1, 2) of boat states [.., v, dchi]."""
        chi = self.psi0 + X[:, 3]
        return np.column_stack([X[:, 2] * np.cos(chi), X[:, 2] * np.sin(chi)])


def drone_plan(t0: float, dt: float, res: MPCResult) -> SharedPlan:
    X = res.x_pred
    return SharedPlan("drone", t0, dt, X[:, 0:2].copy(), X[:, 2:4].copy(), res.u_pred.copy())


def boat_plan(t0: float, dt: float, res: MPCResult, boat: BoatHorizontalMPC) -> SharedPlan:
    X = res.x_pred
    return SharedPlan("boat", t0, dt, X[:, 0:2].copy(), boat.velocities(X), res.u_pred.copy())


def exchange_iterations(drone: DroneHorizontalMPC, boat: BoatHorizontalMPC, x_h, t: float, dt: float,
                        n_iter: int, boat_init: SharedPlan | None = None):
    """Plans exchanged n_iter times at one sample without delay (Jacobi: both nodes solve
    against the other's previous plan). x_h: the centralized reduced state
    [dx, dy, vx, vy, phi, theta, w1, w2, v_usv, dchi]. Returns the list of
    (drone MPCResult, boat MPCResult) per iteration; raises RuntimeError on a failed solve."""
    x_h = np.asarray(x_h, float)
    xd, xb = x_h[DRONE_IDX].copy(), np.array([0.0, 0.0, x_h[8], x_h[9]])
    N = drone.N
    bp = boat_init
    if bp is None:
        chi = boat.psi0 + x_h[9]
        v = x_h[8] * np.array([math.cos(chi), math.sin(chi)])
        bp = constant_velocity_plan("boat", t, dt, N, [0.0, 0.0], v, boat.us)
    dp = constant_velocity_plan("drone", t, dt, N, xd[0:2], xd[2:4], drone.us)
    out = []
    for _ in range(n_iter):
        rd = drone.solve(xd, drone.target(bp, t, N))
        rb = boat.solve(xb, boat.target(dp, t, N, [0.0, 0.0]))
        if not (rd.ok and rb.ok):
            raise RuntimeError(f"exchange iteration failed: drone {rd.status.value} {rd.message}, "
                               f"boat {rb.status.value} {rb.message}")
        dp, bp = drone_plan(t, dt, rd), boat_plan(t, dt, rb, boat)
        out.append((rd, rb))
    return out
