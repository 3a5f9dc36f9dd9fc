"""Ready-made VH-MPC problems: the quadcopter/boat horizontal rendezvous
(thesis 4.5, B.2 weights) with a terminal set on the relative position and
velocity instead of a penalty on dx, dy (5.1, 7.5)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from control.mpc.linear_model import c2d_zoh
from control.mpc.target import steady_state_target
from control.mpc.terminal import dlqr
from control.quadboat.controller import QuadBoatSetup, quadboat_horizontal_config
from control.quadboat.model import quadboat_horizontal_continuous, quadboat_horizontal_reduced
from control.vhmpc.outer import ON_PLAN_TOL, REALTIME_TRIALS, VHConfig, VHMPC, initial_horizon

# dx, dy keep a token weight so that the DARE (terminal cost and LQR tail) has a
# stabilizing solution; the rendezvous itself is enforced by the terminal set.
POSITION_WEIGHT = 1e-3
# Relative speed (m/s) at which the VH plan approaches the boat (quadboat_horizon_weight): 10 m/s
# (c = 500), so that the attitude limit rather than c sets the pace over more of the approach. At
# 6 m/s (c = 180, about the fixed-horizon MPC's peak closing speed) the plan eased off the attitude
# limit about 1 s before the MPC did (seed 1 k 35, 20 m out), and after the gust of
# quad-boat-waves-gust re-planned the return at that pace: from the same 60 starts (seed 1, even
# k < 120) 10 landed later than the MPC and 4 earlier, one of them 7.6 s later (the deck's swell
# had come up again); at 10 m/s 7 later and 11 earlier, the sum of the differences -0.8 s instead
# of +7.9 s; on quad-boat (k < 60) 2 later and 6 earlier (was 3 and 6).
CRUISE_SPEED = 10.0
# m: bound of the approach rows (quadboat_vh(approach_bound=True)) while they are free. Finite, so that
# bounding one changes right-hand sides only: an infinite bound drops the row, and a row set that
# changes rebuilds the interior-point solver's rows (measured 8 ms of CPU, in the closed-loop step).
APPROACH_FREE_M = 1e3


@dataclass
class QuadBoatVH:
    mpc: VHMPC
    A: np.ndarray
    B: np.ndarray
    xs: np.ndarray
    us: np.ndarray
    setup: QuadBoatSetup
    g_lb: np.ndarray | None = None  # (ng,) bounds of the state rows G (stages 1..N_max)
    g_ub: np.ndarray | None = None
    approach_rows: tuple = ()  # indices in G of the dx, dy rows (quadboat_vh(approach_bound=True))


def horizon_weight(w_v: float, cruise_speed: float) -> float:
    """Horizon weight c of (5.3) (cost per sample) whose optimal plan closes at about
    ``cruise_speed`` (m/s) when a relative velocity v costs w_v v^2 per sample (our J_N, P = 2Q):
    over a distance D the plan takes D / (v dt) samples, so J_N + c N ~ (w_v v + c / v) D / dt,
    least at v = sqrt(c / w_v). The thesis' c = 5 (its J_N has the factor 1/2: c = 10 here)
    against the B.2 velocity weight 5 is a 1-1.4 m/s approach."""
    if not (w_v > 0 and cruise_speed > 0):
        raise ValueError(f"horizon_weight: need w_v > 0 and cruise_speed > 0, got {w_v}, {cruise_speed}")
    return float(w_v * cruise_speed ** 2)


def quadboat_horizon_weight(setup: QuadBoatSetup = QuadBoatSetup(), cruise_speed: float = CRUISE_SPEED) -> float:
    """c for the quadcopter/boat VH-MPC: horizon_weight with the B.2 weight of vx, vy."""
    return horizon_weight(float(quadboat_horizontal_config(setup).Q[2, 2]), cruise_speed)


def quadboat_vh_config(setup: QuadBoatSetup = QuadBoatSetup(), **kw) -> VHConfig:
    """VHConfig of the quadcopter/boat landing: c from CRUISE_SPEED, N_max 200 (20 s at 10 Hz),
    the real-time search budget of control.vhmpc.outer (REALTIME_TRIALS, ON_PLAN_TOL); kw override."""
    cfg = dict(N_max=200, c=quadboat_horizon_weight(setup), max_trials=REALTIME_TRIALS,
               max_trials_first=REALTIME_TRIALS, on_plan_tol=ON_PLAN_TOL)
    cfg.update(kw)
    return VHConfig(**cfg)


def quadboat_terminal_rows(v0: float) -> np.ndarray:
    """Rows [dx, dy, vx - v_usv, vy - v0 dchi] of the reduced state (boat course chi0 = 0)."""
    T = np.zeros((4, 10))
    T[0, 0] = T[1, 1] = 1.0
    T[2, 2], T[2, 8] = 1.0, -1.0
    T[3, 3], T[3, 9] = 1.0, -v0
    return T


def quadboat_vh(setup: QuadBoatSetup = QuadBoatSetup(), cfg: VHConfig = VHConfig(), pos_tol: float = 0.3,
                vel_tol: float = 0.3, psi_seq=None, Q=None, approach_bound: bool = False) -> QuadBoatVH:
    """Horizontal VH-MPC of the quadcopter/boat; ``psi_seq`` (N_max,) optional per-stage
    linearization headings (rad) for an LTV model; Q (10, 10) replaces the B.2 state
    weights (its dx, dy entries are set to POSITION_WEIGHT). ``approach_bound``: two more soft
    state rows, dx and dy (m) at every stage, within +-APPROACH_FREE_M until set_state_bounds bounds them (the
    simulator's controller keeps every stage of the approach on the drone's side of the deck)."""
    s = setup
    full = quadboat_horizontal_continuous(s.quad, s.boat, psi0=s.psi0, v0=s.v_ref)
    model = quadboat_horizontal_reduced(c2d_zoh(full, s.dt))
    A, B = model.A, model.B
    hc = quadboat_horizontal_config(s)
    Q = np.array(hc.Q if Q is None else Q, float)
    Q[0, 0] = Q[1, 1] = POSITION_WEIGHT
    R = np.array(hc.R, float)
    lqr = dlqr(A, B, Q, R)
    xs, us = steady_state_target(A, B, hc.H, np.array([0.0, 0.0, s.v_ref, 0.0]))
    T = quadboat_terminal_rows(s.v_ref)
    t = np.array([pos_tol, pos_tol, vel_tol, vel_tol])
    Tx = T @ xs
    G, soft, g_lb, g_ub = hc.G, hc.soft, hc.g_lb, hc.g_ub
    rows = ()
    if approach_bound:
        rows = (G.shape[0], G.shape[0] + 1)
        G = np.vstack([G, np.eye(2, G.shape[1])])
        soft = np.concatenate([soft, [True, True]])
        g_lb, g_ub = np.concatenate([g_lb, [-APPROACH_FREE_M] * 2]), np.concatenate([g_ub, [APPROACH_FREE_M] * 2])
    if psi_seq is not None:
        A, B = ltv_quadboat_models(s, psi_seq)
    mpc = VHMPC(A, B, Q, R, lqr.P, lqr.K, cfg, G, soft, g_lb, g_ub, hc.u_lb, hc.u_ub, T, Tx - t, Tx + t,
                hc.slack_l1, hc.slack_l2, xs, us, x_scale=hc.x_scale, u_scale=hc.u_scale)
    return QuadBoatVH(mpc, model.A, model.B, xs, us, s, g_lb, g_ub, rows)


def quadboat_initial_horizon(prob: QuadBoatVH, x, margin: float = 1.3) -> int:
    """Time-to-rendezvous guess (samples) from the relative position and velocity of the
    reduced state x, with the acceleration the attitude limit allows (g tan(limit))."""
    s = prob.setup
    rel_p = np.hypot(x[0], x[1])
    rel_v = np.array([x[2] - x[8], x[3] - s.v_ref * x[9]])
    closing = -float(rel_v @ np.array([x[0], x[1]])) / max(rel_p, 1e-9)
    a_max = 9.81 * np.tan(s.attitude_limit)
    return initial_horizon(rel_p, closing, a_max, s.drone_speed_max, s.dt, margin,
                           prob.mpc.cfg.N_min, prob.mpc.cfg.N_max)


def ltv_quadboat_models(s: QuadBoatSetup, psi_seq):
    """Per-stage ZOH models linearized about the headings psi_seq (drone and boat course)."""
    As, Bs = [], []
    for psi in np.asarray(psi_seq, float):
        full = quadboat_horizontal_continuous(s.quad, s.boat, psi0=float(psi), v0=s.v_ref)
        m = quadboat_horizontal_reduced(c2d_zoh(full, s.dt))
        As.append(m.A)
        Bs.append(m.B)
    return np.array(As), np.array(Bs)
