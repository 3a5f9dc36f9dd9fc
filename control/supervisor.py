"""Landing supervisor: the state machine of thesis Fig 3.2 around Algorithm 2,
with the safeguards of section 6.2.1.

Modes: ALIGN (MPC running, drone outside the descent area), DESCEND (MPC
running, inside the +-ds descent area), TOUCHDOWN (motors cut at h <= h_cut),
ABORT (climb to the safe altitude), HOLD (hold the safe altitude until the
estimate is trustworthy again, then retry), FAILED (retries exhausted: hold
the safe altitude and stop trying).

Every sample the supervisor checks, in order: the time stamp of the estimate,
the other vehicle's reliability flag, the GNSS relative-position quality (in
DESCEND), the measured danger zone, and the MPC result. A stale estimate or an
unsolved QP (time or iteration limit, inaccurate) is bridged by replaying the last optimal input sequence for up to
``replay_max`` samples (6.2.1), then the landing is aborted; a QP proved
infeasible aborts at once (the safety bound cannot be met from the current state,
so the old plan cannot be either). Every abort is
logged with a reason (``Supervisor.events``).

Commands leave through a ``VehicleInterface`` with the DJI Matrice 100 command
set of Table 6.2 (roll, pitch, yaw rate, vertical speed); the simulator
implements it, a MAVLink backend can later. No gnss/ or tools/ imports: the
GNSS quality arrives as plain numbers in ``SupervisorInput``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Optional, Protocol

import numpy as np

from .landing import LandingCommand, LandingStep, QuadBoatLandingController, QuadBoatState
from .models.quadboat import G


class Mode(str, Enum):
    ALIGN = "align"
    DESCEND = "descend"
    TOUCHDOWN = "touchdown"
    ABORT = "abort"
    HOLD = "hold"
    FAILED = "failed"


@dataclass(frozen=True)
class M100Limits:
    """DJI Matrice 100 SDK command limits (thesis Table 6.2): rad, rad/s, m/s, m."""

    attitude_max: float = math.radians(35.0)
    yaw_rate_max: float = 5.0 / 6.0 * math.pi
    vz_min: float = -5.0
    vz_max: float = 5.0
    altitude_min: float = 0.0
    altitude_max: float = 120.0
    horizontal_speed_max: float = 30.0


@dataclass(frozen=True)
class DroneCommand:
    """One M100 command: roll phi, pitch theta (rad, FLU ZYX), yaw rate (rad/s), vertical speed (m/s, up)."""

    phi: float
    theta: float
    psidot: float
    vz: float
    motors_off: bool = False


@dataclass(frozen=True)
class BoatCommand:
    """Boat speed (m/s) and absolute course (rad, from east CCW)."""

    v: float
    chi: float


def clamp_m100(cmd: DroneCommand, lim: M100Limits = M100Limits()) -> tuple[DroneCommand, bool]:
    """The command clipped to Table 6.2; second value True when anything was clipped."""
    a = lim.attitude_max
    out = DroneCommand(float(np.clip(cmd.phi, -a, a)), float(np.clip(cmd.theta, -a, a)),
                       float(np.clip(cmd.psidot, -lim.yaw_rate_max, lim.yaw_rate_max)),
                       float(np.clip(cmd.vz, lim.vz_min, lim.vz_max)), cmd.motors_off)
    if not all(math.isfinite(v) for v in (cmd.phi, cmd.theta, cmd.psidot, cmd.vz)):
        raise ValueError(f"non-finite drone command {cmd}")
    return out, out != cmd


class VehicleInterface(Protocol):
    """Where the supervisor's commands go (simulator now, MAVLink/DJI SDK later)."""

    def send_drone(self, t: float, cmd: DroneCommand) -> None: ...

    def send_boat(self, t: float, cmd: BoatCommand) -> None: ...


@dataclass
class SupervisorConfig:
    """replay_max: m of 6.2.1 (samples of the last plan that may be replayed);
    max_estimate_age_s: oldest acceptable estimate time stamp; gnss_sigma_max_m: worst
    acceptable horizontal relative-position standard deviation during the descent, and
    gnss_grace_s how long it may be exceeded (a float solution passes through briefly);
    max_other_age_s: oldest acceptable data from the other vehicle (link delay plus a lost
    packet or two); safe_altitude_m: abort target above the deck; climb_rate: abort climb (m/s);
    velocity_gain: 1/s of the boat-velocity matching while aborted;
    danger_tol_m: measured depth inside the danger zone that triggers an abort;
    rearm_s: time the estimate must be healthy in HOLD before a retry; max_retries."""

    replay_max: int = 5
    max_estimate_age_s: float = 0.15
    max_other_age_s: float = 0.3
    gnss_sigma_max_m: float = 0.15
    gnss_grace_s: float = 0.5
    safe_altitude_m: float = 5.0
    climb_rate: float = 3.0
    velocity_gain: float = 1.0
    altitude_gain: float = 1.0
    danger_tol_m: float = 0.1
    rearm_s: float = 1.0
    max_retries: int = 2
    limits: M100Limits = field(default_factory=M100Limits)

    def __post_init__(self):
        if self.replay_max < 0 or self.max_retries < 0:
            raise ValueError("SupervisorConfig: replay_max and max_retries must be >= 0")
        for name in ("max_estimate_age_s", "max_other_age_s", "gnss_sigma_max_m", "safe_altitude_m", "climb_rate", "rearm_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SupervisorConfig.{name} must be > 0, got {getattr(self, name)!r}")


@dataclass
class SupervisorInput:
    """What the supervisor sees at time t (s).

    state: the estimate for the controller (QuadBoatState, h above the mean deck level);
    state_t: the time stamp of that estimate; other_reliable: the EKF's flag for the other
    vehicle; other_age_s: age (s) of the newest data received from the other vehicle (a
    link outage makes it grow); rel_sigma_m: horizontal 1-sigma of the relative position (m, from the GNSS
    solution or the filter); heave/heave_rate: predicted deck motion for stages 0..N or None."""

    t: float
    state: QuadBoatState
    state_t: float
    other_reliable: bool = True
    rel_sigma_m: float = 0.0
    heave: Optional[np.ndarray] = None
    heave_rate: Optional[np.ndarray] = None
    other_age_s: float = 0.0


@dataclass(frozen=True)
class Event:
    t: float
    kind: str      # "mode" (a transition) or "replay"
    mode: str
    reason: str


@dataclass
class SupervisorOutput:
    mode: Mode
    drone: DroneCommand
    boat: BoatCommand
    step: Optional[LandingStep]  # the controller result of this sample (None if not run)
    replayed: int = 0            # index into the replayed plan (0 = fresh plan)
    clipped: bool = False


class Supervisor:
    """Runs the landing controller inside the Fig 3.2 state machine; call ``step`` at the
    controller rate (the controller's dt)."""

    def __init__(self, controller: QuadBoatLandingController, vehicle: VehicleInterface,
                 config: SupervisorConfig = SupervisorConfig()):
        self.ctrl = controller
        self.vehicle = vehicle
        self.cfg = config
        self.mode = Mode.ALIGN
        self.retries = 0
        self.aborts = 0
        self.events: list[Event] = []
        self._plan = None          # (u_h (N, 4), u_v (N, 1)) of the last verified solution
        self._plan_age = 0
        self._bad_gnss_since: float | None = None
        self._healthy_since: float | None = None
        self._last_t = -math.inf
        self.clipped = 0

    # ------------------------------------------------------------------ helpers
    def _transition(self, t: float, mode: Mode, reason: str) -> None:
        self.events.append(Event(t, "mode", mode.value, reason))
        self.mode = mode

    def abort(self, t: float, reason: str, inp: SupervisorInput) -> None:
        self.aborts += 1
        self._plan, self._plan_age = None, 0
        self._transition(t, Mode.ABORT, reason)

    @property
    def abort_reasons(self) -> list[str]:
        return [e.reason for e in self.events if e.mode == Mode.ABORT.value]

    def _boat_nominal(self) -> BoatCommand:
        s = self.ctrl.setup
        return BoatCommand(s.v_ref, s.psi0)

    def _height_above_deck(self, inp: SupervisorInput) -> float:
        hv0 = 0.0 if inp.heave is None else float(np.asarray(inp.heave).ravel()[0])
        return float(inp.state.h) - hv0

    def _safe_flight(self, inp: SupervisorInput, climb: bool) -> DroneCommand:
        """Climb to (or hold) the safe altitude above the deck while matching the boat's
        velocity as last estimated, so that the drone neither drifts out over the danger
        zone's slope nor towards the deck while it climbs (a level drone would fall behind
        the boat by the drag). Small-angle inverse of 3.18 for the attitude."""
        q = self.ctrl.setup.quad
        psi = float(inp.state.psi)
        x = np.asarray(inp.state.x_h, float)
        v = x[2:4]
        chi = self.ctrl.setup.psi0 + float(x[9])
        v_boat = float(x[8]) * np.array([math.cos(chi), math.sin(chi)])
        a = self.cfg.velocity_gain * (v_boat - v) + np.array([q.kd_x * v[0], q.kd_y * v[1]])
        c, s = math.cos(psi), math.sin(psi)
        theta = (c * a[0] + s * a[1]) / G
        phi = (s * a[0] - c * a[1]) / G
        lim = self.ctrl.setup.attitude_limit
        err = self.cfg.safe_altitude_m - self._height_above_deck(inp)
        vz = self.cfg.climb_rate if climb else float(np.clip(self.cfg.altitude_gain * err, -1.0, 1.0))
        yaw_err = (self.ctrl.setup.psi0 - psi + math.pi) % (2 * math.pi) - math.pi
        return DroneCommand(float(np.clip(phi, -lim, lim)), float(np.clip(theta, -lim, lim)),
                            float(self.ctrl.setup.yaw_gain * yaw_err), vz)

    def _estimate_healthy(self, inp: SupervisorInput) -> str:
        """'' when the estimate may be used, else the reason it may not."""
        age = inp.t - inp.state_t
        if not (math.isfinite(age) and -1e-9 <= age <= self.cfg.max_estimate_age_s):
            return f"estimate time stamp {inp.state_t:.3f} s is {age:.3f} s old (max {self.cfg.max_estimate_age_s} s)"
        if not inp.other_reliable:
            return "estimate of the other vehicle unreliable (no recent aiding)"
        if not inp.other_age_s <= self.cfg.max_other_age_s:
            return f"newest data of the other vehicle is {inp.other_age_s:.2f} s old (max {self.cfg.max_other_age_s} s)"
        return ""

    def _replay(self, t: float, why: str, inp: SupervisorInput) -> Optional[DroneCommand]:
        """Next input of the last optimal sequence, or None when m samples are used up."""
        self._plan_age += 1
        if self._plan is None or self._plan_age > self.cfg.replay_max or self._plan_age >= len(self._plan[0]):
            return None
        self.events.append(Event(t, "replay", self.mode.value, f"{why}; replaying plan sample {self._plan_age}"))
        uh, uv = self._plan[0][self._plan_age], self._plan[1][self._plan_age]
        self._replay_boat = BoatCommand(float(uh[2]), self.ctrl.setup.psi0 + float(uh[3]))
        return DroneCommand(float(uh[0]), float(uh[1]), 0.0, float(uv[0]))

    # ------------------------------------------------------------------ main
    def step(self, inp: SupervisorInput) -> SupervisorOutput:
        t = float(inp.t)
        if not t > self._last_t:
            raise ValueError(f"Supervisor.step: time {t} is not after the previous step {self._last_t}")
        self._last_t = t
        if self.mode in (Mode.ALIGN, Mode.DESCEND):
            out = self._landing_step(t, inp)
        elif self.mode == Mode.TOUCHDOWN:
            out = SupervisorOutput(Mode.TOUCHDOWN, DroneCommand(0.0, 0.0, 0.0, 0.0, True), self._boat_nominal(), None)
        else:
            out = self._safe_step(t, inp)
        cmd, clipped = clamp_m100(out.drone, self.cfg.limits)
        out.drone, out.clipped = cmd, clipped
        self.clipped += int(clipped)
        self.vehicle.send_drone(t, cmd)
        self.vehicle.send_boat(t, out.boat)
        return out

    def _safe_step(self, t: float, inp: SupervisorInput) -> SupervisorOutput:
        h = self._height_above_deck(inp)
        if self.mode == Mode.ABORT and h >= self.cfg.safe_altitude_m - 0.1:
            self._transition(t, Mode.HOLD, f"safe altitude {h:.2f} m reached")
            self._healthy_since = None
        if self.mode == Mode.HOLD:
            problem = self._estimate_healthy(inp) or (
                f"relative position sigma {inp.rel_sigma_m:.3f} m > {self.cfg.gnss_sigma_max_m} m"
                if inp.rel_sigma_m > self.cfg.gnss_sigma_max_m else "")
            if problem:
                self._healthy_since = None
            elif self._healthy_since is None:
                self._healthy_since = t
            elif t - self._healthy_since >= self.cfg.rearm_s - 1e-9:
                if self.retries >= self.cfg.max_retries:
                    self._transition(t, Mode.FAILED, f"giving up after {self.retries} retries")
                else:
                    self.retries += 1
                    reset_controller(self.ctrl)
                    self._bad_gnss_since = None
                    self._transition(t, Mode.ALIGN, f"retry {self.retries}: estimate healthy for "
                                                    f"{self.cfg.rearm_s} s")
        climb = self.mode == Mode.ABORT
        return SupervisorOutput(self.mode, self._safe_flight(inp, climb), self._boat_nominal(), None)

    def _landing_step(self, t: float, inp: SupervisorInput) -> SupervisorOutput:
        cfg = self.cfg
        st = inp.state
        dx, dy = float(st.x_h[0]), float(st.x_h[1])
        zone = self.ctrl.vertical.cfg.zone
        inside = float(zone.radius(dx, dy)) < zone.ds
        if inside and self.mode == Mode.ALIGN:
            self._transition(t, Mode.DESCEND, f"inside the descent area (radius {float(zone.radius(dx, dy)):.2f} m)")
        elif not inside and self.mode == Mode.DESCEND:
            self._transition(t, Mode.ALIGN, f"left the descent area (radius {float(zone.radius(dx, dy)):.2f} m)")

        if not inp.other_reliable:
            self.abort(t, "estimate of the other vehicle unreliable (no recent aiding)", inp)
            return self._safe_step(t, inp)
        if self.mode == Mode.DESCEND and inp.rel_sigma_m > cfg.gnss_sigma_max_m:
            if self._bad_gnss_since is None:
                self._bad_gnss_since = t
            if t - self._bad_gnss_since > cfg.gnss_grace_s:
                self.abort(t, f"GNSS relative position sigma {inp.rel_sigma_m:.3f} m > {cfg.gnss_sigma_max_m} m "
                              f"for {t - self._bad_gnss_since:.2f} s during the descent", inp)
                return self._safe_step(t, inp)
        else:
            self._bad_gnss_since = None
        h_rel = self._height_above_deck(inp)
        depth = float(max(zone.h_min(dx, dy), 0.0) - h_rel)
        if depth > cfg.danger_tol_m:
            self.abort(t, f"inside the danger zone by {depth:.2f} m (dx {dx:.2f}, dy {dy:.2f}, h {h_rel:.2f})", inp)
            return self._safe_step(t, inp)

        stale = self._estimate_healthy(inp)
        step = None
        if not stale:
            step = self.ctrl.step(st, inp.heave, inp.heave_rate)
            if step.status.value == "motor_cutoff":
                r = float(zone.radius(dx, dy))
                if r > zone.dl:
                    # Fig 3.2: landing completes only when close; off the landing area go around
                    self.abort(t, f"touchdown height reached {r:.2f} m from the deck centre (> dl {zone.dl} m)", inp)
                    return self._safe_step(t, inp)
                self._transition(t, Mode.TOUCHDOWN, f"touchdown: height above deck {h_rel:.3f} m, motors cut")
                return SupervisorOutput(Mode.TOUCHDOWN, DroneCommand(0.0, 0.0, 0.0, 0.0, True), self._boat_nominal(),
                                        step)
            if step.ok:
                self._plan = (step.horizontal.u_pred, step.vertical.u_pred)
                self._plan_age = 0
                return SupervisorOutput(self.mode, _drone_of(step.command), _boat_of(step.command), step)
            if step.status.value == "infeasible":
                # proved infeasible: the safety constraint cannot be met from here, so an old
                # plan cannot be trusted either; climbing is the only safe action
                self.abort(t, f"QP infeasible: {step.message}", inp)
                return self._safe_step(t, inp)
        why = stale or f"controller step failed: {step.status.value} ({step.message})"
        cmd = self._replay(t, why, inp)
        if cmd is None:
            self.abort(t, f"{why}; no plan left to replay (m = {cfg.replay_max})", inp)
            return self._safe_step(t, inp)
        return SupervisorOutput(self.mode, cmd, self._replay_boat, step, replayed=self._plan_age)


def reset_controller(ctrl) -> None:
    """Forget controller memory before a retry (its own reset() if it has one, else restart
    the disturbance observer, whose estimate is stale after an abort)."""
    if hasattr(ctrl, "reset"):
        ctrl.reset()
    elif hasattr(ctrl, "_observer_started"):
        ctrl._observer_started = False


def _drone_of(c: LandingCommand) -> DroneCommand:
    return DroneCommand(c.phi, c.theta, c.psidot, c.vz, c.motors_off)


def _boat_of(c: LandingCommand) -> BoatCommand:
    return BoatCommand(c.v_usv, c.chi_usv)
