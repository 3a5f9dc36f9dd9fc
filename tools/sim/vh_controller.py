"""Variable-horizon landing controller for the simulator: the horizontal VH-MPC of
control.vhmpc (rendezvous terminal set, outer horizon search of Fig 5.4) in place
of the fixed-horizon horizontal MPC of Algorithm 2, with the same vertical MPC,
attitude correction and motor cut-off, and the fixed controller's LQR hand-over
HANDOVER_N samples before the rendezvous.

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
from control.quadboat.vhmpc import quadboat_vh, quadboat_vh_config
from control.results import MPCResult, Status
from control.vhmpc.outer import SOLVER_ERROR, VHConfig, initial_horizon, lqr_extend

VH_T_MAX = 1e9    # s; see tools.sim.controllers.SETTINGS (no wall-clock limits in the simulator)
V_CLOSE_MAX = 6.0  # m/s, relative closing speed used for the first horizon guess
# The first guess is the time-optimal rendezvous time itself (no margin): with the horizon weight of
# quadboat_horizon_weight the optimal plan is near time-optimal (measured: optimum 51 for a guess of
# 53, where the 1.3 margin's 69 took a 12-candidate search).
GUESS_MARGIN = 1.0
# Hand-over to the LQR this many samples before the rendezvous (once its input is inside the limits):
# the last second is the LQR's smooth approach instead of the plan's braking at the attitude limit.
HANDOVER_N = 10
# The rendezvous set: a tight one (the touchdown error budget is 0.3 m and the descent follows the
# plan), kept on the drone's side of the deck (VHLandingController._near_side_box).
POS_TOL = 0.05  # m, half-width on dx, dy
VEL_TOL = 0.05  # m/s, on the relative velocity


class VHLandingController:
    def __init__(self, setup: QuadBoatSetup, cfg: VHConfig | None = None):
        self.setup = setup
        self.base = QuadBoatLandingController(setup)  # vertical MPC, LQR hand-over, limits
        self.vertical = self.base.vertical
        # t_first too: a cold start's budget is wall-clock as well (a first run on a new machine
        # compiles the numba kernels inside it and aborted on 'time limit reached')
        cfg = cfg or quadboat_vh_config(setup, t_max=VH_T_MAX, t_first=VH_T_MAX)
        self.vh = quadboat_vh(setup, cfg, pos_tol=POS_TOL, vel_tol=VEL_TOL, approach_bound=True)
        self.a_max = G * np.tan(setup.attitude_limit)
        self.last_N = 0
        self._handed_over = False  # flying the hand-over LQR after the rendezvous
        self._box = tuple(np.array(b, float) for b in self.vh.mpc.terminal_bounds)  # symmetric rendezvous box
        self._box_now = self._box
        self._g_now = (self.vh.g_lb, self.vh.g_ub)  # state-row bounds now (the approach rows free)

    def reset(self) -> None:
        self.vh.mpc.reset()
        self.base._observer_started = False
        self._handed_over = False

    def horizon_of(self, step) -> float:
        return float(step.horizontal.extra.get("N", np.nan)) if step is not None and step.horizontal is not None \
            else np.nan

    def command_within_limits(self, cmd) -> bool:
        return self.base.command_within_limits(cmd)

    def _tail(self, X, U, n):
        """Extend the plan to n inputs with the hand-over LQR u = u_s - K (x - x_s): what the
        controller flies after the rendezvous (the VH problem's own gain, with its token
        position weight, would let the tail drift off the deck)."""
        return lqr_extend(X, U, n, self.vh.A, self.vh.B, self.base.horizontal.lqr.K, self.vh.xs, self.vh.us)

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
        mpc = self.vh.mpc
        # Rendezvous reached (or N_min samples away): the fixed controller's LQR hand-over
        # (Algorithm 2) while its input is inside the limits. Past the rendezvous the VH problem
        # only asks to stay in the set (token position weight), so its N_min plans let the drone
        # wander to the set's edge during the descent (touchdown errors up to 0.11 m in 20 runs
        # against 0.04 m with the LQR's position weight), and each still costs a QP.
        near = self._handed_over or (mpc.N_prev is not None and mpc.N_prev <= HANDOVER_N)
        if near or hz.in_terminal_set(x_h, self.base.r):
            hres = hz.lqr_command(x_h, self.base.r)
            self._handed_over = hres.ok
            if hres.ok:
                mpc.reset()
                hres.extra["N"] = 0
                return self._finish(state, heave, heave_rate, hres, t0, used_lqr=True)
        rel_v = x_h[2:4] - x_h[8] * np.array([np.cos(x_h[9]), np.sin(x_h[9])])
        dist = float(np.hypot(x_h[0], x_h[1]))
        closing = float(-(x_h[0] * rel_v[0] + x_h[1] * rel_v[1]) / max(dist, 1e-6))
        guess = initial_horizon(dist, closing, self.a_max, V_CLOSE_MAX, s.dt, GUESS_MARGIN,
                                N_max=self.vh.mpc.cfg.N_max)
        self._near_side_box(x_h)
        res = self.vh.mpc.step(x_h, N_guess=guess)
        # an unfinished search may still bring a plan: towards the set, as close as its horizon allows
        if not res.ok and res.u0 is None:
            st = {"primal infeasible": Status.INFEASIBLE, SOLVER_ERROR: Status.SOLVER_ERROR}.get(res.status,
                                                                                                Status.MAX_ITER)
            hres = MPCResult(st, None, None, None, res.seconds, message=f"VH-MPC: {res.status}",
                             extra={"N": np.nan, "trials": len(res.trials)})
            return LandingStep(st, None, hres, None, False, time.perf_counter() - t0, "horizontal VH-MPC: " + res.status)
        self.last_N = res.N
        X, U = self._tail(res.X, res.U, s.N)
        u = np.clip(U[0], hz.cfg.u_lb, hz.cfg.u_ub)  # ADMM tolerance can leave 1e-4 outside the box
        hres = MPCResult(Status.SOLVED, u, X, U, res.seconds, iterations=sum(t.iterations for t in res.trials),
                         extra={"N": res.N, "trials": len(res.trials), "reaches_set": res.ok})
        return self._finish(state, heave, heave_rate, hres, t0)

    def _near_side_box(self, x_h):
        """Keep the rendezvous box on the drone's side of the deck along dx and dy (the same width,
        ending at the deck centre) while the drone is outside it, and every stage of the plan on
        that side too (the soft approach rows of quadboat_vh). With the symmetric box the near
        time-optimal plan brakes as late as it can and stops on the far edge: a planned overshoot
        of POS_TOL, plus the estimation error at the end of a fast approach. The box alone bounds
        the last stage only: approaching diagonally, a plan could reach the box in dx while dy
        was still closing, swinging past the deck in dx and back (seed 1 k 177 of quad-boat: the
        LQR took over at dx = -0.05 m still moving and ran 0.097 m past the deck)."""
        lo, hi = (b.copy() for b in self._box)
        g_lb, g_ub = self.vh.g_lb.copy(), self.vh.g_ub.copy()
        for i, row in zip((0, 1), self.vh.approach_rows):
            c, w = 0.5 * (lo[i] + hi[i]), hi[i] - lo[i]
            if x_h[i] > hi[i]:
                lo[i], hi[i] = c, c + w
                g_lb[row] = c
            elif x_h[i] < lo[i]:
                lo[i], hi[i] = c - w, c
                g_ub[row] = c
        if not (np.array_equal(lo, self._box_now[0]) and np.array_equal(hi, self._box_now[1])):
            self.vh.mpc.set_terminal_bounds(lo, hi)
            self._box_now = (lo, hi)
        if not (np.array_equal(g_lb, self._g_now[0]) and np.array_equal(g_ub, self._g_now[1])):
            self.vh.mpc.set_state_bounds(g_lb, g_ub)
            self._g_now = (g_lb, g_ub)

    def _finish(self, state, heave, heave_rate, hres, t0, used_lqr: bool = False) -> LandingStep:
        """The vertical MPC on the horizontal plan hres, and the command."""
        X = hres.x_pred
        vres = self.vertical.solve([state.h, state.vz], X[:, 0], X[:, 1], heave, heave_rate)
        if not vres.ok:
            return LandingStep(vres.status, None, hres, vres, used_lqr, time.perf_counter() - t0,
                               "vertical: " + vres.message)
        cmd = compose_command(self.setup, state, hres.command, float(vres.command[0]))
        return LandingStep(Status.LQR if used_lqr else Status.SOLVED, cmd, hres, vres, used_lqr,
                           time.perf_counter() - t0)
