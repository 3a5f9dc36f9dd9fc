"""Variable-horizon landing controller for the simulator: the horizontal VH-MPC of
control.vhmpc (rendezvous terminal set, outer horizon search of Fig 5.4) in place
of the fixed-horizon horizontal MPC of Algorithm 2, with the same vertical MPC,
attitude correction, LQR hand-over inside the terminal set and motor cut-off.

Same step() interface as control.quadboat.controller.QuadBoatLandingController, so the
supervisor drives either. Lives in tools/sim because control.vhmpc (issue 8)
provides the horizontal problem only; the vertical horizon stays fixed at
setup.N (the horizontal plan is extended past its horizon by the LQR tail)."""
from __future__ import annotations

import time

import numpy as np

from control.quadboat.controller import (LandingStep, QuadBoatLandingController, QuadBoatSetup, checked_step,
                                         compose_command, motor_cutoff_step)
from control.quadboat.model import G
from control.quadboat.vhmpc import quadboat_vh
from control.results import MPCResult, Status
from control.vhmpc.outer import VHConfig, initial_horizon

VH_T_MAX = 1e9    # s; see tools.sim.controllers.SETTINGS (no wall-clock limits in the simulator)
V_CLOSE_MAX = 6.0  # m/s, relative closing speed used for the first horizon guess
POS_TOL = 0.1   # m, terminal set half-width on dx, dy
VEL_TOL = 0.2   # m/s, on the relative velocity


class VHLandingController:
    def __init__(self, setup: QuadBoatSetup, cfg: VHConfig | None = None):
        self.setup = setup
        self.base = QuadBoatLandingController(setup)  # vertical MPC, LQR hand-over, limits
        self.vertical = self.base.vertical
        # a tight rendezvous set: the touchdown error budget is 0.3 m and the descent follows the plan
        # t_first too: a cold start's budget is wall-clock as well (a first run on a new machine
        # compiles the numba kernels inside it and aborted on 'time limit reached')
        self.vh = quadboat_vh(setup, cfg or VHConfig(N_max=200, t_max=VH_T_MAX, t_first=VH_T_MAX), pos_tol=POS_TOL,
                              vel_tol=VEL_TOL)
        self.a_max = G * np.tan(setup.attitude_limit)
        self.last_N = 0

    def reset(self) -> None:
        self.vh.mpc.reset()
        self.base._observer_started = False

    def horizon_of(self, step) -> float:
        return float(step.horizontal.extra.get("N", np.nan)) if step is not None and step.horizontal is not None \
            else np.nan

    def command_within_limits(self, cmd) -> bool:
        return self.base.command_within_limits(cmd)

    def _tail(self, X, U, n):
        """Extend the plan to n inputs with the LQR tail u = u_s - K (x - x_s)."""
        A, B, K, xs, us = self.vh.A, self.vh.B, self.vh.mpc.K, self.vh.xs, self.vh.us
        X, U = list(X), list(U)
        while len(U) < n:
            u = us - K @ (X[-1] - xs)
            U.append(u)
            X.append(A @ X[-1] + B @ u)
        return np.array(X[: n + 1]), np.array(U[:n])

    def step(self, state, heave=None, heave_rate=None, warm: bool = True) -> LandingStep:
        """As QuadBoatLandingController.step (inputs checked by control.inputs first)."""
        return checked_step(self._step, state, heave, heave_rate, self.setup.N + 1)

    def _step(self, state, heave, heave_rate) -> LandingStep:
        s = self.setup
        t0 = time.perf_counter()
        x_h = np.asarray(state.x_h, float)
        cut = motor_cutoff_step(s, state, heave, self.vertical.cfg.h_cut, t0)
        if cut is not None:
            return cut
        hz = self.base.horizontal
        if hz.in_terminal_set(x_h, self.base.r):
            # rendezvous reached: the fixed controller's LQR hand-over (Algorithm 2)
            step = self.base.step(state, heave, heave_rate)
            if step.horizontal is not None:
                step.horizontal.extra["N"] = 0
            step.solve_time = time.perf_counter() - t0
            self.vh.mpc.reset()
            return step
        rel_v = x_h[2:4] - x_h[8] * np.array([np.cos(x_h[9]), np.sin(x_h[9])])
        dist = float(np.hypot(x_h[0], x_h[1]))
        closing = float(-(x_h[0] * rel_v[0] + x_h[1] * rel_v[1]) / max(dist, 1e-6))
        guess = initial_horizon(dist, closing, self.a_max, V_CLOSE_MAX, s.dt, N_max=self.vh.mpc.cfg.N_max)
        res = self.vh.mpc.step(x_h, N_guess=guess)
        if not res.ok:
            st = Status.INFEASIBLE if res.status == "primal infeasible" else Status.MAX_ITER
            hres = MPCResult(st, None, None, None, res.seconds, message=f"VH-MPC: {res.status}",
                             extra={"N": np.nan, "trials": len(res.trials)})
            return LandingStep(st, None, hres, None, False, time.perf_counter() - t0, "horizontal VH-MPC: " + res.status)
        self.last_N = res.N
        X, U = self._tail(res.X, res.U, s.N)
        u = np.clip(U[0], hz.cfg.u_lb, hz.cfg.u_ub)  # ADMM tolerance can leave 1e-4 outside the box
        hres = MPCResult(Status.SOLVED, u, X, U, res.seconds, iterations=sum(t.iterations for t in res.trials),
                         extra={"N": res.N, "trials": len(res.trials)})
        vres = self.vertical.solve([state.h, state.vz], X[:, 0], X[:, 1], heave, heave_rate)
        if not vres.ok:
            return LandingStep(vres.status, None, hres, vres, False, time.perf_counter() - t0,
                               "vertical: " + vres.message)
        cmd = compose_command(s, state, u, float(vres.command[0]))
        return LandingStep(Status.SOLVED, cmd, hres, vres, False, time.perf_counter() - t0)
