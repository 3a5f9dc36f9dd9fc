"""Vertical landing MPC (thesis 4.12 / 4.5): altitude lower bound from the
horizontal plan (spatial safety constraint), touchdown-rate constraint (3.20 /
4.2.4), b1-scaled altitude penalty (4.11), heave reference (4.5.2) and the
motor cut-off of Algorithm 2.

State [h, rate]: h altitude (m, up) in the frame of the heave prediction
(mean deck level = 0), rate = v_z (m/s) for the quadcopter or the flight path
angle gamma (rad) for the fixed-wing. Input: v_z command or gamma command.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from control.mpc.linear_mpc import LinearMPC
from control.mpc.safety import SafetyZone
from control.mpc.terminal import dlqr
from control.mpc.tightening import tightening_margins
from control.qp.osqp_solver import SolverSettings
from control.results import MPCResult, Status


@dataclass
class VerticalConfig:
    """Defaults are the quadcopter values of appendix B.2 (v_z limits +-2.5 m/s,
    touchdown -0.5 m/s). k1 < 0 is the slope of the touchdown constraint
    rate >= k1 (h - heave) + td_rate; the default -0.5 s^-1 joins it to
    v_z,min exactly at h = hs = 4 m (the thesis' rule k = (gamma_min - gamma_td)/h_f,
    applied to the speed limits).
    """

    N: int
    q_h: float = 1.0
    q_rate: float = 3.0
    r: float = 5.0
    rate_min: float = -2.5
    rate_max: float = 2.5
    u_min: float = -2.5
    u_max: float = 2.5
    td_rate: float = -0.5
    k1: float = -0.5
    zone: SafetyZone = field(default_factory=SafetyZone)
    b1_scaling: bool = True  # MPC2 (4.11); False gives the always-penalised MPC1 behaviour
    h_cut: float = 0.05
    # Optional box bound (altitude m, rate) of the one-step model error; the
    # hard altitude bound and the input limits are then tightened along the
    # horizon (2.12-2.14, Algorithm 8) so that a plan riding the safety bound
    # stays feasible at the next sample despite that error.
    w_max: tuple[float, float] | None = None
    slack_l1: float = 100.0  # exact-penalty weight (> the constraint multipliers)
    slack_l2: float = 1.0
    settings: SolverSettings = field(default_factory=SolverSettings)
    # Typical magnitudes of [h, rate] and of the input for OSQP's variable
    # scaling (see OSQPSolver); None: unscaled.
    x_scale: tuple[float, float] | None = None
    u_scale: float | None = None


def fixedwing_vertical_config(N: int, gamma_min=np.deg2rad(-10.0), gamma_max=np.deg2rad(10.0),
                              gamma_td=np.deg2rad(-2.0), h_f=5.0, **kw) -> VerticalConfig:
    """Fixed-wing vertical MPC: gamma limits, gamma >= k h + gamma_td with k = (gamma_min - gamma_td)/h_f (4.2.4)."""
    return VerticalConfig(N=N, rate_min=gamma_min, rate_max=gamma_max, u_min=gamma_min, u_max=gamma_max,
                          td_rate=gamma_td, k1=(gamma_min - gamma_td) / h_f, q_rate=kw.pop("q_rate", 10.0), **kw)


class VerticalMPC:
    def __init__(self, cfg: VerticalConfig, A=None, B=None, ltv: bool = False):
        """A, B: the discrete LTI model (quadcopter). For the LTV fixed-wing model pass
        ltv=True and the per-stage matrices to ``solve``."""
        self.cfg = cfg
        self.A = None if A is None else np.asarray(A, float)
        self.B = None if B is None else np.asarray(B, float)
        if self.A is None and not ltv:
            raise ValueError("VerticalMPC needs A, B (or ltv=True with per-stage matrices at solve time)")
        G = np.array([[1.0, 0.0], [0.0, 1.0], [-cfg.k1, 1.0]])
        soft = np.array([False, True, True])  # the safety bound is hard
        A_pat = np.array([[True, True], [False, True]]) if ltv else (self.A != 0)
        B_pat = np.array([[True], [True]]) if ltv else (self.B != 0)
        self.mpc = LinearMPC(cfg.N, 2, 1, G, soft, A_pat, B_pat, cfg.settings, cfg.slack_l1, cfg.slack_l2,
                             x_scale=cfg.x_scale, u_scale=None if cfg.u_scale is None else [cfg.u_scale])

    @property
    def N(self) -> int:
        return self.cfg.N

    def _stage(self, a, name, default=0.0):
        N = self.cfg.N
        if a is None:
            return np.full(N + 1, default)
        a = np.asarray(a, float).ravel()
        if a.size != N + 1:
            raise ValueError(f"{name} must have N+1 = {N + 1} entries (stages 0..N), got {a.size}")
        return a

    def bounds(self, dx_pred, dy_pred, heave=None, heave_rate=None, td_offset=None):
        """Per-stage h lower bound (k = 0..N), b1*, and the touchdown right-hand side;
        td_offset (N+1,): per-stage offset of the touchdown line instead of cfg.td_rate."""
        cfg = self.cfg
        dx, dy = self._stage(dx_pred, "dx_pred"), self._stage(dy_pred, "dy_pred")
        hv, hvr = self._stage(heave, "heave"), self._stage(heave_rate, "heave_rate")
        h_min = hv + np.maximum(cfg.zone.h_min(dx, dy), 0.0)
        b1 = cfg.zone.b1(dx, dy)
        base = cfg.td_rate if td_offset is None else self._stage(td_offset, "td_offset")
        td = base + hvr - cfg.k1 * hv
        return h_min, b1, td

    def solve(self, x0, dx_pred, dy_pred, heave=None, heave_rate=None, A_seq=None, B_seq=None,
              warm: bool = True, td_offset=None) -> MPCResult:
        """x0 = [h, rate]; dx_pred, dy_pred (N+1,) from the horizontal plan;
        heave, heave_rate (N+1,) the predicted deck height (m) and rate (m/s); td_offset
        (N+1,) per-stage touchdown-line offset (default cfg.td_rate, see bounds)."""
        cfg = self.cfg
        x0 = np.asarray(x0, float)
        h_min, b1, td = self.bounds(dx_pred, dy_pred, heave, heave_rate, td_offset)
        hv = self._stage(heave, "heave")
        if x0[0] - hv[0] <= cfg.h_cut:
            return MPCResult(Status.MOTOR_CUTOFF, np.zeros(1), None, None, 0.0,
                             message=f"height above deck {x0[0] - hv[0]:.3f} m <= {cfg.h_cut} m: cut motors")
        A = self.A if A_seq is None else A_seq
        B = self.B if B_seq is None else B_seq
        if A is None or B is None:
            raise ValueError("LTV vertical MPC needs A_seq and B_seq")
        qh = cfg.q_h * (b1 if cfg.b1_scaling else np.ones_like(b1))
        Q = np.zeros((cfg.N, 2, 2))
        Q[:, 0, 0] = qh[: cfg.N]
        Q[:, 1, 1] = cfg.q_rate
        QN = np.diag([qh[cfg.N], cfg.q_rate])
        x_ref = np.column_stack([hv, np.zeros(cfg.N + 1)])
        u_lb, u_ub = np.full((cfg.N, 1), cfg.u_min), np.full((cfg.N, 1), cfg.u_max)
        h_plan = h_min
        if cfg.w_max is not None:
            # candidate feedback: LQR of the first-stage model (for the LTV model
            # the speed changes little over the horizon)
            A0 = np.asarray(A)[0] if np.ndim(A) == 3 else np.asarray(A)
            B0 = np.asarray(B)[0] if np.ndim(B) == 3 else np.asarray(B)
            K = dlqr(A0, B0, np.eye(2), np.eye(1)).K
            nu_x, nu_u = tightening_margins(A0, B0, -K, np.array([[1.0, 0.0]]), np.asarray(cfg.w_max), cfg.N)
            # tighten the zone bound only: touching the deck is the goal, so the
            # ground part (h >= deck) is not backed off
            fb = cfg.zone.h_min(self._stage(dx_pred, "dx_pred"), self._stage(dy_pred, "dy_pred"))
            h_plan = self._stage(heave, "heave") + np.maximum(fb + nu_x[:, 0], 0.0)
            u_lb, u_ub = u_lb + nu_u, u_ub - nu_u
        g_lb = np.column_stack([h_plan[1:], np.full(cfg.N, cfg.rate_min), td[1:]])
        g_ub = np.column_stack([np.full(cfg.N, np.inf), np.full(cfg.N, cfg.rate_max), np.full(cfg.N, np.inf)])
        res = self.mpc.solve(x0, A, B, Q, np.array([[cfg.r]]), QN, x_ref, np.zeros(1), None,
                             u_lb, u_ub, g_lb, g_ub, warm=warm)
        res.extra.update(h_min=h_min, b1=b1)
        if res.status is Status.INFEASIBLE:
            res.message = "safety constraint cannot be met from this state (hard constraint): " + res.message
        return res
