"""Distributed landing controller for the simulator (thesis 6.6, Algorithms 6 and 7):
the drone half (DistributedLandingController: drone horizontal problem 6.3 against
the boat's last shared plan, vertical MPC 6.2 on the predicted distance, attitude
correction, motor cut-off) and the boat half (BoatNode: boat horizontal problem 6.3
against the drone's last shared plan). Plans travel over the engine's link (delay,
loss, outages) as control.quadboat.dmpc.SharedPlan messages.

Same step() interface as control.quadboat.controller.QuadBoatLandingController for the
supervisor; the engine additionally calls before_step / outbox / receive on the
drone half and receive / step on ``boat_node`` (tools.sim.engine).

Link loss (the point of the distributed controller, Fig 6.13): each half keeps
acting on the other's last plan, shifted by the elapsed time and extrapolated
beyond its end, for up to ``hold_s``. On the drone the relative state is then
dead-reckoned: the boat moves along its last plan, the drone along its own
navigation solution (IMU + own GNSS, which need no link), both from the last
relative estimate made with link data. Beyond ``hold_s`` the drone hands the
EKF's (stale) estimate to the supervisor, which aborts as for any controller.
"""
from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, replace

import numpy as np

from control.inputs import BOAT_NAV, check_quad_state, check_values
from control.mpc.linear_model import c2d_zoh
from control.mpc.vertical import VerticalConfig, VerticalMPC
from control.quadboat.controller import (LandingCommand, LandingStep, QuadBoatSetup, QuadBoatState,
                                         YAW_RATE_LIMIT, checked_step, compose_command, motor_cutoff_step)
from control.quadboat.dmpc import (BoatHorizontalMPC, DroneHorizontalMPC, PlanStore, SharedPlan, boat_plan,
                                   constant_velocity_plan, drone_plan)
from control.quadboat.model import quad_vertical_continuous
from control.results import MPCResult, Status

PLAN_HOLD_S = 3.0      # s a node acts on the other's last plan (thesis break: 2.5 s; plan horizon 5 s)
FRESH_AGE_S = 0.25     # s: link data this recent counts as fresh (10 Hz GNSS: 0.1 s, 0.2 s with one packet
                       # lost); later the filter has extrapolated the boat and its sigma has grown
DR_SIGMA_RATE = 0.03   # m/s: growth of the relative-position 1-sigma while dead-reckoning (assumed
                       # boat plan-tracking error plus own-navigation drift; measured in the 2.5 s break, 6 runs:
                       # <= 0.1 m after 2.4 s, vs 0.19-0.43 m for the EKF extrapolation)


@dataclass(frozen=True)
class PlanCancel:
    """Drone -> boat: no landing plan this sample (supervisor aborting/holding/landed); the boat
    drops the drone's plan and follows the drone's commands (or its nominal course)."""

    t: float


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class DeadReckoner:
    """The drone's relative state while link data is missing: the boat moves along its last
    plan, the drone along its own navigation solution, both from the last relative estimate
    made with fresh link data (the anchor). For at most hold_s after the anchor."""

    def __init__(self, psi0: float, hold_s: float = PLAN_HOLD_S):
        self.psi0, self.hold_s = float(psi0), float(hold_s)
        self._anchor = None
        self.counts: Counter = Counter()

    def apply(self, t: float, inp, ekf_out, plans: PlanStore):
        """inp unchanged when the link data is fresh (it becomes the anchor) or when no
        dead-reckoning is possible (no plan / anchor, or older than hold_s); else a copy with
        the dead-reckoned state, other_reliable True, other_age_s 0 and a grown rel_sigma_m."""
        st = inp.state
        x = np.asarray(st.x_h, float)
        dpos = np.asarray(ekf_out.drone.pos, float)
        if check_quad_state(st) or not np.all(np.isfinite(dpos)):
            self.counts["refused_input"] += 1  # never an anchor: it would carry the fault on for hold_s
            return inp
        if inp.other_reliable and inp.other_age_s <= FRESH_AGE_S and math.isfinite(inp.rel_sigma_m):
            self._anchor = (float(t), x[0:2].copy(), dpos.copy(), float(st.h), float(inp.rel_sigma_m))
            return inp
        bp = plans.plan
        if (self._anchor is None or bp is None or not plans.valid(t, self.hold_s)
                or t - self._anchor[0] > self.hold_s):
            self.counts["stale_no_plan"] += 1
            return inp
        ta, rel_a, dpos_a, h_a, sig_a = self._anchor
        xn = x.copy()
        xn[0:2] = rel_a + (dpos[0:2] - dpos_a[0:2]) - (bp.pos_at(t) - bp.pos_at(ta))
        vb = bp.vel_at(t)
        xn[8], xn[9] = math.hypot(vb[0], vb[1]), _wrap(math.atan2(vb[1], vb[0]) - self.psi0)
        # height above the mean deck level: that level is fixed in the world, so the drone's
        # own vertical displacement carries it (the EKF's boat height extrapolates the heave)
        h = h_a + float(dpos[2] - dpos_a[2])
        self.counts["dead_reckoned"] += 1
        return replace(inp, state=replace(st, x_h=xn, h=h), other_reliable=True, other_age_s=0.0,
                       rel_sigma_m=sig_a + DR_SIGMA_RATE * (t - ta))


class BoatNode:
    """Algorithm 7 on the boat. step(t, boat) with the boat's own navigation state
    [x, y (m, ENU), v (m/s), chi (rad)] returns (input [v_cmd, chi_cmd] or None, plans to send)."""

    def __init__(self, setup: QuadBoatSetup, hold_s: float = PLAN_HOLD_S):
        self.setup, self.hold_s = setup, float(hold_s)
        self.mpc = BoatHorizontalMPC(setup)
        self.plans = PlanStore()
        self._hist_t: list[float] = []
        self._hist_p: list[np.ndarray] = []
        self.solve_ms: list[float] = []
        self.counts: Counter = Counter()

    def receive(self, t: float, msg) -> None:
        if isinstance(msg, SharedPlan):
            self.plans.put(msg)
        elif isinstance(msg, PlanCancel):
            if self.plans.plan is not None and msg.t >= self.plans.plan.t0:
                self.plans.clear()
                self.counts["cancelled"] += 1
        else:
            raise ValueError(f"BoatNode.receive: unexpected message {type(msg).__name__}")

    def _own_pos(self, t: float) -> np.ndarray:
        ts = np.asarray(self._hist_t)
        P = np.asarray(self._hist_p)
        return np.array([np.interp(t, ts, P[:, 0]), np.interp(t, ts, P[:, 1])])

    def step(self, t: float, boat) -> tuple[np.ndarray | None, list]:
        s = self.setup
        why = check_values("boat", boat, BOAT_NAV) or ("" if math.isfinite(t) else f"t = {t}")
        if why:
            # the boat's fallback, as for a failed solve (engine rule); the history is kept clean
            self.counts["refused_input"] += 1
            return None, []
        boat = np.asarray(boat, float)
        self._hist_t.append(float(t))
        self._hist_p.append(boat[0:2].copy())
        keep = self.hold_s + 1.0  # the oldest plan used starts at most hold_s ago
        while self._hist_t[0] < t - keep:
            self._hist_t.pop(0), self._hist_p.pop(0)
        if not self.plans.valid(t, self.hold_s):
            self.counts["idle"] += 1
            return None, []
        p = self.plans.plan
        if p.t0 < self._hist_t[0] - 1e-9:
            self.counts["no_history"] += 1
            return None, []
        target = BoatHorizontalMPC.target(p, t, self.mpc.N, self._own_pos(t) - self._own_pos(p.t0))
        x0 = np.array([0.0, 0.0, boat[2], _wrap(boat[3] - s.psi0)])
        res = self.mpc.solve(x0, target)
        self.solve_ms.append(1e3 * res.solve_time)
        if not res.ok:
            # the boat's fallback is the drone's commands / its nominal course (engine rule)
            self.counts["failed_" + res.status.value] += 1
            return None, []
        self.counts["solved"] += 1
        if p.age(t) > FRESH_AGE_S + s.dt:
            self.counts["on_old_plan"] += 1
        u = np.array([res.command[0], s.psi0 + res.command[1]])
        return u, [boat_plan(t, s.dt, res, self.mpc)]


class DistributedLandingController:
    """Algorithm 6 on the drone (the supervisor drives it like QuadBoatLandingController)."""

    def __init__(self, setup: QuadBoatSetup, hold_s: float = PLAN_HOLD_S):
        self.setup = s = setup
        self.hold_s = float(hold_s)
        self.drone = DroneHorizontalMPC(setup)
        v_model = c2d_zoh(quad_vertical_continuous(s.quad), s.dt)
        self.vertical = VerticalMPC(VerticalConfig(N=s.N, zone=s.zone, b1_scaling=s.b1_scaling,
                                                   settings=s.settings), v_model.A, v_model.B)
        self.boat_plans = PlanStore()
        self.boat_node = BoatNode(setup, hold_s)
        self._t: float | None = None
        self._plan_out: SharedPlan | None = None
        self.dr = DeadReckoner(setup.psi0, hold_s)
        self.counts: Counter = Counter()

    # ------------------------------------------------------------ engine hooks
    def receive(self, t: float, msg) -> None:
        if not isinstance(msg, SharedPlan):
            raise ValueError(f"DistributedLandingController.receive: unexpected message {type(msg).__name__}")
        self.boat_plans.put(msg)

    def before_step(self, t: float, inp, ekf_out):
        """Remember the time; while link data is missing but the boat's plan is recent enough,
        replace the relative state by its dead-reckoned value (module docstring)."""
        self._t = float(t)
        self._plan_out = None
        return self.dr.apply(t, inp, ekf_out, self.boat_plans)

    def outbox(self, t: float) -> list:
        """The plan made this sample, else a cancel (the supervisor did not run the controller)."""
        return [self._plan_out] if self._plan_out is not None else [PlanCancel(float(t))]

    # ------------------------------------------------------------ controller
    def reset(self) -> None:
        self.drone.reset()
        self.vertical.mpc.reset_warm_start()

    def horizon_of(self, step) -> float:
        return float(self.setup.N)

    def step(self, state: QuadBoatState, heave=None, heave_rate=None, warm: bool = True) -> LandingStep:
        """As QuadBoatLandingController.step (inputs checked by control.inputs first)."""
        return checked_step(self._step, state, heave, heave_rate, self.setup.N + 1, warm)

    def _boat_plan(self, t: float, x_h: np.ndarray) -> SharedPlan:
        if self.boat_plans.valid(t, self.hold_s):
            return self.boat_plans.plan
        # before the first boat plan (or after a long silence): the boat keeps its velocity
        self.counts["boat_constant_velocity"] += 1
        chi = self.setup.psi0 + x_h[9]
        v = x_h[8] * np.array([math.cos(chi), math.sin(chi)])
        return constant_velocity_plan("boat", t, self.setup.dt, self.setup.N, [0.0, 0.0], v, [x_h[8], x_h[9]])

    def _step(self, state: QuadBoatState, heave, heave_rate, warm: bool) -> LandingStep:
        if self._t is None:
            raise ValueError("DistributedLandingController.step: before_step(t, ...) was not called")
        s, t, N = self.setup, self._t, self.setup.N
        t0 = time.perf_counter()
        x_h = np.asarray(state.x_h, float)
        cut = motor_cutoff_step(s, state, heave, self.vertical.cfg.h_cut, t0)
        if cut is not None:
            return cut
        bp = self._boat_plan(t, x_h)
        target = DroneHorizontalMPC.target(bp, t, N)
        dres = self.drone.solve(x_h[0:8], target, warm=warm)
        if not dres.ok:
            return LandingStep(dres.status, None, dres, None, False, time.perf_counter() - t0,
                               "horizontal (drone): " + dres.message)
        rel = dres.x_pred[:, 0:2] - target  # predicted distance d* (Algorithm 6)
        vres = self.vertical.solve([state.h, state.vz], rel[:, 0], rel[:, 1], heave, heave_rate, warm=warm)
        if not vres.ok:
            return LandingStep(vres.status, None, dres, vres, False, time.perf_counter() - t0,
                               "vertical: " + vres.message)
        # the joint plan in the centralized layout (supervisor replay, reports): the boat part
        # is what the drone expects from the boat's last plan
        tk = t + s.dt * np.arange(N + 1)
        vb = bp.vel_at(tk)
        ub = np.array([bp.u_at(tk_) for tk_ in tk[:N]])
        X = np.column_stack([rel, dres.x_pred[:, 2:8], np.hypot(vb[:, 0], vb[:, 1]),
                             np.arctan2(vb[:, 1], vb[:, 0]) - s.psi0])
        U = np.hstack([dres.u_pred, ub])
        hres = MPCResult(dres.status, U[0].copy(), X, U, dres.solve_time, dres.iterations, dres.solver_status,
                         dres.max_slack, dres.bound_violation, extra={"boat_plan_age_s": bp.age(t)})
        cmd = compose_command(s, state, U[0], float(vres.command[0]))
        self._plan_out = drone_plan(t, s.dt, dres)
        return LandingStep(Status.SOLVED, cmd, hres, vres, False, time.perf_counter() - t0)

    def command_within_limits(self, cmd: LandingCommand) -> bool:
        s = self.setup
        a = s.attitude_limit + 1e-12
        vc = self.vertical.cfg
        return (abs(cmd.phi) <= a and abs(cmd.theta) <= a and abs(cmd.psidot) <= YAW_RATE_LIMIT + 1e-12
                and vc.u_min - 1e-12 <= cmd.vz <= vc.u_max + 1e-12)
