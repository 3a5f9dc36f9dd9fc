"""The centralized MPC of Algorithm 5 flown through a link break the way the thesis
experiment of Fig 6.13 did: the drone keeps solving the joint problem and assumes
the boat follows the boat half of its last plan (dead-reckoning the relative state
exactly as the distributed controller does, tools.sim.dmpc_controller.DeadReckoner),
while its boat commands are lost on the link. The boat has no planner of its own:
it applies the commands it receives and, without any for 0.5 s, returns to its
nominal course and speed (tools.sim.engine's boat rule).

This is the comparison controller for the comm-loss proof only ('mpc-hold'); the
production centralized controller 'mpc' leaves a link break to the supervisor,
which replays the last plan for m samples and then aborts (thesis 6.2.1).
"""
from __future__ import annotations

import math

import numpy as np

from control.quadboat.controller import LandingStep, QuadBoatLandingController, QuadBoatSetup, QuadBoatState
from control.quadboat.dmpc import PlanStore, SharedPlan

from tools.sim.dmpc_controller import PLAN_HOLD_S, DeadReckoner


class FollowerBoat:
    """The boat of the centralized scheme: nothing to plan, no messages of its own."""

    def receive(self, t: float, msg) -> None:
        raise ValueError(f"centralized boat: unexpected plan message {type(msg).__name__}")

    def step(self, t: float, boat) -> tuple[None, list]:
        return None, []


def predicted_boat_plan(t: float, setup: QuadBoatSetup, step: LandingStep) -> SharedPlan:
    """The boat half of a centralized plan (reduced states v_usv, dchi at 8, 9) as positions
    from the boat's position at t (trapezoidal integration of the planned velocity)."""
    X, U = step.horizontal.x_pred, step.horizontal.u_pred
    chi = setup.psi0 + X[:, 9]
    vel = np.column_stack([X[:, 8] * np.cos(chi), X[:, 8] * np.sin(chi)])
    pos = np.vstack([np.zeros(2), np.cumsum(0.5 * setup.dt * (vel[1:] + vel[:-1]), axis=0)])
    return SharedPlan("boat", float(t), setup.dt, pos, vel, U[:, 2:4].copy())


class CentralHoldController(QuadBoatLandingController):
    def __init__(self, setup: QuadBoatSetup, hold_s: float = PLAN_HOLD_S):
        super().__init__(setup)
        self.boat_node = FollowerBoat()
        self.boat_plans = PlanStore()  # the drone's own prediction of the boat
        self.dr = DeadReckoner(setup.psi0, hold_s)
        self._t: float | None = None

    def receive(self, t: float, msg) -> None:
        raise ValueError(f"centralized drone: unexpected plan message {type(msg).__name__}")

    def before_step(self, t: float, inp, ekf_out):
        self._t = float(t)
        return self.dr.apply(t, inp, ekf_out, self.boat_plans)

    def outbox(self, t: float) -> list:
        return []  # the boat's commands go over the link through the supervisor as for 'mpc'

    def step(self, state: QuadBoatState, heave=None, heave_rate=None, warm: bool = True) -> LandingStep:
        out = super().step(state, heave, heave_rate, warm)
        if out.ok and out.horizontal is not None and out.horizontal.x_pred is not None and self._t is not None \
                and math.isfinite(self._t):
            self.boat_plans.put(predicted_boat_plan(self._t, self.setup, out))
        return out
