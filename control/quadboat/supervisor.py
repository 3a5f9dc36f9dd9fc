"""Landing supervisor: the state machine of thesis Fig 3.2 around Algorithm 2,
with the safeguards of section 6.2.1.

Modes: ALIGN (MPC running, drone outside the descent area), DESCEND (MPC
running, inside the +-ds descent area), PAUSE (inside the descent area with a
relative-position estimate too uncertain to descend on, or a plan contradicted by an
unexplained acceleration: the horizontal MPC keeps aligning, the height above the deck
is held or raised, and never climbs slower than the vertical MPC's own command), TOUCHDOWN (motors cut at h <= h_cut),
ABORT (climb to the safe altitude), HOLD (hold the safe altitude until the
estimate is trustworthy again, then retry), FAILED (retries exhausted: hold
the safe altitude and stop trying).

Every sample the supervisor checks, in order: the time stamp of the estimate,
the other vehicle's reliability flag, the relative-position uncertainty (in
DESCEND/PAUSE), the measured danger zone, and the MPC result. A stale estimate or an
unsolved QP (time or iteration limit, inaccurate) is bridged by replaying the last optimal input sequence for up to
``replay_max`` samples (6.2.1), then the landing is aborted. A vertical QP proved
infeasible (the altitude bound of the horizontal plan cannot be met from the current
state, so the old plan cannot be trusted either) is bridged for up to ``replay_max``
samples by climbing at the vertical MPC's full rate on the fresh horizontal plan: the
bound is a lower bound on the altitude, so climbing is the direction of feasibility,
and the measured danger-zone check still aborts if the drone is actually inside. A
horizontal QP proved infeasible aborts at once. Every abort is logged with a reason
(``Supervisor.events``).

Refused input (control.inputs: a non-finite or implausible state, deck prediction, sigma or
time stamp, as a faulty estimator or a corrupted message delivers). Nothing is computed from
it: in the landing modes it is bridged like a stale estimate (replay for up to
``replay_max`` samples, then abort), never a motor cut; in ABORT the drone climbs level at
``climb_rate`` until the height dead-reckoned from the last usable estimate on the commanded
climb reaches the safe altitude, then holds; HOLD and FAILED hold level. The first sample of
every run of refusals is logged (event kind "refused"); ``refused_steps`` counts them.

Relative-position quality (6.2.1: abort on a GNSS relative-position quality below a
threshold). ``rel_sigma_m`` is the horizontal 1-sigma of the relative position the
controller actually uses (the filter's). A float RTK period makes it grow slowly (the
filter dead-reckons on IMU and Doppler; measured ~1.5 cm/s in the simulator) rather
than jump to the float solution's own ~0.3 m. Above ``gnss_sigma_max_m`` the descent
pauses at a height that clears the danger zone dilated by ``pause_sigma_k`` sigmas; it
resumes when the uncertainty is back. Only an estimate too poor to keep the drone over
the deck (``gnss_sigma_abort_m``) or a pause longer than ``pause_max_s`` aborts.

Unmodelled disturbance (a wind gust). The MPC's prediction models no wind, and a
gust stronger than the drone's attitude authority pushes it out over the danger zone's
slope faster than the vertical plan can climb: the vertical QP turns infeasible ~0.8 s
after the gust sets in, at a height where the slope demands ~2.7 m of climb per metre of
drift. The gust shows first in the plan's own prediction: the measured drone velocity
departs from the velocity the last fresh horizontal plan predicted for this sample. An
unexplained horizontal acceleration above ``dist_accel_max`` pauses the descent at once
(the plan it rests on is wrong); the paused height then also clears the zone at the
position the current relative velocity reaches within ``pause_lookahead_s``, which
makes the drone climb while it is being pushed out. The descent resumes when the
prediction has matched the measurements for ``dist_settle_s``.

Commands leave through a ``VehicleInterface`` with the DJI Matrice 100 command
set of Table 6.2 (roll, pitch, yaw rate, vertical speed); the simulator
implements it, a MAVLink backend can later. No gnss/ or tools/ imports: the
GNSS quality arrives as plain numbers in ``SupervisorInput``.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from control.inputs import check_command, check_quad_inputs, check_supervisor_extra
from control.quadboat.controller import (LandingCommand, LandingStep, QuadBoatLandingController,
                                         compose_command)
from control.quadboat.model import G
# the interface types live in control.quadboat.supervisor_types and the command set in control.quadboat.vehicle;
# both importable from here as before
from control.quadboat.supervisor_types import SupervisorConfig, SupervisorInput, SupervisorOutput  # noqa: F401
from control.quadboat.vehicle import BoatCommand, DroneCommand, M100Limits, VehicleInterface, clamp_m100  # noqa: F401
from control.supervision import Event, Mode
from control.supervision import reset_controller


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
        self._started = False      # a first plan was made (the first attempt has begun)
        self._plan_age = 0
        self._bad_gnss_since: float | None = None
        self._pause_since = 0.0
        self._pause_h = 0.0        # height above the deck held while paused (m)
        self._climb_out = 0        # consecutive samples bridged by climbing (infeasible vertical QP)
        self._healthy_since: float | None = None
        self._last_t = -math.inf
        self.clipped = 0
        self._pred_v = None        # (t, drone velocity (2,) m/s) the last fresh plan predicted for its next sample
        self._dist_t = -math.inf   # last time an unexplained acceleration above dist_accel_max was seen
        self._dist_a = 0.0         # ... and that acceleration (m/s^2)
        self.unexplained_accel = math.nan  # m/s^2 at the last sample (nan: no prediction to compare with)
        self.refused_steps = 0     # samples whose input control.inputs refused
        self._refused = ""         # why this sample's input was refused ('' = usable)
        self._blind_h = 0.0        # height above the deck (m): the last usable one, then dead-reckoned

    # ------------------------------------------------------------------ helpers
    def _transition(self, t: float, mode: Mode, reason: str) -> None:
        self.events.append(Event(t, "mode", mode.value, reason))
        self.mode = mode

    def abort(self, t: float, reason: str, inp: SupervisorInput) -> None:
        self.aborts += 1
        self._plan, self._plan_age, self._climb_out = None, 0, 0
        self._pred_v = None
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

    def _safe_flight(self, inp: SupervisorInput, climb: bool, hold_height: bool = False) -> DroneCommand:
        """Climb to (or hold) the safe altitude above the deck while matching the boat's
        velocity as last estimated, so that the drone neither drifts out over the danger
        zone's slope nor towards the deck while it climbs (a level drone would fall behind
        the boat by the drag). Small-angle inverse of 3.18 for the attitude. hold_height:
        keep the present height instead (vz 0)."""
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
        if hold_height:
            vz = 0.0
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
        """Next input of the last optimal sequence, or None when m samples are used up
        (paused: the horizontal inputs with the height hold)."""
        self._plan_age += 1
        if self._plan is None or self._plan_age > self.cfg.replay_max or self._plan_age >= len(self._plan[0]):
            return None
        self.events.append(Event(t, "replay", self.mode.value, f"{why}; replaying plan sample {self._plan_age}"))
        uh, uv = self._plan[0][self._plan_age], self._plan[1][self._plan_age]
        self._replay_boat = BoatCommand(float(uh[2]), self.ctrl.setup.psi0 + float(uh[3]))
        vz = float(uv[0])
        if self.mode == Mode.PAUSE:  # never lower than the pause's hold (or, without an input, level)
            vz = max(0.0 if self._refused else self._pause_vz(inp), vz)
        return DroneCommand(float(uh[0]), float(uh[1]), 0.0, vz)

    def _pause_vz(self, inp: SupervisorInput) -> float:
        """Vertical speed (m/s) that holds the paused height above the predicted deck: the
        height at the pause, raised to clear the planning zone's bound at the estimated
        radius dilated by pause_sigma_k sigmas (the drone may be that far out)."""
        cfg, zone = self.cfg, self.ctrl.vertical.cfg.zone
        x = inp.state.x_h
        chi = self.ctrl.setup.psi0 + float(x[9])
        T = cfg.pause_lookahead_s
        # where the current relative velocity carries the drone (a gust pushes it outwards)
        ahead = (float(x[0]) + T * (float(x[2]) - float(x[8]) * math.cos(chi)),
                 float(x[1]) + T * (float(x[3]) - float(x[8]) * math.sin(chi)))
        r = max(float(zone.radius(x[0], x[1])), float(zone.radius(*ahead)))
        r += cfg.pause_sigma_k * min(float(inp.rel_sigma_m), 1e3)
        need = max(float(zone.h_min(r, 0.0)), 0.0) + cfg.pause_clearance_m
        self._pause_h = max(self._pause_h, need)
        deck_rate = 0.0 if inp.heave_rate is None else float(np.asarray(inp.heave_rate).ravel()[0])
        err = self._pause_h - self._height_above_deck(inp)
        return float(np.clip(deck_rate + cfg.altitude_gain * err, -1.0, self._pause_climb_max()))

    def _pause_climb_max(self) -> float:
        """Fastest climb (m/s) while paused. The controller keeps running in PAUSE and
        corrects its attitude for the vertical acceleration its own vertical plan commands
        (4.15); from a climb faster than k_w u_min + tau_w (g - 0.1) its fastest descent
        command asks for more than free fall, which compose_command can only bound (at
        -0.9 g, attitude saturated). Holding below that keeps the paused controller's
        resumed descent within what the thrust can follow."""
        q, vc = self.ctrl.setup.quad, self.ctrl.vertical.cfg
        return float(min(self.cfg.climb_rate, 0.95 * (q.k_w * vc.u_min + q.tau_w * (G - 0.1))))

    def _quality(self, inp: SupervisorInput) -> str:
        q = f", RTK {inp.gnss_quality}" if inp.gnss_quality else ""
        return f"relative position sigma {inp.rel_sigma_m:.3f} m{q}"

    def _check_unexplained_accel(self, t: float, inp: SupervisorInput) -> None:
        """Compare the measured drone velocity with the one the last fresh horizontal plan
        predicted for this sample; remember when the difference, as an acceleration over the
        elapsed time, exceeded dist_accel_max (a disturbance the model does not know)."""
        pred, self._pred_v = self._pred_v, None
        self.unexplained_accel = math.nan
        if pred is None:
            return
        t_pred, v_pred = pred
        dt = t - t_pred
        if not 0.0 < dt <= 1.5 * self.ctrl.setup.dt:
            return  # a skipped sample: the one-step prediction is not for now
        v = np.asarray(inp.state.x_h, float)[2:4]
        self.unexplained_accel = a = float(np.hypot(*(v - v_pred))) / dt
        if a > self.cfg.dist_accel_max:
            self._dist_t, self._dist_a = t, a

    def _remember_prediction(self, t: float, step: LandingStep) -> None:
        X = None if step.horizontal is None else step.horizontal.x_pred
        if X is not None and np.ndim(X) == 2 and X.shape[0] >= 2 and X.shape[1] >= 4:
            self._pred_v = (t, np.array(X[1, 2:4], float))

    def _check_estimate_quality(self, t: float, inp: SupervisorInput) -> bool:
        """Descend / pause / abort on the relative-position uncertainty and on an unexplained
        acceleration (DESCEND and PAUSE only: outside the descent area the drone keeps the
        zone's plateau height anyway). True when the landing was aborted."""
        cfg = self.cfg
        if self.mode not in (Mode.DESCEND, Mode.PAUSE):
            self._bad_gnss_since = None
            return False
        sigma = float(inp.rel_sigma_m)
        gnss_ok = sigma <= cfg.gnss_sigma_max_m
        if gnss_ok:
            self._bad_gnss_since = None
        elif self._bad_gnss_since is None:
            self._bad_gnss_since = t
        gust = t - self._dist_t < cfg.dist_settle_s - 1e-9
        if self.mode == Mode.PAUSE:
            if gnss_ok and not gust:
                self._transition(t, Mode.DESCEND, f"descent resumed: {self._quality(inp)} <= {cfg.gnss_sigma_max_m} m, "
                                                  f"plan prediction matched for {cfg.dist_settle_s} s, "
                                                  f"after {t - self._pause_since:.1f} s")
                return False
        elif not gnss_ok and t - self._bad_gnss_since >= cfg.gnss_grace_s - 1e-9:
            self._pause_since, self._pause_h = t, self._height_above_deck(inp)
            self._transition(t, Mode.PAUSE, f"descent paused at {self._pause_h:.2f} m: {self._quality(inp)} > "
                                            f"{cfg.gnss_sigma_max_m} m")
        elif gust:
            self._pause_since, self._pause_h = t, self._height_above_deck(inp)
            self._transition(t, Mode.PAUSE, f"descent paused at {self._pause_h:.2f} m: unexplained horizontal "
                                            f"acceleration {self._dist_a:.2f} m/s^2 > "
                                            f"{cfg.dist_accel_max} m/s^2 {t - self._dist_t:.1f} s ago (gust)")
        if self.mode == Mode.PAUSE:
            if sigma > cfg.gnss_sigma_abort_m:
                self.abort(t, f"GNSS {self._quality(inp)} > {cfg.gnss_sigma_abort_m} m while paused", inp)
                return True
            if t - self._pause_since > cfg.pause_max_s:
                why = f"GNSS {self._quality(inp)} > {cfg.gnss_sigma_max_m} m" if not gnss_ok else \
                    "unexplained horizontal acceleration"
                self.abort(t, f"{why} for {t - self._pause_since:.1f} s (pause limit {cfg.pause_max_s} s)", inp)
                return True
        return False

    # ------------------------------------------------------------------ main
    def step(self, inp: SupervisorInput) -> SupervisorOutput:
        t = float(inp.t)
        if not t > self._last_t:
            raise ValueError(f"Supervisor.step: time {t} is not after the previous step {self._last_t}")
        dt, self._last_t = t - self._last_t, t
        self._check_input(t, inp, dt)
        if self.mode in (Mode.ALIGN, Mode.DESCEND, Mode.PAUSE):
            out = self._landing_step(t, inp)
        elif self.mode == Mode.TOUCHDOWN:
            out = SupervisorOutput(Mode.TOUCHDOWN, DroneCommand(0.0, 0.0, 0.0, 0.0, True), self._boat_nominal(), None)
        else:
            out = self._safe_step(t, inp)
        bad = check_command(out.drone, ("phi", "theta", "psidot", "vz"), "drone command") or \
            check_command(out.boat, ("v", "chi"), "boat command")
        if bad:  # a backstop: never sent (control.inputs keeps the causes out)
            if self.mode != Mode.ABORT:
                self.abort(t, f"{bad}; climbing level", inp)
            out = SupervisorOutput(self.mode, self._blind_flight(), self._boat_nominal(), out.step)
        cmd, clipped = clamp_m100(out.drone, self.cfg.limits)
        out.drone, out.clipped = cmd, clipped
        self.clipped += int(clipped)
        self.vehicle.send_drone(t, cmd)
        self.vehicle.send_boat(t, out.boat)
        return out

    def _check_input(self, t: float, inp: SupervisorInput, dt: float) -> None:
        """Refuse (and log the first of a run of) inputs control.inputs rejects; keep the height
        above the deck for flying without them (dead-reckoned on the commanded climb)."""
        was = self._refused
        self._refused = check_quad_inputs(inp.state, inp.heave, inp.heave_rate) or check_supervisor_extra(
            inp.rel_sigma_m, inp.state_t, inp.other_age_s)
        if not self._refused:
            self._blind_h = self._height_above_deck(inp)
            return
        self.refused_steps += 1
        if self.mode == Mode.ABORT and math.isfinite(dt):
            self._blind_h += self._blind_climb() * dt
        if not was:
            self.events.append(Event(t, "refused", self.mode.value, f"input refused: {self._refused}"))

    def _blind_climb(self) -> float:
        return self.cfg.climb_rate if self._blind_h < self.cfg.safe_altitude_m else 0.0

    def _blind_flight(self) -> DroneCommand:
        """Without a usable estimate: level, no yaw rate; in ABORT climb to the dead-reckoned
        safe altitude, otherwise hold the height."""
        return DroneCommand(0.0, 0.0, 0.0, self._blind_climb() if self.mode == Mode.ABORT else 0.0)

    def _safe_step(self, t: float, inp: SupervisorInput) -> SupervisorOutput:
        if self._refused:
            self._healthy_since = None
            return SupervisorOutput(self.mode, self._blind_flight(), self._boat_nominal(), None)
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
                    self._bad_gnss_since, self._dist_t = None, -math.inf
                    self._transition(t, Mode.ALIGN, f"retry {self.retries}: estimate healthy for "
                                                    f"{self.cfg.rearm_s} s")
        climb = self.mode == Mode.ABORT
        return SupervisorOutput(self.mode, self._safe_flight(inp, climb), self._boat_nominal(), None)

    def _refused_landing_step(self, t: float, inp: SupervisorInput) -> SupervisorOutput:
        """A landing-mode sample without a usable input: as a stale estimate (nothing from the
        input is used, the controller is not run)."""
        self._pred_v, self.unexplained_accel = None, math.nan
        if not self._started:
            return SupervisorOutput(self.mode, self._blind_flight(), self._boat_nominal(), None)
        why = f"input refused: {self._refused}"
        cmd = self._replay(t, why, inp)
        if cmd is None:
            self.abort(t, f"{why}; no plan left to replay (m = {self.cfg.replay_max})", inp)
            return self._safe_step(t, inp)
        return SupervisorOutput(self.mode, cmd, self._replay_boat, None, replayed=self._plan_age)

    def _landing_step(self, t: float, inp: SupervisorInput) -> SupervisorOutput:
        if self._refused:
            return self._refused_landing_step(t, inp)
        cfg = self.cfg
        st = inp.state
        dx, dy = float(st.x_h[0]), float(st.x_h[1])
        zone = self.ctrl.vertical.cfg.zone
        inside = float(zone.radius(dx, dy)) < zone.ds
        if inside and self.mode == Mode.ALIGN:
            self._transition(t, Mode.DESCEND, f"inside the descent area (radius {float(zone.radius(dx, dy)):.2f} m)")
        elif not inside and self.mode in (Mode.DESCEND, Mode.PAUSE):
            self._transition(t, Mode.ALIGN, f"left the descent area (radius {float(zone.radius(dx, dy)):.2f} m)")

        self._check_unexplained_accel(t, inp)
        if not self._started:
            # Before the first plan, unhealthy inputs (e.g. boat data two lost packets old when
            # the supervisor is engaged) defer the start: an attempt that has not begun is not
            # aborted. The drone holds its height and matches the boat meanwhile.
            problem = self._estimate_healthy(inp)
            if problem:
                if not self.events or self.events[-1].kind != "wait":
                    self.events.append(Event(t, "wait", self.mode.value, f"start deferred: {problem}"))
                return SupervisorOutput(self.mode, self._safe_flight(inp, False, hold_height=True),
                                        self._boat_nominal(), None)
        if not inp.other_reliable:
            self.abort(t, "estimate of the other vehicle unreliable (no recent aiding)", inp)
            return self._safe_step(t, inp)
        if self._check_estimate_quality(t, inp):
            return self._safe_step(t, inp)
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
                self._started = True
                self._plan = (step.horizontal.u_pred, step.vertical.u_pred)
                self._plan_age = 0
                self._climb_out = 0
                self._remember_prediction(t, step)
                cmd = step.command
                if self.mode == Mode.PAUSE:
                    # hold (or raise) the height, but climb as the vertical plan does where the
                    # safety bound along the horizontal plan rises faster than the hold would
                    vz = max(self._pause_vz(inp), float(cmd.vz))
                    cmd = compose_command(self.ctrl.setup, st, step.horizontal.command, vz)
                return SupervisorOutput(self.mode, _drone_of(cmd), _boat_of(cmd), step)
            if step.status.value == "infeasible":
                # proved infeasible: the safety constraint cannot be met from here, so an old
                # plan cannot be trusted either
                self._plan, self._plan_age = None, 0
                h_ok = step.horizontal is not None and step.horizontal.ok and step.horizontal.command is not None
                if h_ok and step.vertical is not None and self._climb_out < cfg.replay_max:
                    # the vertical bound cannot be met: climb (the direction of feasibility) on the
                    # fresh horizontal plan for up to m samples before giving up the attempt
                    self._climb_out += 1
                    # paused, the climb is the pause's own (bounded so that the running controller's
                    # attitude correction stays defined, see _pause_climb_max)
                    vz = self._pause_climb_max() if self.mode == Mode.PAUSE else float(self.ctrl.vertical.cfg.u_max)
                    self.events.append(Event(t, "climb", self.mode.value, f"QP infeasible: {step.message}; climbing at "
                                             f"{vz} m/s on the horizontal plan ({self._climb_out}/{cfg.replay_max})"))
                    cmd = compose_command(self.ctrl.setup, st, step.horizontal.command, vz)
                    self._remember_prediction(t, step)
                    return SupervisorOutput(self.mode, _drone_of(cmd), _boat_of(cmd), step)
                n = f" for {self._climb_out + 1} samples" if self._climb_out else ""
                self.abort(t, f"QP infeasible{n}: {step.message}", inp)
                return self._safe_step(t, inp)
        why = stale or f"controller step failed: {step.status.value} ({step.message})"
        cmd = self._replay(t, why, inp)
        if cmd is None:
            self.abort(t, f"{why}; no plan left to replay (m = {cfg.replay_max})", inp)
            return self._safe_step(t, inp)
        return SupervisorOutput(self.mode, cmd, self._replay_boat, step, replayed=self._plan_age)


def _drone_of(c: LandingCommand) -> DroneCommand:
    return DroneCommand(c.phi, c.theta, c.psidot, c.vz, c.motors_off)


def _boat_of(c: LandingCommand) -> BoatCommand:
    return BoatCommand(c.v_usv, c.chi_usv)
