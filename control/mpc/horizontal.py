"""Horizontal landing MPC (thesis 4.9): relative position and both vehicles'
horizontal dynamics, steady-state target tracking (4.3), offset-free
disturbance model, Riccati terminal cost and the LQR hand-over of Algorithm 2."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from control.mpc.linear_model import LinearModel
from control.mpc.linear_mpc import LinearMPC, _recursion
from control.mpc.target import SteadyStateTarget
from control.mpc.terminal import TerminalSet, dlqr
from control.mpc.tightening import tightening_margins
from control.qp.osqp_solver import SolverSettings
from control.results import MPCResult, Status


@dataclass
class HorizontalConfig:
    """Weights and limits of the horizontal MPC (units of the model states/inputs).

    G/g_lb/g_ub/soft: state rows G x in [g_lb, g_ub] (soft where ``soft``);
    u_lb/u_ub: hard input box; H: tracked combinations (one per input).
    w_max: optional box bound of an additive state disturbance for constraint
    tightening (2.12-2.14) with the LQR as the candidate feedback.
    """

    N: int
    Q: np.ndarray
    R: np.ndarray
    H: np.ndarray
    G: np.ndarray
    g_lb: np.ndarray
    g_ub: np.ndarray
    soft: np.ndarray
    u_lb: np.ndarray
    u_ub: np.ndarray
    terminal: str = "riccati"  # or "stage" (QN = Q)
    w_max: np.ndarray | None = None
    # Exact-penalty weight: the slacks vanish whenever l1 exceeds the constraint
    # multipliers. The multipliers grow with the tracking error and the horizon:
    # on the benchmark landings (N = 100) the theta-row multipliers of the hard
    # problem reach 7e4 (p99) and 2.5e5 (wind gust beyond the 0.25 rad
    # authority), so on a few transient steps the soft attitude limits are
    # exceeded in the plan (MPCResult.max_slack, up to 0.05 rad there; the
    # input box stays hard). Raising l1 does not help OSQP: the slacks are
    # scaled to a unit of l1 cost 100 (LinearMPC) so l1 no longer sets the
    # dual tolerance, but the multipliers themselves stay that large.
    slack_l1: float = 1e4
    slack_l2: float = 100.0
    settings: SolverSettings = field(default_factory=SolverSettings)
    # Typical magnitudes of the states and inputs in their own units (None: no
    # scaling); OSQP then works in variables of similar size (see OSQPSolver).
    x_scale: np.ndarray | None = None
    u_scale: np.ndarray | None = None


class HorizontalMPC:
    def __init__(self, model: LinearModel, cfg: HorizontalConfig, Bd=None, Cd=None):
        if model.dt is None:
            raise ValueError("HorizontalMPC needs a discrete-time model (use c2d_zoh)")
        self.model, self.cfg = model, cfg
        self.Bd, self.Cd = Bd, Cd
        self.lqr = dlqr(model.A, model.B, np.asarray(cfg.Q, float), np.asarray(cfg.R, float))
        self.QN = self.lqr.P if cfg.terminal == "riccati" else np.asarray(cfg.Q, float)
        self.mpc = LinearMPC(cfg.N, model.nx, model.nu, cfg.G, cfg.soft, model.A != 0, model.B != 0,
                             cfg.settings, cfg.slack_l1, cfg.slack_l2, x_scale=cfg.x_scale,
                             u_scale=cfg.u_scale)
        self._g_lb, self._g_ub = np.asarray(cfg.g_lb, float), np.asarray(cfg.g_ub, float)
        self._u_lb, self._u_ub = np.asarray(cfg.u_lb, float), np.asarray(cfg.u_ub, float)
        if cfg.w_max is not None:
            nu_x, nu_u = tightening_margins(model.A, model.B, -self.lqr.K, cfg.G, cfg.w_max, cfg.N)
            self._g_lb = self._g_lb + nu_x[1:]
            self._g_ub = self._g_ub - nu_x[1:]
            self._u_lb = self._u_lb + nu_u
            self._u_ub = self._u_ub - nu_u
            if np.any(self._g_lb > self._g_ub) or np.any(self._u_lb > self._u_ub):
                raise ValueError("constraint tightening empties the constraint set: disturbance bound too large")
        self._target = SteadyStateTarget(model.A, model.B, cfg.H, Bd, Cd)
        self._terminal = TerminalSet(self.lqr, np.asarray(cfg.G, float), cfg.g_lb, cfg.g_ub, cfg.u_lb, cfg.u_ub)
        self._target_key = None
        self._target_val = None

    @property
    def N(self) -> int:
        return self.cfg.N

    def target(self, r, d=None):
        """(x_s, u_s) of (4.3) for reference r and disturbance estimate d.

        A sample asks twice with the same (r, d) (terminal-set test, then the
        MPC reference): the last answer is kept."""
        if d is not None and self.Bd is None:
            raise ValueError("a disturbance estimate needs the Bd/Cd disturbance model")
        r = np.asarray(r, float)
        key = (r.tobytes(), None if d is None else np.asarray(d, float).tobytes())
        if key != self._target_key:
            self._target_val = self._target(r, d)
            self._target_key = key
        xs, us = self._target_val
        return xs.copy(), us.copy()

    def _c(self, d):
        return None if d is None else self.Bd @ np.asarray(d, float)

    def terminal_level(self, xs, us) -> float:
        return self._terminal.level(xs, us)

    def in_terminal_set(self, x0, r, d=None) -> bool:
        xs, us = self.target(r, d)
        return self._terminal.contains(x0, xs, us)

    def lqr_command(self, x0, r, d=None) -> MPCResult:
        """LQR hand-over: u = u_s - K (x - x_s), with its N-step rollout as the plan."""
        xs, us = self.target(r, d)
        A, B, K = self.model.A, self.model.B, self.lqr.K
        c = np.zeros(self.model.nx) if d is None else self._c(d)
        # closed loop x+ = (A - B K) x + B (u_s + K x_s) + c, then u from the states
        N, nx = self.N, self.model.nx
        Acl = np.broadcast_to(A - B @ K, (N, nx, nx))
        w = np.broadcast_to(B @ (us + K @ xs) + c, (N, nx))
        X = _recursion(np.ascontiguousarray(Acl), np.ascontiguousarray(w), np.asarray(x0, float))
        U = us - (X[:-1] - xs) @ K.T
        viol = float(np.max(np.maximum(self.cfg.u_lb - U[0], U[0] - self.cfg.u_ub), initial=0.0))
        if viol > 1e-9:
            return MPCResult(Status.BOUND_VIOLATION, None, X, U, 0.0, bound_violation=viol,
                             message="LQR input outside its limits (state not in the terminal set)")
        self.mpc.seed_warm_start(X, U)
        return MPCResult(Status.LQR, U[0].copy(), X, U, 0.0, extra={"xs": xs, "us": us})

    def solve(self, x0, r, d=None, warm: bool = True) -> MPCResult:
        xs, us = self.target(r, d)
        res = self.mpc.solve(x0, self.model.A, self.model.B, self.cfg.Q, self.cfg.R, self.QN, xs, us,
                             self._c(d), self._u_lb, self._u_ub, self._g_lb, self._g_ub, warm=warm)
        res.extra.update(xs=xs, us=us)
        return res
