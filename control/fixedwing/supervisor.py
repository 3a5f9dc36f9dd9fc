"""Landing supervisor of the fixed-wing drone on a ground vehicle: the state machine of
thesis Fig 3.2 around Algorithm 2 with the safeguards of 6.2.1, for the commands of
section 3.4 (UAV acceleration, flight-path angle and course; car acceleration and course).

Modes as control.quadboat.supervisor (ALIGN, DESCEND, TOUCHDOWN, ABORT, HOLD, FAILED); what differs
from the quadcopter: a fixed-wing cannot hover, so ABORT is a go-around (climb at a fixed
flight-path angle at the reference speed to the safe altitude, flying the car's line) and
HOLD is level flight there until the estimate has been healthy for rearm_s, after which the
MPC plans a fresh approach; and the car drives a runway of finite length (thesis 3.1): the
landing is given up before its end.

Every sample the supervisor checks, in order: the runway end, the time stamp of the estimate
and of the car's data, the relative-position quality (in DESCEND: a poor one pauses the
descent, height held clear of the zone, then aborts if it lasts or worsens), the measured
danger zone, and the controller result. An unsolved QP or a stale estimate is bridged by
replaying the last optimal input sequence for up to replay_max samples, then the landing is
aborted; a QP proved infeasible is bridged by climbing on the horizontal plan when only the
vertical problem failed (for up to climb_max samples), else it aborts at once. Every mode
change, pause and climb is logged with a reason.
An input control.inputs refuses (non-finite or implausible x_h, h, gamma, sigma, time stamps,
car position) is used for nothing: in ALIGN/DESCEND it is bridged like a stale estimate
(replay, then abort), never a motor cut; in ABORT the aircraft climbs wings-level at
climb_gamma on the runway heading until the height dead-reckoned from the last usable
estimate reaches the safe altitude, then flies level; HOLD and FAILED fly level (event kind
"refused" at the first sample of every run; ``refused_steps`` counts them).
Units: m, s, rad; runway-aligned frame (x along the runway, h above the car roof).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from control.inputs import CAR_POS, check_fw_inputs, check_supervisor_extra, check_values
from control.mpc.safety import SafetyZone
from control.supervision import Event, Mode, reset_controller


@dataclass
class FwSupervisorConfig:
    """replay_max: m of 6.2.1 (samples; 0.8 s at the 0.4 s controller rate);
    max_estimate_age_s: oldest acceptable newest measurement in the estimate; max_other_age_s:
    oldest acceptable car data (link delay plus lost packets); gnss_sigma_max_m / gnss_grace_s:
    worst horizontal relative sigma during the descent and for how long; safe_altitude_m:
    go-around height above the roof; climb_gamma: go-around flight-path angle (rad);
    the UAV matches the car's speed while it goes around and holds;
    altitude_gain: rad of gamma per m of height error in HOLD; speed_gain: 1/s;
    lateral_gain: rad of course per m of lateral offset from the car's line;
    danger_tol_m: measured depth inside the danger zone (``zone``) that triggers an abort;
    runway_end_m: car position along the runway beyond which the landing is given up;
    rearm_s; max_retries; climb_max: consecutive samples a vertical QP proved infeasible (the
    horizontal one solved) is bridged by climbing at climb_gamma on the horizontal plan before
    the landing is aborted (2 s at the 0.4 s controller rate); pause_*: after gnss_grace_s of a
    sigma above gnss_sigma_max_m the descent pauses (the controller keeps aligning, the height
    is held pause_clearance_m above the danger zone widened by 3 sigma, gamma = pause_gain (rad
    per m) times the height error) for up to pause_max_s while sigma <= pause_sigma_max_m, and
    resumes when sigma is back; beyond either it aborts. pause_gain 0.05 rad/m: a loop gain
    v * 0.05 = 1 /s at 20 m/s, below the 1 / tau_gamma (1.15 /s) of the flight-path response.
    flare_margin / flare_lookahead_s: the flare floor of the flight-path command in ALIGN and
    DESCEND, gamma_cmd >= k1 h_pred + gamma_td + flare_margin (rad; k1, gamma_td the vertical
    MPC's touchdown line of 4.2.4, h_pred the height flare_lookahead_s ahead at the current
    sink rate); flare_margin None switches it off (see :meth:`FixedWingSupervisor._flare_floor`);
    flare_over_zone: the height in that line is taken above the planning zone's floor f_b under
    the aircraft (the plateau hs outside the descent area, the slope inside it, the roof at the
    centre), not above the roof only: the same response lag makes a dive onto the plateau
    undershoot it as a dive onto the roof does; flare_ceiling (rad, None: off): the highest
    flight-path command over the planning zone's landing area once the height flare_lookahead_s
    ahead is the roof (see :meth:`FixedWingSupervisor._flare_ceiling`)."""

    replay_max: int = 2
    max_estimate_age_s: float = 0.5
    max_other_age_s: float = 0.5
    gnss_sigma_max_m: float = 0.15
    gnss_grace_s: float = 0.8
    safe_altitude_m: float = 10.0
    climb_gamma: float = math.radians(10.0)  # the vertical MPC's gamma_max: the steepest allowed
    altitude_gain: float = 0.02
    speed_gain: float = 0.5
    lateral_gain: float = 0.02
    danger_tol_m: float = 0.1
    runway_end_m: float = math.inf
    rearm_s: float = 1.0
    max_retries: int = 2
    climb_max: int = 5
    pause_sigma_max_m: float = 0.5
    pause_max_s: float = 30.0
    pause_clearance_m: float = 1.0
    pause_gain: float = 0.05
    zone: Optional[SafetyZone] = None  # the danger zone watched (None: the controller's planning zone)
    flare_margin: Optional[float] = math.radians(0.5)
    flare_lookahead_s: float = 0.8
    flare_over_zone: bool = True
    flare_ceiling: Optional[float] = 0.0

    def __post_init__(self):
        if self.replay_max < 0 or self.max_retries < 0 or self.climb_max < 0:
            raise ValueError("FwSupervisorConfig: replay_max, max_retries and climb_max must be >= 0")
        for name in ("max_estimate_age_s", "max_other_age_s", "gnss_sigma_max_m", "safe_altitude_m",
                     "climb_gamma", "rearm_s", "pause_sigma_max_m", "pause_gain"):
            if not getattr(self, name) > 0:
                raise ValueError(f"FwSupervisorConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if self.flare_margin is not None and not (math.isfinite(self.flare_margin) and self.flare_lookahead_s >= 0):
            raise ValueError(f"FwSupervisorConfig: flare_margin {self.flare_margin!r} must be finite (or None) and "
                             f"flare_lookahead_s {self.flare_lookahead_s!r} >= 0")


@dataclass
class FwSupervisorInput:
    """At time t (s): x_h the horizontal controller state [dx, dy, v_uav, a_uav, chi_uav, x3,
    v_ugv, a_ugv, chi_ugv]; h height above the roof (m); gamma (rad); state_t the time stamp
    of the newest measurement in the estimate; other_age_s age of the newest car data;
    rel_sigma_m horizontal 1-sigma of the relative position; car_x, car_y the car's runway
    position (m)."""

    t: float
    x_h: np.ndarray
    h: float
    gamma: float
    state_t: float
    other_age_s: float = 0.0
    rel_sigma_m: float = 0.0
    car_x: float = 0.0
    car_y: float = 0.0


@dataclass
class FwSupervisorOutput:
    mode: Mode
    command: np.ndarray   # [a_cmd_uav, gamma_cmd, chi_cmd_uav, a_cmd_ugv, chi_cmd_ugv]
    step: object = None   # the controller result of this sample (None if not run)
    replayed: int = 0
    clipped: bool = False


class FixedWingSupervisor:
    """Runs a fixed-wing landing controller (step(x_h, h, gamma) -> FixedWingStep-like with
    status, command, horizontal/vertical MPCResult) inside the Fig 3.2 state machine; call
    ``step`` at the controller rate."""

    def __init__(self, controller, config: FwSupervisorConfig = FwSupervisorConfig()):
        self.ctrl, self.cfg = controller, config
        s = controller.setup
        vc = vertical_config(controller)
        self.zone = config.zone or s.zone
        self.gamma_lim = (vc.u_min, vc.u_max) if vc is not None else (-math.radians(10), math.radians(10))
        self.mode = Mode.ALIGN
        self.retries = self.aborts = self.clipped = self.climbs = 0
        self._climb_out = 0  # consecutive samples bridged by climbing (infeasible vertical QP)
        self.pauses = 0  # descents paused on a poor relative position
        self._paused = False
        self.events: list[Event] = []
        self._plan = None
        self._plan_age = 0
        self._bad_gnss_since: Optional[float] = None
        self._healthy_since: Optional[float] = None
        self._last_t = -math.inf
        self._last_cmd = None
        self.refused_steps = 0
        self._refused = ""          # why this sample's input was refused ('' = usable)
        self._blind = (0.0, 0.0)    # (height above the roof m, ground speed m/s): last usable, h dead-reckoned

    @property
    def abort_reasons(self) -> list[str]:
        return [e.reason for e in self.events if e.mode in (Mode.ABORT.value, Mode.FAILED.value)]

    def _transition(self, t: float, mode: Mode, reason: str) -> None:
        self.events.append(Event(t, "mode", mode.value, reason))
        self.mode = mode

    def abort(self, t: float, reason: str) -> None:
        self.aborts += 1
        self._plan, self._plan_age, self._climb_out, self._paused = None, 0, 0, False
        self._transition(t, Mode.ABORT, reason)

    def _clip(self, c: np.ndarray) -> tuple[np.ndarray, bool]:
        s = self.ctrl.setup
        a, chi = s.accel_limit, s.course_limit
        lo = np.array([-a, self.gamma_lim[0], -chi, -a, -chi])
        hi = np.array([a, self.gamma_lim[1], chi, a, chi])
        if not np.all(np.isfinite(c)):
            # a backstop, never sent (control.inputs keeps the causes out): go around wings level
            if self.mode != Mode.ABORT:
                self.abort(self._last_t, f"non-finite fixed-wing command {c}; climbing wings level")
            c = np.array([0.0, self._blind_gamma(), 0.0, 0.0, 0.0])
        out = np.clip(c, lo, hi)
        return out, bool(np.any(out != c))

    def _safe_command(self, inp: FwSupervisorInput, climb: bool, car_stop: bool = False) -> np.ndarray:
        """Go-around / hold: reference speed, climb or hold the safe altitude, fly the car's
        line; the car returns to its reference speed on the centre line (or brakes)."""
        s, cfg = self.ctrl.setup, self.cfg
        x = np.asarray(inp.x_h, float)
        # match the car's speed (within the UAV's speed range), as the quadcopter supervisor
        # matches the boat's velocity: flying on at the reference speed while the car is
        # faster or slower carries the climbing aircraft out over the zone's slope at low height
        v_target = float(np.clip(x[6], s.v_min, s.v_max))
        a_uav = cfg.speed_gain * (v_target - x[2])
        if climb:
            gam = cfg.climb_gamma
        else:
            lim = math.radians(5.0)
            gam = float(np.clip(cfg.altitude_gain * (cfg.safe_altitude_m - inp.h), -lim, lim))
        chi_uav = -cfg.lateral_gain * (float(x[1]) + inp.car_y)
        a_car = -s.accel_limit if car_stop else cfg.speed_gain * (s.v_ref - x[6])
        chi_car = -cfg.lateral_gain * inp.car_y
        return np.array([a_uav, gam, chi_uav, a_car, chi_car])

    def _health(self, inp: FwSupervisorInput) -> str:
        age = inp.t - inp.state_t
        if not (math.isfinite(age) and -1e-9 <= age <= self.cfg.max_estimate_age_s):
            return f"stale estimate: time stamp {inp.state_t:.3f} s is {age:.3f} s old (max {self.cfg.max_estimate_age_s} s)"
        if not inp.other_age_s <= self.cfg.max_other_age_s:
            return f"stale car data: newest is {inp.other_age_s:.2f} s old (max {self.cfg.max_other_age_s} s)"
        return ""

    def step(self, inp: FwSupervisorInput) -> FwSupervisorOutput:
        t = float(inp.t)
        if not t > self._last_t:
            raise ValueError(f"FixedWingSupervisor.step: time {t} is not after the previous step {self._last_t}")
        dt, self._last_t = t - self._last_t, t
        self._check_input(t, inp, dt)
        if self._refused:
            out = self._refused_step(t, inp)
            out.command, out.clipped = self._clip(out.command)
            self.clipped += int(out.clipped)
            self._last_cmd = out.command
            return out
        if self.mode in (Mode.ALIGN, Mode.DESCEND, Mode.ABORT, Mode.HOLD) and inp.car_x > self.cfg.runway_end_m:
            self._transition(t, Mode.FAILED, f"runway end reached: car at {inp.car_x:.0f} m > {self.cfg.runway_end_m:.0f} m "
                                             f"before touchdown")
        if self.mode in (Mode.ALIGN, Mode.DESCEND):
            out = self._landing_step(t, inp)
            if out.mode in (Mode.ALIGN, Mode.DESCEND):
                out.command[1] = min(max(out.command[1], self._flare_floor(inp)), self._flare_ceiling(inp))
        elif self.mode == Mode.TOUCHDOWN:
            c = self._last_cmd if self._last_cmd is not None else np.zeros(5)
            out = FwSupervisorOutput(Mode.TOUCHDOWN, np.array([0.0, c[1], c[2], 0.0, c[4]]))
        elif self.mode == Mode.FAILED:
            out = FwSupervisorOutput(Mode.FAILED, self._safe_command(inp, climb=inp.h < self.cfg.safe_altitude_m,
                                                                     car_stop=True))
        else:
            out = self._safe_step(t, inp)
        out.command, out.clipped = self._clip(out.command)
        self.clipped += int(out.clipped)
        self._last_cmd = out.command
        return out

    def _check_input(self, t: float, inp: FwSupervisorInput, dt: float) -> None:
        was = self._refused
        self._refused = check_fw_inputs(inp.x_h, inp.h, inp.gamma) or check_supervisor_extra(
            inp.rel_sigma_m, inp.state_t, inp.other_age_s) or check_values("car_x, car_y", (inp.car_x, inp.car_y),
                                                                            CAR_POS)
        if not self._refused:
            self._blind = (float(inp.h), float(np.asarray(inp.x_h, float).ravel()[2]))
            return
        self.refused_steps += 1
        h, v = self._blind
        if self.mode == Mode.ABORT and math.isfinite(dt):
            self._blind = (h + v * math.sin(self._blind_gamma()) * dt, v)
        if not was:
            self.events.append(Event(t, "refused", self.mode.value, f"input refused: {self._refused}"))

    def _blind_gamma(self) -> float:
        return self.cfg.climb_gamma if self.mode == Mode.ABORT and self._blind[0] < self.cfg.safe_altitude_m else 0.0

    def _refused_step(self, t: float, inp: FwSupervisorInput) -> FwSupervisorOutput:
        """A sample without a usable input: replay in ALIGN/DESCEND (then abort); otherwise
        wings level on the runway heading, no acceleration, climbing in ABORT (see module doc)."""
        if self.mode in (Mode.ALIGN, Mode.DESCEND):
            why = f"input refused: {self._refused}"
            cmd = self._replay(t, why)
            if cmd is not None:
                return FwSupervisorOutput(self.mode, cmd, None, replayed=self._plan_age)
            self.abort(t, f"{why}; no plan left to replay (m = {self.cfg.replay_max})")
        if self.mode == Mode.TOUCHDOWN:
            c = self._last_cmd if self._last_cmd is not None else np.zeros(5)
            return FwSupervisorOutput(Mode.TOUCHDOWN, np.array([0.0, c[1], c[2], 0.0, c[4]]))
        self._healthy_since = None
        return FwSupervisorOutput(self.mode, np.array([0.0, self._blind_gamma(), 0.0, 0.0, 0.0]))

    def _safe_step(self, t: float, inp: FwSupervisorInput) -> FwSupervisorOutput:
        cfg = self.cfg
        if self.mode == Mode.ABORT and inp.h >= cfg.safe_altitude_m - 0.5:
            self._transition(t, Mode.HOLD, f"safe altitude {inp.h:.2f} m reached")
            self._healthy_since = None
        if self.mode == Mode.HOLD:
            problem = self._health(inp) or (
                f"relative position sigma {inp.rel_sigma_m:.3f} m > {cfg.gnss_sigma_max_m} m"
                if inp.rel_sigma_m > cfg.gnss_sigma_max_m else "")
            if problem:
                self._healthy_since = None
            elif self._healthy_since is None:
                self._healthy_since = t
            elif t - self._healthy_since >= cfg.rearm_s - 1e-9:
                if self.retries >= cfg.max_retries:
                    self._transition(t, Mode.FAILED, f"giving up after {self.retries} retries")
                    return FwSupervisorOutput(Mode.FAILED, self._safe_command(inp, climb=False, car_stop=True))
                self.retries += 1
                reset_controller(self.ctrl)
                self._bad_gnss_since = None
                self._transition(t, Mode.ALIGN, f"retry {self.retries}: re-approach after the estimate was "
                                                f"healthy for {cfg.rearm_s} s")
        return FwSupervisorOutput(self.mode, self._safe_command(inp, climb=self.mode == Mode.ABORT))

    def _landing_step(self, t: float, inp: FwSupervisorInput) -> FwSupervisorOutput:
        cfg, zone = self.cfg, self.zone
        dx, dy = float(inp.x_h[0]), float(inp.x_h[1])
        r = float(zone.radius(dx, dy))
        if r < zone.ds and self.mode == Mode.ALIGN:
            self._transition(t, Mode.DESCEND, f"inside the descent area (radius {r:.2f} m)")
        elif r >= zone.ds and self.mode == Mode.DESCEND:
            self._transition(t, Mode.ALIGN, f"left the descent area (radius {r:.2f} m)")
        paused = False
        if self.mode == Mode.DESCEND and inp.rel_sigma_m > cfg.gnss_sigma_max_m:
            if self._bad_gnss_since is None:
                self._bad_gnss_since = t
            bad_s = t - self._bad_gnss_since
            if bad_s > cfg.gnss_grace_s:
                if inp.rel_sigma_m > cfg.pause_sigma_max_m or bad_s > cfg.gnss_grace_s + cfg.pause_max_s:
                    self.abort(t, f"GNSS relative position sigma {inp.rel_sigma_m:.3f} m > {cfg.gnss_sigma_max_m} m "
                                  f"for {bad_s:.2f} s during the descent")
                    return self._safe_step(t, inp)
                # a float period the filter bridges (Doppler-aided): pause the descent rather
                # than go around; the approach goes on, the height is held clear of the zone
                paused = True
                if not self._paused:
                    self.pauses += 1
                    self.events.append(Event(t, "pause", self.mode.value, f"descent paused: relative position sigma "
                                             f"{inp.rel_sigma_m:.3f} m > {cfg.gnss_sigma_max_m} m for {bad_s:.2f} s"))
        else:
            self._bad_gnss_since = None
        if self._paused and not paused:
            self.events.append(Event(t, "pause", self.mode.value, "descent resumed"))
        self._paused = paused
        depth = float(max(zone.h_min(dx, dy), 0.0) - inp.h)
        if depth > cfg.danger_tol_m:
            self.abort(t, f"inside the danger zone: {depth:.2f} m deep (dx {dx:.2f}, dy {dy:.2f}, h {inp.h:.2f})")
            return self._safe_step(t, inp)
        stale = self._health(inp)
        step = None
        if not stale:
            step = self.ctrl.step(inp.x_h, inp.h, inp.gamma)
            if step.status.value == "motor_cutoff":
                if r > zone.dl:
                    self.abort(t, f"touchdown height reached off the landing area: {r:.2f} m from the roof centre "
                               f"(> dl {zone.dl} m)")
                    return self._safe_step(t, inp)
                self._transition(t, Mode.TOUCHDOWN, f"touchdown: height above the roof {inp.h:.3f} m, motor cut")
                c = self._last_cmd if self._last_cmd is not None else np.zeros(5)
                return FwSupervisorOutput(Mode.TOUCHDOWN, np.array([0.0, c[1], c[2], 0.0, c[4]]), step)
            if step.ok:
                self._climb_out = 0
                self._store_plan(step)
                cmd = np.asarray(step.command, float).copy()
                if paused:
                    cmd[1] = self._pause_gamma(inp, r)
                return FwSupervisorOutput(self.mode, cmd, step)
            if step.status.value == "infeasible":
                # proved infeasible: an old plan cannot be trusted either
                self._plan, self._plan_age = None, 0
                h = getattr(step, "horizontal", None)
                h_ok = h is not None and h.ok and h.command is not None and getattr(step, "vertical", None) is not None
                if h_ok and self._climb_out < cfg.climb_max:
                    # only the vertical bound cannot be met (e.g. a start or a gust that puts the
                    # aircraft below the zone's slope): the bound is a floor, so climbing is the
                    # direction of feasibility; climb at gamma_max on the fresh horizontal plan
                    self._climb_out += 1
                    self.climbs += 1
                    u = np.asarray(h.command, float)
                    self.events.append(Event(t, "climb", self.mode.value, f"QP infeasible: {_message(step)}; climbing "
                                             f"at gamma {math.degrees(cfg.climb_gamma):.1f} deg on the horizontal "
                                             f"plan ({self._climb_out}/{cfg.climb_max})"))
                    return FwSupervisorOutput(self.mode, np.array([u[0], cfg.climb_gamma, u[1], u[2], u[3]]), step)
                n = f" for {self._climb_out + 1} samples" if self._climb_out else ""
                self.abort(t, f"QP infeasible{n}: {_message(step)}")
                return self._safe_step(t, inp)
        why = stale or f"controller step failed: {step.status.value} ({_message(step)})"
        cmd = self._replay(t, why)
        if cmd is None:
            self.abort(t, f"{why}; no plan left to replay (m = {cfg.replay_max})")
            return self._safe_step(t, inp)
        return FwSupervisorOutput(self.mode, cmd, step, replayed=self._plan_age)

    def _flare_floor(self, inp: FwSupervisorInput) -> float:
        """Lowest flight-path command (rad) near the roof (or the zone floor below, see
        FwSupervisorConfig.flare_over_zone): the touchdown line of 4.2.4,
        gamma >= k1 h + gamma_td, applied to the command at the height h_pred the aircraft
        reaches flare_lookahead_s ahead, plus flare_margin; -inf when off or without a
        vertical MPC (the PD has its own flare law, 3.2).

        The vertical MPC imposes the line on the planned state at the samples, through the
        identified first-order flight-path model (tau_gamma ~0.87 s). The JSBSim Rascal's
        closed loop (TECS reference filter + pitch loop + alpha lag) answers later: it keeps
        going down ~0.1 s after a command is lifted and rises slower, so a plan that rides the
        line with a command far below it (-7 deg at 1.6 m) hit the roof at -3..-7 deg, before the
        next sample could lift the nose. Keeping the command itself on the safe side of the
        line one control period plus the response lag ahead is the flare of a real autopilot
        (the commanded sink shrinks with the height) and holds whatever the plant's lag; on
        the identified model it is almost never active (its plans reach the line from above)."""
        vc = vertical_config(self.ctrl)
        if self.cfg.flare_margin is None or vc is None or not hasattr(vc, "k1"):
            return -math.inf
        vz = float(inp.x_h[2]) * math.sin(inp.gamma)
        floor = 0.0
        if self.cfg.flare_over_zone:
            floor = max(float(vc.zone.h_min(float(inp.x_h[0]), float(inp.x_h[1]))), 0.0)
        h_pred = max(inp.h - floor + self.cfg.flare_lookahead_s * min(vz, 0.0), 0.0)
        return float(vc.k1 * h_pred + vc.td_rate + self.cfg.flare_margin)

    def _flare_ceiling(self, inp: FwSupervisorInput) -> float:
        """Highest flight-path command (rad): flare_ceiling over the landing area of the
        watched zone (radius <= dl) once the height flare_lookahead_s ahead at the current sink rate is
        the roof, else +inf (also when off or without a vertical MPC).

        The vertical MPC's plan ends level on the roof (its terminal set is h = 0), so in the
        last sample before the motor cut it commands a climb (+3 deg at 0.2 m) to flatten the
        first-order model's path. The JSBSim Rascal answers that late: on one start it was still
        sinking at the cut, then ballooned 0.15 m and touched down 1.2 s later while the car drew
        away, 0.5 m off the centre (a crash; measured while tuning the lateral loop). Over 30
        JSBSim starts (seed 1) the ceiling takes the VH-MPC's worst touchdown error from 0.44 m
        to 0.33 m. Over the landing area at touchdown height a climb is only a balloon; a
        go-around is the supervisor's abort, not this command."""
        vc = vertical_config(self.ctrl)
        if self.cfg.flare_ceiling is None or vc is None or not hasattr(vc, "k1"):
            return math.inf
        # the landing area is the watched zone's (where a touchdown counts, see _landing_step),
        # not the tighter planning zone's: between the two (0.3-0.5 m off the centre in the
        # simulator) the vertical MPC's floor is above the roof and it commanded +10 deg at
        # 0.07 m, a balloon to 1.3 m and a second, harder touchdown (JSBSim: 2 of 1 200 starts)
        if float(self.zone.radius(float(inp.x_h[0]), float(inp.x_h[1]))) > self.zone.dl:
            return math.inf
        vz = float(inp.x_h[2]) * math.sin(inp.gamma)
        if inp.h + self.cfg.flare_lookahead_s * min(vz, 0.0) > 0.0:
            return math.inf
        return float(self.cfg.flare_ceiling)

    def _pause_gamma(self, inp: FwSupervisorInput, r: float) -> float:
        """Flight-path angle (rad) of a paused descent: hold the height pause_clearance_m above
        the danger zone at the radius widened by 3 sigma of the relative position."""
        cfg = self.cfg
        h_hold = max(float(self.zone.h_min(r + 3.0 * inp.rel_sigma_m, 0.0)), 0.0) + cfg.pause_clearance_m
        return float(np.clip(cfg.pause_gain * (h_hold - inp.h), -math.radians(5.0), cfg.climb_gamma))

    def _store_plan(self, step) -> None:
        h, v = getattr(step, "horizontal", None), getattr(step, "vertical", None)
        if h is not None and v is not None and h.u_pred is not None and v.u_pred is not None:
            uh, uv = np.asarray(h.u_pred, float), np.asarray(v.u_pred, float).reshape(-1, 1)
            n = min(len(uh), len(uv))
            self._plan = np.column_stack([uh[:n, 0], uv[:n, 0], uh[:n, 1], uh[:n, 2], uh[:n, 3]])
        else:  # a controller without a plan (PD): only its current command can be held
            self._plan = np.asarray(step.command, float)[None, :]
        self._plan_age = 0

    def _replay(self, t: float, why: str) -> Optional[np.ndarray]:
        self._plan_age += 1
        if self._plan is None or self._plan_age > self.cfg.replay_max or self._plan_age >= len(self._plan):
            return None
        self.events.append(Event(t, "replay", self.mode.value, f"{why}; replaying plan sample {self._plan_age}"))
        return self._plan[self._plan_age].copy()


def vertical_config(controller):
    """The controller's vertical MPC configuration (gamma limits, touchdown angle), or None."""
    v = getattr(controller, "vertical", None)
    return getattr(v, "cfg", None) or getattr(controller, "vcfg", None)


def _message(step) -> str:
    for part in (getattr(step, "vertical", None), getattr(step, "horizontal", None)):
        if part is not None and getattr(part, "message", ""):
            return part.message
    return getattr(step, "message", "") or "no message"
