"""The real-time landing loop of ``coopland fly``: telemetry -> cooperative EKF (50 Hz) ->
supervisor + landing controller (10 Hz) -> MAVLink setpoints, on the runtime clock
(tools.fly.clock), with the failsafes and a flight log of every sample.

Timing. Ticks lie on a fixed grid of the runtime clock; between ticks the loop waits in the
link's select, so messages are read as they arrive. Each controller step logs its scheduled time,
start, duration and deadline (the next tick). A step that ends after its deadline is an
overrun; ticks the loop could not start in time are skipped (never run late in a burst) and
counted as missed. The controller's solvers get a wall-clock budget of ``budget_fraction`` of
the period: a solve that runs out is an unsolved step, which the supervisor bridges by its
replay rule (thesis 6.2.1: the last optimal plan for up to m = 5 samples, then an abort). The
autopilot is left with its last setpoint in between, and with ``GUID_TIMEOUT`` it levels and
holds its altitude by itself if setpoints stop altogether (coopland died, link lost).

Failsafes, checked every controller sample:
* the autopilot left its guided mode or disarmed: stop commanding at once, log, exit
  (tools.fly.vehicle: never fight the pilot);
* vehicle telemetry older than ``vehicle_stale_s``: abort (climb to the safe altitude) — the
  supervisor then holds and retries once the estimate is healthy again; while the vehicle's
  telemetry is that old, or the platform's older than the supervisor's replay can bridge
  (max_other_age_s + replay_max samples), no descent is commanded at all, not even the hold's
  way down to its safe altitude;
* platform data older than the supervisor's limit, an unreliable platform estimate, a relative
  position too uncertain: the supervisor's own rules (replay, pause, abort, retry);
* the supervisor gave up (FAILED), the flight ran out of time, the user interrupted or the
  runtime itself failed: the autopilot is left in a hold that needs no pilot input (ArduCopter
  BRAKE, PX4 LOITER) for the pilot to take over.

Touchdown: at the supervisor's motor cut-off the last attitude is held and the touchdown rate
commanded (tools.fly.vehicle); once the autopilot reports ON_GROUND it is disarmed, and if the
land detector stays silent for ``touchdown_timeout_s`` while the estimate sits on the deck the
motors are cut with a forced disarm (the M100's motor cut of the thesis).
"""
from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import replace

import numpy as np

from control.qp.osqp_solver import SolverSettings
from control.quadboat.controller import QuadBoatSetup, QuadBoatState
from control.quadboat.supervisor import Supervisor, SupervisorConfig
from control.quadboat.vehicle import DroneCommand
from control.supervision import Mode, reset_controller
from tools.fly.estimator import FlightEstimator
from tools.fly.flightlog import FORMAT, VERSION, FlightLog
from tools.fly.frames import LocalFrame
from tools.fly.link import MavLink, mavlink
from tools.fly.options import FlyOptions, FlyOutcome, apply_vertical_limits, make_clock  # noqa: F401
from tools.fly.preflight import FlyRefused, disarm
from tools.fly.telemetry import Telemetry
from tools.onboard import supervisor_input
from tools.sim.controllers import MPC_HORIZON, OFFSET_FREE, PLAN_ZONE, landing_controller

ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
FLYING = (Mode.ALIGN, Mode.DESCEND, Mode.PAUSE)


class FlightRuntime:
    """One landing on a MAVLink vehicle. ``prepare()`` (telemetry, parameters, controller
    warm-up), ``engage()``, ``run()`` -> FlyOutcome; ``close()`` restores what was changed."""

    def __init__(self, link: MavLink, tel: Telemetry, clock, vehicle, platform, opts: FlyOptions,
                 log: FlightLog, meta: dict | None = None, printer=None):
        self.link, self.tel, self.clock, self.vehicle, self.platform = link, tel, clock, vehicle, platform
        self.opts, self.log, self.meta = opts, log, dict(meta or {})
        self.print = printer or (lambda s: None)
        self.dt = 1.0 / opts.ctrl_hz
        self.est_dt = 1.0 / opts.est_hz
        self.n_ctrl = int(round(opts.est_hz / opts.ctrl_hz))
        self._restore: dict = {}
        self.counts: Counter = Counter()
        self.est: FlightEstimator | None = None
        self.sup: Supervisor | None = None
        self.frame_fixed = bool(getattr(platform, "commandable", False))

    # ------------------------------------------------------------------ set-up
    def _wait_for(self, key, timeout_s: float, what: str) -> None:
        try:
            self.link.wait(lambda: key in self.tel.latest, timeout_s, what)
        except TimeoutError as exc:
            raise FlyRefused(str(exc)) from None

    def _param(self, name: str) -> float:
        try:
            v = self.link.get_param(self.vehicle.sysid, name)
        except TimeoutError as exc:
            raise FlyRefused(f"cannot read autopilot parameter {name}: {exc}") from None
        if not math.isfinite(v):
            raise FlyRefused(f"autopilot parameter {name} = {v} is not a number")
        return v

    def prepare(self, timeout_s: float = 10.0) -> None:
        v, o = self.vehicle, self.opts
        for kind in ("attitude", "position", "imu"):
            self._wait_for(("vehicle", kind), timeout_s, f"vehicle {kind} telemetry")
        self.link.wait(self.clock.ready, timeout_s, "autopilot time stamps")
        t_end = time.monotonic() + timeout_s
        while (origin := self.platform.origin()) is None:
            if time.monotonic() > t_end:
                raise FlyRefused(f"no position from the platform ({self.platform.name}) within {timeout_s:g} s")
            self.link.poll(0.05)
        params = {}
        if v.profile.name == "arducopter":
            up, dn = self._param("WPNAV_SPEED_UP") / 100.0, self._param("WPNAV_SPEED_DN") / 100.0
            from tools.fly.mapping import ArduCopterMapping
            v.mapping = ArduCopterMapping(up, dn)
            params.update(WPNAV_SPEED_UP=up * 100, WPNAV_SPEED_DN=dn * 100)
            if int(self._param("GUID_OPTIONS")) & 8:
                raise FlyRefused("GUID_OPTIONS bit 3 (thrust as thrust) is set: coopland fly commands climb rates; "
                                 "clear the bit")
            old = self._param("GUID_TIMEOUT")
            new = self.link.set_param(v.sysid, "GUID_TIMEOUT", o.guid_timeout_s)
            if abs(new - o.guid_timeout_s) > 1e-3:
                raise FlyRefused(f"autopilot kept GUID_TIMEOUT at {new} s (asked {o.guid_timeout_s} s)")
            self._restore["GUID_TIMEOUT"] = old
            params.update(GUID_TIMEOUT_was=old, GUID_TIMEOUT=new)
            vz_min, vz_max = -dn, up
        else:
            vz_min, vz_max = -1.0, 1.0  # PX4's climb-rate P loop (untested): stay gentle
        self.frame = LocalFrame(*origin)
        self.platform.start(self.frame)
        init = self.platform.initial()
        if init is None:
            raise FlyRefused(f"platform {self.platform.name} has no usable state")
        p0, yaw_b = init
        speed = float(math.hypot(p0.vel[0], p0.vel[1]))
        if o.psi0 is not None:
            psi0 = o.psi0
        elif speed >= 0.5:
            psi0 = math.atan2(p0.vel[1], p0.vel[0])
        elif yaw_b is not None:
            psi0 = yaw_b
        else:
            att = self.tel.latest[("vehicle", "attitude")]
            psi0 = math.pi / 2 - att.yaw
        self.psi0, self.v_ref = float(psi0), speed
        budget = max(o.budget_fraction * self.dt / self.clock.rate, 1e-3)
        quad = o.model if o.drag is None else replace(o.model, kd_x=o.drag, kd_y=o.drag)
        setup = QuadBoatSetup(N=MPC_HORIZON, dt=self.dt, v_ref=speed, psi0=self.psi0, zone=PLAN_ZONE, quad=quad,
                              offset_free=OFFSET_FREE, settings=SolverSettings(time_limit=budget,
                                                                               first_time_limit=budget),
                              boat_commanded=self.frame_fixed)
        self.ctrl, self.horizon_of = landing_controller(o.controller, setup)
        if hasattr(self.ctrl, "vh"):
            self.ctrl.vh.mpc.cfg.t_max = self.ctrl.vh.mpc.cfg.t_first = budget
        apply_vertical_limits(self.ctrl, vz_min, vz_max)
        self.ctrl.vertical.cfg.h_cut = o.cut_height_m
        scfg = o.supervisor or SupervisorConfig(climb_rate=min(3.0, 0.9 * vz_max))
        self.warm_up()
        # the link was not read while the kernels ran: let the queued messages pass and the
        # clock see a clean stretch of time stamps again before engaging
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            self.link.poll(0.02)
        self.sup = Supervisor(self.ctrl, self.vehicle, scfg)
        self.est = FlightEstimator(self.frame, o.estimator)
        self.meta.update(format=FORMAT, version=VERSION, controller=o.controller, clock=self.clock.name,
                         ctrl_hz=o.ctrl_hz, est_hz=o.est_hz, autopilot=v.profile.name, vehicle_sysid=v.sysid,
                         platform=self.platform.name, predicted=not self.frame_fixed, params=params,
                         frame_origin=[self.frame.lat_deg, self.frame.lon_deg, self.frame.alt_m],
                         psi0=self.psi0, v_ref=speed, solver_budget_s=budget,
                         landed_height_m=o.estimator.landed_height_m, model=vars(quad).copy(),
                         cut_height_m=o.cut_height_m, supervisor=vars(scfg).copy())
        self.meta["supervisor"].pop("limits", None)

    def warm_up(self) -> None:
        """One solve on a made-up state (numba compiles the kernels on a first run: seconds), then
        the controller's memory is cleared."""
        x = np.zeros(10)
        x[0], x[8] = -15.0, self.v_ref
        self.ctrl.step(QuadBoatState(x, 10.0, 0.0, self.psi0))
        reset_controller(self.ctrl)
        FlightEstimator.warm_up()

    def _event(self, t: float, what: str, **kw) -> None:
        self.log.write("event", t=t, what=what, **kw)
        self.print(f"[{t:9.2f}] {what}" + (f": {kw.get('reason')}" if kw.get("reason") else ""))

    def engage(self, set_guided: bool = False) -> None:
        """Refuses unless the vehicle is armed, flying and in its guided mode (set_guided: switch to
        it first). Starts the EKF and commanding."""
        v, s = self.vehicle, self.tel.st("vehicle")
        if not s.armed:
            raise FlyRefused("vehicle is not armed (take off first, or use --takeoff)")
        if s.landed_state not in (mavlink.MAV_LANDED_STATE_IN_AIR, mavlink.MAV_LANDED_STATE_UNDEFINED):
            raise FlyRefused(f"vehicle is not flying (landed_state {s.landed_state}); take off first or use --takeoff")
        mode = v.mode_name()
        if mode != v.profile.guided_mode:
            if not set_guided:
                raise FlyRefused(f"vehicle is in {mode}, not {v.profile.guided_mode}: switch it (or pass --guided)")
            from tools.fly.preflight import set_mode
            set_mode(self.link, self.tel, v.sysid, v.profile, v.profile.guided_mode)
        t = self.clock.now()
        att, pos = self.tel.latest[("vehicle", "attitude")], self.tel.latest[("vehicle", "position")]
        self.tel.take("vehicle")
        p0, _ = self.platform.initial()
        self.est.start(t, pos, att, p0, None)
        self.platform.poll()
        v.engage()
        self.t_engaged = t
        self.log.write("meta", **self.meta)
        self._event(t, "engaged", reason=f"{v.profile.name} in {v.profile.guided_mode}, controller {self.opts.controller}, "
                                         f"platform {self.platform.name} ({'commanded' if self.frame_fixed else 'predicted'})")

    # ------------------------------------------------------------------ loop
    def run(self) -> FlyOutcome:
        o = self.opts
        out = FlyOutcome("timeout", f"no landing within {o.max_time_s:g} s", t_engaged=self.t_engaged)
        t_next = self.t_engaged + self.est_dt
        k = 0
        self._touch = None        # runtime s of the motor cut-off / contact
        self._disarm_sent = -math.inf
        self._frame_yaw = 0.0
        self._inp = None
        self._ev_seen = 0
        try:
            while True:
                now = self.clock.now()
                if now < t_next:
                    w = time.perf_counter()
                    self.link.poll(min(self.clock.wall(t_next - now), 0.02))
                    self._slow(now, "reading the link", w)
                    continue
                missed = int((now - t_next) // self.est_dt)
                if missed:
                    # skip what could not run in time; a skipped controller tick is missed
                    ticks = range(k + 1, k + 1 + missed)
                    out.missed_ticks += sum(1 for j in ticks if j % self.n_ctrl == 0)
                    k += missed
                    t_next += missed * self.est_dt
                k += 1
                t = t_next
                t_next += self.est_dt
                w = time.perf_counter()
                self.link.poll(0.0)  # what arrived while the last steps ran
                self.est.step(t, self.tel.take("vehicle"), self.platform.poll())
                self._slow(t, "estimator step", w)
                if k % self.n_ctrl:
                    continue
                w = time.perf_counter()
                done = self._control_step(t, now, t_next - self.est_dt + self.dt, out)
                self._slow(t, "controller step", w)
                if done is not None:
                    out.result, out.reason = done
                    break
                if t - self.t_engaged > o.max_time_s:
                    self._hand_back(t, f"no landing within {o.max_time_s:g} s")
                    break
        except KeyboardInterrupt:
            out.result, out.reason = "interrupted", "interrupted by the user"
            self._hand_back(self.clock.now(), "interrupted by the user")
        except Exception as exc:  # a bug must not leave the vehicle in GUIDED on its last setpoint
            self._hand_back(self.clock.now(), f"internal error: {type(exc).__name__}: {exc}")
            out.result, out.reason = "failed", f"internal error: {type(exc).__name__}: {exc}"
            self._finish(out)
            raise
        self._finish(out)
        return out

    def _slow(self, t: float, what: str, w0: float, limit_s: float = 0.1) -> None:
        """Log a part of the loop that held it for more than limit_s wall seconds (a stall:
        the machine, a first-time compilation, a blocking call)."""
        dw = time.perf_counter() - w0
        if dw > limit_s:
            self.counts["stalls"] += 1
            self.log.write("event", t=t, what="stall", reason=f"{what} took {1e3 * dw:.0f} ms wall")

    def _hand_back(self, t: float, why: str) -> None:
        """Give control back in the autopilot's position-hold mode (unless it already left guided)."""
        v = self.vehicle
        if v.released:
            return
        v.release(why)
        from tools.fly.preflight import set_mode
        try:
            set_mode(self.link, self.tel, v.sysid, v.profile, v.profile.hold_mode, timeout_s=2.0)
            self._event(t, "handed back", reason=f"{why}; autopilot in {v.profile.hold_mode}")
        except FlyRefused as exc:
            self._event(t, "hand-back mode change failed", reason=f"{why}; {exc}")

    def _control_step(self, t: float, t_start: float, deadline: float, out: FlyOutcome):
        v, sup, o = self.vehicle, self.sup, self.opts
        w0 = time.perf_counter()
        s = self.tel.st("vehicle")
        if self._touch is not None and not s.armed:
            self._event(t, "disarmed on the deck")
            v.release("landed and disarmed")
            out.t_touchdown = self._touch
            return ("landed", f"touched down {self._touch - self.t_engaged:.1f} s after engaging, disarmed")
        why = v.check_mode()
        if why:
            self._event(t, "hand-back", reason=why)
            return ("handed_back", why)
        age_v = t - self.tel.last_rx["vehicle"]
        if age_v > o.vehicle_stale_s and sup.mode in FLYING and self._inp is not None:
            self.counts["stale_vehicle_aborts"] += 1
            sup.abort(t, f"vehicle telemetry {age_v:.2f} s old (max {o.vehicle_stale_s:g} s)", self._inp)
        age_p = t - self.est.last_platform_t
        bridge = sup.cfg.max_other_age_s + sup.cfg.replay_max * self.dt  # what the supervisor's replay covers
        v.hold_descent = (f"vehicle telemetry {age_v:.2f} s old" if age_v > o.vehicle_stale_s else
                          f"platform data {age_p:.2f} s old" if age_p > bridge else None)
        ekf_out = self.est.ekf.output()
        vb = ekf_out.boat.vel
        if not self.frame_fixed and math.hypot(vb[0], vb[1]) >= 0.5:
            self._frame_yaw = math.remainder(math.atan2(vb[1], vb[0]) - self.psi0, 2 * math.pi)
        gps = self.tel.latest.get(("vehicle", "gps"))
        inp = supervisor_input(t, ekf_out, self.est.gyro, self.psi0, t - self.est.last_platform_t,
                               gnss_quality="" if gps is None else gps.quality,
                               state_t=min(self.est.last_vehicle_t, t), frame_yaw=self._frame_yaw)
        if not (np.isfinite(inp.state.x_h).all() and math.isfinite(inp.state.h) and math.isfinite(inp.rel_sigma_m)):
            self.counts["estimate_not_finite"] += 1
            self._event(t, "estimate not finite: sample skipped")
            return None
        self._inp = inp
        contact = s.landed_state == ON_GROUND and sup.mode in (Mode.DESCEND, Mode.PAUSE, Mode.TOUCHDOWN)
        if self._touch is None and contact:
            self._touch = t
            self._event(t, "contact", reason=f"autopilot reports ON_GROUND at estimated height {inp.state.h:.3f} m "
                                             f"in {sup.mode.value}")
        if self._touch is not None:
            v.send_drone(t, DroneCommand(0.0, 0.0, 0.0, 0.0, True))
            res = None
        else:
            res = sup.step(inp)
            if res.mode == Mode.TOUCHDOWN:
                self._touch = t
        t_end = self.clock.now()
        wall_ms = 1e3 * (time.perf_counter() - w0)
        overrun = t_end > deadline
        out.steps += 1
        out.overruns += int(overrun)
        out.step_ms.append(wall_ms)
        self._log_step(t, t_start, t_end, deadline, wall_ms, overrun, inp, ekf_out, res)
        done = self._after_step(t, inp, out)
        return done

    def _after_step(self, t: float, inp, out: FlyOutcome):
        sup, s = self.sup, self.tel.st("vehicle")
        if sup.mode == Mode.FAILED:
            self._hand_back(t, f"supervisor gave up: {sup.events[-1].reason}")
            return ("failed", sup.events[-1].reason)
        if self._touch is None:
            return None
        if out.t_touchdown is None:
            out.t_touchdown = self._touch
        if t - self._disarm_sent >= 0.5:
            if s.landed_state == ON_GROUND:
                self.link.command_long(self.vehicle.sysid, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0, 0),
                                       wait_ack=False)
                self._disarm_sent = t
            elif t - self._touch > self.opts.touchdown_timeout_s:
                h = inp.state.h
                if h <= 0.15:
                    self._event(t, "motor cut", reason=f"no land detection {t - self._touch:.1f} s after the "
                                                        f"cut-off, estimated height {h:.3f} m: forced disarm")
                    disarm(self.link, self.vehicle.sysid, force=True, timeout_s=1.0)
                    self._disarm_sent = t
                elif t - self._touch > 2 * self.opts.touchdown_timeout_s:
                    self._hand_back(t, f"touchdown not completed (estimated height {h:.2f} m)")
                    return ("failed", "touchdown not completed")
        return None

    def _log_step(self, t, t_start, t_end, deadline, wall_ms, overrun, inp, ekf_out, res) -> None:
        tel, sup = self.tel, self.sup
        for e in sup.events[self._ev_seen:]:
            self._event(e.t, f"supervisor {e.kind}: {e.mode}", reason=e.reason)
        self._ev_seen = len(sup.events)
        vp, va = tel.latest.get(("vehicle", "position")), tel.latest.get(("vehicle", "attitude"))
        pp = tel.latest.get(("platform", "position"))
        rel = ekf_out.relative
        st = inp.state
        plan = None
        if res is not None and res.step is not None and res.step.horizontal is not None \
                and res.step.horizontal.x_pred is not None:
            X = res.step.horizontal.x_pred
            Xv = None if res.step.vertical is None else res.step.vertical.x_pred
            plan = {"status": res.step.status.value, "N": self.horizon_of(res.step),
                    "dx": X[::5, 0], "dy": X[::5, 1], "h": None if Xv is None else Xv[::5, 0],
                    "solve_ms": 1e3 * res.step.solve_time}
        elif res is not None and res.step is not None:
            plan = {"status": res.step.status.value, "message": res.step.message}
        cmd = self.vehicle.last_cmd
        sp = self.vehicle.last_setpoint
        truth = tel.latest.get(("vehicle", "truth"))
        self.log.write(
            "step", t=t, start=t_start, end=t_end, deadline=deadline, wall_ms=wall_ms, overrun=overrun,
            clock_rate=self.clock.rate, mode=self.sup.mode.value if self._touch is None else "touchdown",
            ap_mode=self.vehicle.mode_name(), landed_state=tel.st("vehicle").landed_state,
            inputs={"vehicle_age": t - tel.last_rx["vehicle"], "platform_age": inp.other_age_s,
                    "vehicle_pos": None if vp is None else [vp.lat, vp.lon, vp.alt, vp.vn, vp.ve, vp.vd],
                    "vehicle_att": None if va is None else [va.roll, va.pitch, va.yaw],
                    "platform_pos": None if pp is None else [pp.lat, pp.lon, pp.alt, pp.vn, pp.ve, pp.vd],
                    "gps": inp.gnss_quality},
            est={"rel": rel.pos, "rel_vel": rel.vel, "sigma": inp.rel_sigma_m, "drone_vel": ekf_out.drone.vel,
                 "euler": ekf_out.drone.euler, "boat_vel": ekf_out.boat.vel, "other_reliable": inp.other_reliable,
                 "rejected": ekf_out.rejected},
            x_h=st.x_h, h=st.h, vz=st.vz, psi=st.psi, frame_yaw=self._frame_yaw,
            plan=plan, replayed=None if res is None else res.replayed, unexplained_accel=self.sup.unexplained_accel,
            cmd=None if cmd is None else [cmd.phi, cmd.theta, cmd.psidot, cmd.vz, cmd.motors_off],
            setpoint=None if sp is None else {"q": sp.q, "thrust": sp.thrust, "yaw_rate": sp.yaw_rate,
                                               "yaw": self.vehicle.yaw.target},
            truth=truth)

    def _finish(self, out: FlyOutcome) -> None:
        sup = self.sup
        out.attempts, out.aborts, out.abort_reasons = 1 + sup.retries, sup.aborts, sup.abort_reasons
        out.counts = {"runtime": dict(self.counts), "vehicle": dict(self.vehicle.counts),
                      "link": dict(self.link.stats), "estimator": dict(self.est.counts),
                      "platform": dict(getattr(self.platform, "counts", {})),
                      "ekf_rejected": dict(self.est.ekf.rejected),
                      "telemetry_refused": {"/".join(map(str, k)): n for k, n in self.tel.refused.items()},
                      "clock_resets": getattr(self.clock, "resets", 0)}
        self.log.write("end", **out.summary())

    def close(self) -> None:
        """Restore the autopilot parameters changed for the flight (best effort)."""
        for name, val in self._restore.items():
            try:
                self.link.set_param(self.vehicle.sysid, name, val, timeout_s=2.0)
            except (TimeoutError, OSError):
                self.print(f"warning: could not restore {name} = {val}")
        self._restore.clear()
        self.log.close()


__all__ = ["FlyOptions", "FlyOutcome", "FlightRuntime", "make_clock"]
