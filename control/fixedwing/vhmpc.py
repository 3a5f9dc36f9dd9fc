"""VH-MPC landing controller for the fixed-wing drone on a ground vehicle (thesis 7.5):
a horizontal VH-MPC (rendezvous terminal set on the relative position, speed and
course) and a vertical VH-MPC whose terminal set is the deck, on the LTV model (4.10)
re-linearized every sample with the ground speed v*(t) of the horizontal plan.

The vertical problem changes its model every sample; only the stages from the
first one whose linearization changed are refactored (StageOSQP.update_model from
stage j, thesis 5.5). The horizontal plan is extended past its horizon by the
hand-over LQR (what the controller flies once the rendezvous is reached or N_min
samples away) so that the vertical problem (longer: it must wait for the alignment
before it may descend) has dx, dy and v* for all its stages; the safety floor is held
between samples as in the fixed-horizon controller. Same step() signature and
FixedWingStep result as control.fixedwing.controller.FixedWingLandingController, so
control.fixedwing.controller.simulate_fixedwing_landing and the simulator drive either.

Frames and units as control.fixedwing.model (runway frame, m, rad, s).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from control.fixedwing.controller import (FixedWingSetup, FixedWingStep, checked_fw_step,
                                          fw_horizontal_config, intersample_worst, motor_cut)
from control.fixedwing.model import (fixedwing_vertical_ltv, fw_ugv_horizontal_continuous,
                                     fw_ugv_horizontal_reduced)
from control.mpc.horizontal import HorizontalMPC
from control.mpc.linear_model import c2d_zoh
from control.mpc.linear_mpc import rollout
from control.mpc.target import steady_state_target
from control.mpc.terminal import dlqr
from control.mpc.tightening import tightening_margins
from control.mpc.vertical import fixedwing_vertical_config
from control.quadboat.vhmpc import horizon_weight
from control.results import MPCResult, Status
from control.vhmpc.outer import ON_PLAN_TOL, REALTIME_TRIALS, VHConfig, VHMPC, initial_horizon, lqr_extend

# dx, dy weight of the hand-over LQR (the tail flown after the rendezvous, self.base): the
# fixed-horizon MPC's 5 (thesis 7.5). With fw_horizontal_config's 1 against its course weights
# 30 / 100 the hand-over let the relative position drift 0.3-0.5 m during the last seconds on
# JSBSim (seed 3, 300 starts: 2 touchdowns off the landing area; 0 with 5).
HANDOVER_POSITION_WEIGHT = 5.0
# Linearization speeds are rounded to this grid (m/s), so that a stage whose predicted speed
# moved by less keeps its model and its factors. The model error this adds to h' = v gamma is
# at most 0.025 m/s * 0.17 rad * 0.4 s = 2 mm per step, inside the w_max tightening (5 cm).
V_GRID = 0.05
# m: a floor counts as out of reach when the steepest climb misses it by more than this (the
# IPM's hard rows are met to 1e-4 m; a plan on the floor must not read as out of reach)
FLOOR_TOL = 1e-3
# an acceleration command at or below this fraction of -accel_limit counts as braking at the limit
# (FixedWingVHConfig.level_while_braking): the plan's inputs sit on the bound up to the solver's tolerance
BRAKING_FRACTION = 0.95


# The vertical problem (h in m, up to 20; gamma in rad; a hard floor riding the zone's plateau
# for tens of stages, then the deck) converges slowly at VHConfig's rho 0.1: from the
# fixedwing-car starts (h 20 m, dx -13..-80 m) a feasible horizon needed 1155 iterations, past
# the 500 cap at which a trial counts as infeasible, so every horizon "failed" (measured: 0/20
# landed). At rho 1 the same trial converges in ~400; the cap is 2000 so that a feasible
# horizon is not mistaken for an infeasible one.
VERTICAL_ADMM = replace(VHConfig().settings, rho=1.0, max_iter=2000)


@dataclass
class FixedWingVHConfig:
    """Horizontal/vertical VH settings (thesis budgets t_max 50 ms / 20 ms). pos_tol (m),
    vel_tol (m/s), chi_tol (rad): half-widths of the rendezvous set; deck_tol (m): the
    vertical terminal set h_N <= deck_tol."""

    # The horizontal search always tries a neighbour of N_prev - 1 (no on-plan shortcut): on JSBSim
    # the Rascal leaves the plan every sample (its speed and course lag the identified model), and
    # an N_prev - 1 kept alone for being near the predicted value held a horizon that overshot the
    # car by 2.4 m over the plateau (seed 1 k 95: 0.29 m into the danger zone, go-around; with the
    # neighbour: 100 of 100 starts first attempt, 0 violations).
    # A horizon that turned out infeasible grows by 1, 2, 4 ... samples (grow_step), not N // 4: a
    # horizon left longer than the least feasible one gives the plan slack, which it spends easing
    # the braking. From seed 1 k 142 (4.7 m behind, closing at 15 m/s) the cold start took 37
    # (infeasible), then 46 and stopped (two candidates); the next samples walked down two a sample,
    # and meanwhile the plan eased off the -3 m/s^2 braking 1.2 s before the MPC did and passed the
    # car by 36.99 m (MPC 36.59 m). Now 37, 38: 36.43 m (with level_while_braking). From k 111 (39 m
    # behind, 9 m aside) each N // 4 re-growth left 4-5 samples of slack: landing at 13.9 s against
    # the MPC's 10.9 s; 12.95 s now. (A 6-candidate cold start that walked back from 46 found 38
    # too, but its first step took 8-15 ms of CPU: over 300 starts the step p99 was 12.3 ms.)
    horizontal: VHConfig = field(default_factory=lambda: VHConfig(
        N_max=100, c=fixedwing_horizon_weight(), t_max=0.05, max_trials=REALTIME_TRIALS,
        max_trials_first=REALTIME_TRIALS, grow_step=1))
    vertical: VHConfig = field(default_factory=lambda: VHConfig(
        N_max=120, c=10.0, t_max=0.02, settings=VERTICAL_ADMM, max_trials=REALTIME_TRIALS,
        max_trials_first=REALTIME_TRIALS, on_plan_tol=ON_PLAN_TOL))
    # inside the planning zone's landing area (dl 0.3 m): the token-weight plan rides the
    # rendezvous set's edge, and from an edge outside dl the floor keeps the deck out of reach
    pos_tol: float = 0.25
    vel_tol: float = 0.5
    chi_tol: float = 0.05
    deck_tol: float = 0.3
    # dx, dy weight of the horizontal stage cost: the thesis' VH-MPC (7.5) has none (the rendezvous
    # is the terminal set; a token 1e-3 keeps the DARE stabilizable). The MPC's weight 5 (tried for
    # earlier landings from close starts on --plant model) makes plans that swing past the car: from
    # dx +25 m (JSBSim, seed 3 k 5) the plan crossed dx = 0 at -5.5 m/s relative, the car at 28 m/s
    # and the UAV accelerating to its 30 m/s limit, to dx -7 m over the plateau, where the Rascal's
    # flight path at full acceleration lagged the model and sank 0.34 m into the danger zone. Over
    # 100 JSBSim starts (seed 1): weight 5, 47 starts into the zone; weight 1, 18; token, 1 (0 with
    # the horizontal search above).
    position_weight: float = 1e-3
    # The vertical height weight q_h along the stages scaled by b1 (4.11) of the horizontal plan, as
    # the fixed-horizon MPC's: zero outside the descent area. With q_h at every stage the vertical
    # plan dived at its -10 deg limit from the first sample, and on JSBSim the Rascal's energy
    # controller turned the dive into speed: from seed 1 k 89 (13 m behind, closing at 15 m/s) it
    # slowed later than under the MPC and passed the car by 51.5 m against the MPC's 47.5 m.
    b1_height_weight: bool = True
    # No descent planned while the horizontal plan brakes at the acceleration limit (the vertical
    # plan's flight-path rows bounded at 0 in those stages; soft, as the rows are): a fixed-wing at
    # full deceleration has no energy to spare for a dive. Its drag is the only energy sink, so on
    # JSBSim the Rascal's energy controller (TECS) turned the planned descent into speed: from seed 1
    # k 89 (13 m behind, closing at 15 m/s) under the same full -3 m/s^2 commands it passed the car by
    # 46.94 m (MPC 47.49); with the descent deferred 42.26 m, landing at 20.9 instead of 21.0 s. On
    # the identified model (C.1, speed and flight path decoupled) the rows cost little: k 142, 36.43
    # against 36.40 m (with the tight horizontal search below and a cold start of up to 12 candidates).
    level_while_braking: bool = True


def fixedwing_horizon_weight(setup: FixedWingSetup = FixedWingSetup()) -> float:
    """c of the horizontal VH-MPC (5.3): control.quadboat.vhmpc.horizon_weight with the speed
    weight of fw_horizontal_config (1 per (m/s)^2) at the largest relative speed the speed limits
    allow, v_max - v_min (15 m/s): 225 per sample.

    Why: c prices a sample of the rendezvous against the plan's speed and acceleration costs.
    At c = 50 (a 7 m/s approach) the plan from a start inside the braking distance (the UAV at
    25 m/s closing 15 m/s on the car, which it cannot avoid passing) eased its braking sooner
    and passed the car further: over 100 starts on the identified model (seed 1) the largest
    overshoot was 30.02 m against the fixed-horizon MPC's 29.82 m; with c = 225 29.58 m, the
    p90 time to land 19.06 s instead of 19.86 s and the median 13.0 s (c = 200 and 800 flew
    identical landings from 9 close starts: the horizon is then the shortest feasible one).
    On JSBSim the gap stayed until the vertical height weight was b1-scaled (b1_height_weight: the
    vertical plan no longer dives while braking; README, VH-MPC section)."""
    fc = fw_horizontal_config(setup)
    return horizon_weight(float(fc.Q[2, 2]), setup.v_max - setup.v_min)


def fw_terminal_rows() -> np.ndarray:
    """Rows [dx, dy, v_uav - v_ugv, chi_uav - chi_ugv] of the reduced horizontal state."""
    T = np.zeros((4, 9))
    T[0, 0] = T[1, 1] = 1.0
    T[2, 2], T[2, 6] = 1.0, -1.0
    T[3, 4], T[3, 8] = 1.0, -1.0
    return T


class FixedWingVHController:
    """Variable-horizon fixed-wing/UGV landing controller (see module doc)."""

    def __init__(self, setup: FixedWingSetup = FixedWingSetup(), cfg: FixedWingVHConfig | None = None):
        self.setup = s = setup
        self.cfg = cfg = cfg or FixedWingVHConfig()
        full = fw_ugv_horizontal_continuous(s.fw, s.ugv, v0=s.v_ref)
        self.h_model = m = fw_ugv_horizontal_reduced(c2d_zoh(full, s.dt))
        hc = fw_horizontal_config(s)
        Q = np.array(hc.Q, float)
        hc.Q = Q.copy()
        hc.Q[0, 0] = hc.Q[1, 1] = HANDOVER_POSITION_WEIGHT
        self.base = HorizontalMPC(m, hc)  # its LQR terminal set: the hand-over after the rendezvous
        self.r = np.array([0.0, 0.0, s.v_ref, 0.0])
        Q[0, 0] = Q[1, 1] = cfg.position_weight
        R = np.array(hc.R, float)
        lqr = dlqr(m.A, m.B, Q, R)
        self.xs, self.us = steady_state_target(m.A, m.B, hc.H, self.r)
        T = fw_terminal_rows()
        tol = np.array([cfg.pos_tol, cfg.pos_tol, cfg.vel_tol, cfg.chi_tol])
        self.K_h = lqr.K
        # The plan's tail past the rendezvous is what the controller then flies: the hand-over
        # LQR of self.base (position weight of fw_horizontal_config), not the VH's own gain,
        # whose token position weight lets dx drift metres out of the landing area while the
        # accelerations left at the rendezvous decay (the vertical floor then rises back to
        # hs along the tail and the deck is unreachable at any horizon).
        self.K_tail = self.base.lqr.K
        self._T, self._t_lb, self._t_ub = T, T @ self.xs - tol, T @ self.xs + tol
        self.hz = VHMPC(m.A, m.B, Q, R, lqr.P, lqr.K, cfg.horizontal, hc.G, hc.soft, hc.g_lb, hc.g_ub, hc.u_lb,
                        hc.u_ub, T, T @ self.xs - tol, T @ self.xs + tol, hc.slack_l1, hc.slack_l2, self.xs, self.us)
        self._hc = hc
        # vertical: [h, gamma], input gamma_cmd; rows h >= floor (hard), gamma limits, touchdown rate (soft)
        vc = fixedwing_vertical_config(cfg.vertical.N_max, zone=s.zone, b1_scaling=False, settings=s.settings)
        self.vcfg = vc
        Nv = cfg.vertical.N_max
        A0, B0 = fixedwing_vertical_ltv(np.full(Nv, s.v_ref), s.dt, s.fw)
        Qv, Rv = np.diag([vc.q_h, vc.q_rate]), np.array([[vc.r]])
        lv = dlqr(A0[0], B0[0], Qv, Rv)
        G = np.array([[1.0, 0.0], [0.0, 1.0], [-vc.k1, 1.0]])
        # As control.mpc.vertical: with a one-step model error bound w_max the zone floor and the
        # input limits are tightened along the horizon (Algorithm 8; LQR feedback at v_ref), so
        # that a plan riding the floor stays feasible at the next sample.
        self._nu_h = np.zeros(Nv + 1)
        u_lb, u_ub = np.full((Nv, 1), vc.u_min), np.full((Nv, 1), vc.u_max)
        if s.w_max is not None:
            nu_x, nu_u = tightening_margins(A0[0], B0[0], -lv.K, np.array([[1.0, 0.0]]), np.asarray(s.w_max), Nv)
            self._nu_h = nu_x[:, 0]
            u_lb, u_ub = u_lb + nu_u, u_ub - nu_u
        g_lb, g_ub = self._vertical_rows(np.zeros(Nv))
        self.vt = VHMPC(A0, B0, Qv, Rv, lv.P, lv.K, cfg.vertical, G, np.array([False, True, True]), g_lb, g_ub,
                        u_lb, u_ub, np.array([[1.0, 0.0]]), np.array([-np.inf]),
                        np.array([cfg.deck_tol]), vc.slack_l1, vc.slack_l2, np.zeros(2), np.zeros(1))
        self._qv = (Qv, vc.q_h)
        self._b1 = None  # the b1 of the vertical stage weights now (None: q_h at every stage)
        self._v_model = (A0, B0)  # the vertical model now (stages 0..N_max-1)
        self._v_climb = u_ub      # the highest flight-path command of each stage (the tightened limit)
        self.replays = 0  # samples whose vertical command came from the previous plan
        self._handed_over = False  # flying the hand-over LQR after the rendezvous
        self._v_lin = np.full(Nv, float(s.v_ref))  # linearization speeds of the vertical model's stages
        self.refactored = []  # per sample: (first re-linearized stage j, stages the vertical factorization redid)

    def reset(self) -> None:
        self.hz.reset()
        self.vt.reset()
        self.refactored.clear()
        self.replays = 0
        self._handed_over = False

    # ---------------------------------------------------------------- pieces
    def _vertical_rows(self, h_floor, rate_min=None):
        """(g_lb, g_ub) (N_max, 3) of the vertical rows for stages 1..N_max from the floor (m)."""
        vc, n = self.vcfg, h_floor.size
        rmin = np.full(n, vc.rate_min) if rate_min is None else rate_min
        g_lb = np.column_stack([h_floor, rmin, np.full(n, vc.td_rate)])
        g_ub = np.column_stack([np.full(n, np.inf), np.full(n, vc.rate_max), np.full(n, np.inf)])
        return g_lb, g_ub

    def _braking_rate_min(self, U):
        """Lower bounds (N_max,) of the flight-path row for stages 1..N_max: 0 where the horizontal
        plan U (N_max, 4) commands the UAV's braking limit over the stage before
        (FixedWingVHConfig.level_while_braking), else the descent limit; None when off."""
        if not self.cfg.level_while_braking:
            return None
        vc = self.vcfg
        braking = np.asarray(U, float)[: self.vt.cfg.N_max, 0] <= -BRAKING_FRACTION * self.setup.accel_limit
        rmin = np.full(self.vt.cfg.N_max, vc.rate_min)
        rmin[: braking.size][braking] = 0.0
        return rmin

    def _height_weights(self, b1):
        """Vertical stage weights diag(q_h b1_k, q_rate) for stages 0..N_max from b1 (N_max+1,)
        of the horizontal plan (new cost vectors only when b1 changed)."""
        if self._b1 is not None and np.array_equal(b1, self._b1):
            return
        Qv, q_h = self._qv
        Q = np.broadcast_to(Qv, (b1.size, 2, 2)).copy()
        Q[:, 0, 0] = q_h * b1
        self.vt.set_state_weights(Q)
        self._b1 = b1

    def _extend(self, X, U, n):
        """The horizontal plan extended to n inputs by the hand-over LQR u = u_s - K (x - x_s)."""
        return lqr_extend(X, U, n, self.h_model.A, self.h_model.B, self.K_tail, self.xs, self.us)

    def in_rendezvous(self, x_h) -> bool:
        """Whether the reduced horizontal state is inside the rendezvous set (the VH terminal set)."""
        y = self._T @ np.asarray(x_h, float)
        return bool(np.all(y >= self._t_lb) and np.all(y <= self._t_ub))

    def _horizontal_guess(self, x):
        s = self.setup
        dist = float(np.hypot(x[0], x[1]))
        closing = -float(x[0] * (x[2] - x[6]) + x[1] * (x[2] * x[4] - x[6] * x[8])) / max(dist, 1e-6)
        return initial_horizon(dist, closing, s.accel_limit, s.v_max - s.v_min, s.dt,
                               N_min=self.hz.cfg.N_min, N_max=self.hz.cfg.N_max)

    def _relinearize(self, v_star):
        """New vertical model from the predicted speeds; returns the first changed stage and
        the stages the factorization redid on the next solve (counted there)."""
        s, mpc = self.setup, self.vt
        v = np.round(np.asarray(v_star, float) / V_GRID) * V_GRID
        diff = np.flatnonzero(v != self._v_lin)
        j = int(diff[0]) if diff.size else mpc.cfg.N_max
        self._v_lin = v
        A, B = fixedwing_vertical_ltv(v, s.dt, s.fw)
        self._v_model = (A, B)
        if j < mpc.cfg.N_max:
            mpc.set_model(A[j:], B[j:], from_stage=j)
        return j

    def floor_out_of_reach(self, h: float, gamma: float, floor) -> int:
        """First stage k >= 1 whose zone floor (floor[k - 1], m) even the steepest climb from
        [h, gamma] cannot reach on the vertical model now, or 0 if every floor is reachable.

        Every entry of the model (4.10) is non-negative (h' = v gamma, a first-order gamma), so the
        height of any plan is at most that of the plan commanding the highest gamma at every
        stage: a floor above that rollout at stage k makes every horizon N >= k infeasible. The
        horizon search cannot tell this from a horizon too short for the deck within its budget
        of candidates (both show as infeasible candidates, the search as unfinished)."""
        A, B = self._v_model
        X = rollout(A, B, None, np.array([h, gamma], float), self._v_climb)
        miss = np.flatnonzero(X[1:, 0] < np.asarray(floor, float) - FLOOR_TOL)
        return int(miss[0]) + 1 if miss.size else 0

    # ---------------------------------------------------------------- step
    def step(self, x_h, h: float, gamma: float, warm: bool = True) -> FixedWingStep:
        """x_h: reduced horizontal state [dx, dy, v_uav, a_uav, chi_uav, x3, v_ugv, a_ugv, chi_ugv];
        h (m above the deck), gamma (rad). Command [a_uav, gamma_cmd, chi_uav, a_ugv, chi_ugv].
        An input control.inputs refuses gives Status.INVALID_INPUT (both VH problems untouched)."""
        return checked_fw_step(self._step, x_h, h, gamma)

    def _step(self, x_h: np.ndarray, h: float, gamma: float) -> FixedWingStep:
        t0 = time.perf_counter()
        vc = self.vcfg
        if motor_cut(h, gamma, vc.h_cut):
            return FixedWingStep(Status.MOTOR_CUTOFF, np.zeros(5), None, None, time.perf_counter() - t0)
        Nv_max = self.vt.cfg.N_max
        hres = None
        # once handed over the LQR stays on while its input is inside the limits (alternating
        # with an N_min VH plan each sample measured slower to centre the relative position)
        near = self._handed_over or self.in_rendezvous(x_h) or (
            self.hz.N_prev is not None and self.hz.N_prev <= self.hz.cfg.N_min)
        if self.base.in_terminal_set(x_h, self.r) or near:
            # rendezvous reached (or N_min samples away): LQR hand-over. There the VH problem
            # only asks to reach or stay in the box (token position weight), so the relative
            # position wanders to the box edge and, with the course-model gap, out of it while
            # the deck is approached; the hand-over LQR (position weight) centres it.
            hres = self.base.lqr_command(x_h, self.r)
            self._handed_over = hres.ok
            if hres.ok:
                hres.extra["N"] = 0
                X, U = self._extend(hres.x_pred, hres.u_pred, Nv_max)
                self.hz.reset()
            elif self.base.in_terminal_set(x_h, self.r):
                return FixedWingStep(hres.status, None, hres, None, time.perf_counter() - t0)
            else:
                hres = None  # LQR input outside its limits: the VH problem goes on
        if hres is None:
            r = self.hz.step(x_h, N_guess=self._horizontal_guess(x_h))
            # an unfinished search may still bring a plan (control.vhmpc.outer.VHResult): flown
            if not r.ok and r.u0 is None:
                st = Status.INFEASIBLE if r.status == "primal infeasible" else Status.MAX_ITER
                hres = MPCResult(st, None, None, None, r.seconds, message=f"horizontal VH-MPC: {r.status}",
                                 extra={"N": np.nan, "trials": len(r.trials)})
                return FixedWingStep(st, None, hres, None, time.perf_counter() - t0)
            X, U = self._extend(r.X, r.U, Nv_max)
            u0 = np.clip(r.u0, self._hc.u_lb, self._hc.u_ub)  # ADMM tolerance can leave 1e-4 outside the box
            hres = MPCResult(Status.SOLVED, u0, r.X, r.U, r.seconds,
                             iterations=sum(t.iterations for t in r.trials), extra={"N": r.N, "trials": len(r.trials)})
        # vertical: floor from the (extended) horizontal plan, model from its ground speed
        # the ground part (h >= deck) is not backed off: touching the deck is the goal
        # and held between samples (control.fixedwing.controller.intersample_worst)
        floor = np.maximum(vc.zone.h_min(*intersample_worst(vc.zone, X[:, 0], X[:, 1]))[1:] + self._nu_h[1:], 0.0)
        self.vt.set_state_bounds(*self._vertical_rows(floor, self._braking_rate_min(U)))
        if self.cfg.b1_height_weight:
            self._height_weights(vc.zone.b1(X[:, 0], X[:, 1]))
        adm = self.vt.admm  # the stage-wise factorization (inner "admm"): count what it redoes
        before = adm.stages_factored if adm is not None else 0
        j = self._relinearize(np.maximum(X[:-1, 2], 1.0))
        guess = self.vt.N_prev if self.vt.N_prev is not None else max(int(hres.extra["N"]) + 5, 10)
        rv = self.vt.step(np.array([h, gamma]), N_guess=min(guess, Nv_max))
        self.refactored.append((j, adm.stages_factored - before if adm is not None else 0))
        if not rv.ok and rv.u0 is None:
            prev = self.vt._prev
            # A floor that no climb reaches is infeasible at every horizon: never a replay of the
            # old plan (measured on JSBSim: 0.1 m below the plateau's floor after a dive, the search
            # ran out of candidates and the replay commanded -6.6 deg, 0.34 m into the zone),
            # but Status.INFEASIBLE, on which the supervisor climbs on the horizontal plan.
            k_bad = self.floor_out_of_reach(h, gamma, floor)
            if rv.status == "primal infeasible" or k_bad or prev is None or prev[1].shape[0] == 0:
                st = Status.INFEASIBLE if rv.status == "primal infeasible" or k_bad else Status.MAX_ITER
                why = f"zone floor {floor[k_bad - 1]:.2f} m out of reach at stage {k_bad}" if k_bad else rv.status
                vres = MPCResult(st, None, None, None, rv.seconds, message=f"vertical VH-MPC: {why}",
                                 extra={"N": np.nan, "trials": len(rv.trials)})
                return FixedWingStep(st, None, hres, vres, time.perf_counter() - t0)
            # out of budget, not infeasible: the previous plan, one sample on (VHMPC kept it shifted)
            self.replays += 1
            g_cmd = float(np.clip(prev[1][0, 0], vc.u_min, vc.u_max))
            vres = MPCResult(Status.SOLVED, np.array([g_cmd]), prev[0], prev[1], rv.seconds,
                             message=f"vertical VH-MPC {rv.status}: previous plan replayed",
                             extra={"N": prev[1].shape[0], "trials": len(rv.trials), "replayed": True,
                                    "relinearized_from": j})
            u = hres.command
            return FixedWingStep(Status.SOLVED, np.array([u[0], g_cmd, u[1], u[2], u[3]]), hres, vres,
                                 time.perf_counter() - t0)
        g_cmd = float(np.clip(rv.u0[0], vc.u_min, vc.u_max))
        vres = MPCResult(Status.SOLVED, np.array([g_cmd]), rv.X, rv.U, rv.seconds,
                         iterations=sum(t.iterations for t in rv.trials),
                         extra={"N": rv.N, "trials": len(rv.trials), "relinearized_from": j})
        u = hres.command
        cmd = np.array([u[0], g_cmd, u[1], u[2], u[3]])
        status = Status.LQR if hres.status is Status.LQR else Status.SOLVED
        return FixedWingStep(status, cmd, hres, vres, time.perf_counter() - t0)
