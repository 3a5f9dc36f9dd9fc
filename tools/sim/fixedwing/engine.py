"""One closed-loop fixed-wing landing on the roof of a moving car (thesis chapter 7):
truth plants (identified model or JSBSim Rascal 110, and the car model 3.8), GNSS error
model of the moving-baseline RTK solution, the Wi-Fi link, the relative-position Kalman
filter, the fixed-wing supervisor and a landing controller at the controller rate
(FixedWingSetup.dt). Deterministic given the seed.

Information flow (thesis 6.2, 7.1): supervisor and controller run on the UAV. The UAV's own
navigation states (speed, acceleration, flight-path angle, course, bank) are available at
once; the car's states and the GNSS epoch (the baseline needs the car's RTCM) arrive over
the link (latency, loss); the car's commands go back over the link. Touchdown is the truth
contact with the roof (height above the roof <= 0); it is a landing when it happens inside
the landing area (square radius <= dl of the thesis zone), else a crash.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from control.fixedwing.supervisor import (FixedWingSupervisor, FwSupervisorConfig, FwSupervisorInput,
                                          vertical_config)
from control.supervision import Event, Mode

from tools.blas import single_blas_thread
from tools.sim.idle_gc import collection_between_samples
from tools.sim.engine import VIOLATION_TOL_M, RunResult, Start
from tools.sim.fixedwing.controllers import EVAL_ZONE, make_fw_controller
from tools.sim.fixedwing.estimator import RelativeKF
from tools.sim.fixedwing.identify import rascal_jsbsim_params
from tools.sim.fixedwing.plants import make_plant
from tools.sim.fixedwing.scenario import FixedWingScenario
from tools.sim.fixedwing.ugv import UgvPlant
from tools.sim.gnss_model import ErrorModelGnss
from tools.sim.link import Link
from tools.sim.track import Track

WARMUP_S = 0.5           # straight, level flight before the supervisor takes over (filter converges)
GNSS_DIV_S = 0.1         # GNSS and car-state rate 10 Hz (thesis 6.2)
CAR_CMD_TIMEOUT_S = 0.5  # car-side rule: without commands this long it returns to its reference
AFTER_CUT_S = 3.0        # after the motor cut the UAV glides on its last commands until contact
__all__ = ["FwRunResult", "run_fixedwing_landing", "draw_fw_start", "VIOLATION_TOL_M"]


@dataclass
class FwRunResult(RunResult):
    """RunResult (montecarlo.summarize reads it) plus the fixed-wing touchdown and runway data:
    touchdown_gamma (rad), touchdown_radius (square radius max(|dx|,|dy|), m), runway_used_m
    (car travel from the landing start to touchdown), max_car_offset_m (|y| of the car from
    the centre line), runway_violation (car past the runway end or off its width), plant."""

    plant: str = "model"
    touchdown_gamma: float | None = None
    touchdown_radius: float | None = None
    runway_used_m: float | None = None
    max_car_offset_m: float = 0.0
    runway_violation: bool = False
    crashed: bool = False


def draw_fw_start(sc: FixedWingScenario, rng: np.random.Generator) -> Start:
    return Start(rng.uniform(*sc.start_dx), rng.uniform(*sc.start_dy), sc.uav_height, sc.uav_speed)


class _NavErrors:
    """First-order Gauss-Markov errors (stationary, 1-sigma `sigma`) sampled every dt."""

    def __init__(self, sigma, tau_s: float, dt: float, rng: np.random.Generator):
        self.sigma, self.rng = np.asarray(sigma, float), rng
        self.phi = math.exp(-dt / tau_s) if tau_s > 0 else 0.0
        self.e = self.sigma * rng.standard_normal(self.sigma.size)

    def next(self) -> np.ndarray:
        self.e = self.phi * self.e + math.sqrt(1 - self.phi**2) * self.sigma * self.rng.standard_normal(self.e.size)
        return self.e


# The model-based controllers plan with the course model identified on the plant they fly
# (tools.sim.fixedwing.identify); the PD keeps its own C.1-based gain design.
MODEL_FOR_PLANT = {"jsbsim": rascal_jsbsim_params()}
MODEL_BASED = ("mpc", "vhmpc")
UAV_ACCEL_FOR_PLANT = {}
X3_MODE = "observer"
# Each vehicle's autopilot holds its course on the same nav solution the MPC reads (one INS
# per vehicle): the truth plants fly chi_cmd minus their nav course error. With the autopilots
# on the truth course instead, the MPC saw a course that never settled on its command (the
# 0.3 deg nav error), which through the course model left a steady 0.15-0.3 m lateral offset
# (measured, --plant model, seed 7 from dx -40, dy 5: dy -0.28 m for 7 s and the touchdown
# 3.5 s later, waiting for the plan's 0.3 m landing area; +0.03 m with the autopilots on nav).
AUTOPILOT_ON_NAV = True
X3_GAIN = 0.0


class CourseObserver:
    """Second state x3 of the identified C.1 course model, propagated through that model
    with the applied course commands (ZOH over one controller sample) and reset to the
    measured course each sample; x3 is corrected by l_gain times the course prediction error."""

    def __init__(self, p, dt: float, l_gain: float = 0.0):
        from control.mpc.linear_model import LinearModel, c2d_zoh
        A = np.array([[-p.k1, p.k2], [-p.k3, p.k4]])
        B = np.array([[p.k1], [p.k3]])
        m = c2d_zoh(LinearModel(A, B, ("chi", "x3"), ("chi_cmd",)), dt)
        self.A, self.B, self.l = m.A, m.B[:, 0], float(l_gain)
        self.x = None

    def update(self, chi_meas: float, chi_cmd_prev: float) -> float:
        if self.x is None:
            self.x = np.array([chi_meas, 0.0])
            return 0.0
        pred = self.A @ self.x + self.B * chi_cmd_prev
        self.x = np.array([chi_meas, pred[1] + self.l * (chi_meas - pred[0])])
        return float(self.x[1])


@dataclass
class _CarNav:
    t: float
    x: float
    y: float
    v: float
    a: float
    chi: float


def run_fixedwing_landing(sc: FixedWingScenario, controller: str = "mpc", seed: int = 0, gnss: str = "model",
                          start: Start | None = None, plant: str | None = None,
                          supervisor: FwSupervisorConfig | None = None, record: bool = True) -> FwRunResult:
    """Simulate one landing (with go-arounds and retries) until touchdown, give-up or sc.t_max.
    plant: 'model', 'jsbsim' or 'auto' (default: the scenario's). One BLAS thread while it runs
    (tools.blas)."""
    if gnss != "model":
        raise ValueError(f"fixedwing-car supports the error-model GNSS only (--gnss model), got {gnss!r}")
    with single_blas_thread(), collection_between_samples() as collector:
        return _run_fixedwing_landing(sc, controller, seed, start, plant, supervisor, record, collector)


def _run_fixedwing_landing(sc: FixedWingScenario, controller: str, seed: int, start: Start | None,
                           plant: str | None, supervisor: FwSupervisorConfig | None, record: bool,
                           collector) -> FwRunResult:
    wall0, cpu0 = time.perf_counter(), time.process_time()
    rng = np.random.default_rng(seed)
    nav_rng, link_rng, gnss_rng = (np.random.default_rng(s) for s in rng.integers(0, 2**63, 3))
    start = start or draw_fw_start(sc, rng)
    uav_plant, plant_name = make_plant(plant or sc.plant, sc.wind_enu)
    fw_model = MODEL_FOR_PLANT.get(plant_name) if controller in MODEL_BASED else None
    ctrl, horizon_of = make_fw_controller(controller, sc.ctrl_dt, sc.accel_limit, fw_model,
                                         UAV_ACCEL_FOR_PLANT.get(plant_name))
    s = ctrl.setup
    cfg = supervisor or FwSupervisorConfig(runway_end_m=sc.runway_length_m - sc.stop_margin_m, zone=EVAL_ZONE)
    sup = FixedWingSupervisor(ctrl, cfg)
    zone, nav, fw = EVAL_ZONE, sc.nav, s.fw
    vcfg = vertical_config(ctrl)
    gamma_td = float(vcfg.td_rate) if vcfg is not None else math.radians(-2.0)
    roof = sc.roof_height_m
    dt = sc.phys_dt
    n_ctrl = int(round(sc.ctrl_dt / dt))
    n_gnss = int(round(GNSS_DIV_S / dt))
    n_warm = int(round(WARMUP_S / dt))
    if abs(n_gnss * dt - GNSS_DIV_S) > 1e-9 or abs(n_warm * dt - WARMUP_S) > 1e-9:
        raise ValueError(f"phys_dt {dt} must divide {GNSS_DIV_S} s and {WARMUP_S} s")

    # place the vehicles so that after the straight warm-up the offset is the drawn start
    back = (start.speed - sc.ugv_speed) * WARMUP_S
    car = UgvPlant(s.ugv, roof_h=roof)
    car.reset(0.0, 0.0, sc.ugv_speed, 0.0)
    tru = uav_plant.reset(start.dx - back, start.dy, roof + start.h, start.speed, 0.0)
    uplink = Link(sc.comm_delay_s, sc.comm_loss, link_rng)    # car -> UAV
    downlink = Link(sc.comm_delay_s, sc.comm_loss, link_rng)  # UAV -> car
    gnss_src = ErrorModelGnss(sc.gnss, gnss_rng)
    kf: RelativeKF | None = None
    car_nav: _CarNav | None = None
    quality, last_gnss_t = "none", -math.inf
    u_uav = np.array([0.0, 0.0, 0.0])
    u_car = np.array([0.0, 0.0])
    car_cmd_t = -math.inf
    car_x0 = None
    course_obs = CourseObserver(fw, sc.ctrl_dt, l_gain=X3_GAIN)
    uav_err = _NavErrors([nav.v, nav.a, nav.gamma, nav.chi, nav.roll], nav.tau_s, sc.ctrl_dt, nav_rng)
    car_err = _NavErrors([nav.v, nav.a, nav.chi], nav.tau_s, GNSS_DIV_S, nav_rng)

    T = {k: [] for k in ("t", "dx", "dy", "h_rel", "mode", "horizon", "solver_ms", "solver_cpu_ms", "est_dx", "est_dy",
                         "gnss", "rel_sigma", "car_x", "v_uav", "v_car", "gamma", "cmd_uav", "cmd_car")}
    track = Track()
    n_steps = int(round((sc.t_max + WARMUP_S) / dt))
    min_margin, viol, viol_at = math.inf, -math.inf, None
    td = None
    contact_before_cut, crashed, runway_violation, go_around = False, False, False, False
    max_car_y = 0.0
    chi_nav_err = car_chi_err = 0.0  # course errors of the nav solutions the autopilots hold (rad)
    cut_t = None
    for i in range(n_steps + 1):
        t = i * dt
        cx = car.x
        # ---- car side: GNSS epoch and car state over the link
        if i % n_gnss == 0:
            if record:  # world frame at 10 Hz, from t = 0: the warm-up included
                track.add(t - WARMUP_S, tru.x, tru.y, tru.h, cx[0], cx[1], roof, cx[4], tru.vh)
            ant_uav = np.array([tru.x, tru.y, tru.h])
            vel_uav = np.array([tru.vx, tru.vy, tru.vh])
            ant_car = np.array([cx[0], cx[1], roof])
            vel_car = np.array([cx[2] * math.cos(cx[4]), cx[2] * math.sin(cx[4]), 0.0])
            uplink.send(t, ("gnss", gnss_src.epoch(t, ant_uav, vel_uav, ant_car, vel_car)))
            ev, ea, echi = car_err.next()
            if AUTOPILOT_ON_NAV:
                car_chi_err = echi
            uplink.send(t, ("car", _CarNav(t, cx[0], cx[1], cx[2] + ev, cx[3] + ea, cx[4] + echi)))
        for kind, msg in uplink.receive(t):
            if kind == "car":
                car_nav = msg
                continue
            last_gnss_t = msg.t
            quality = msg.quality
            if msg.drone_fix is None or msg.boat_fix is None:
                continue
            vrel = msg.drone_fix.vel - msg.boat_fix.vel
            vcov = msg.drone_fix.vel_cov + msg.boat_fix.vel_cov
            if kf is None:
                if msg.baseline is not None and msg.quality == "fix":
                    kf = RelativeKF(msg.t, msg.baseline.baseline, vrel, pos_sigma0=0.05, vel_sigma0=0.1)
                continue
            # only fixed baselines aid the position (a float solution's error is a slowly
            # wandering bias, not white noise: see tools.sim.engine); Doppler always aids
            if msg.baseline is not None and msg.quality == "fix":
                kf.update(msg.t, msg.baseline.baseline, msg.baseline.cov, vrel, vcov)
            else:
                kf.update(msg.t, vel=vrel, vel_cov=vcov)
        for cmd in downlink.receive(t):
            u_car, car_cmd_t = np.asarray(cmd, float), t
        if t - car_cmd_t > CAR_CMD_TIMEOUT_S:
            u_car = np.array([0.5 * (s.v_ref - cx[2]) if i >= n_warm else 0.0, 0.0])

        # ---- UAV side: supervisor + controller
        if i >= n_warm and (i - n_warm) % n_ctrl == 0 and cut_t is None:
            if car_x0 is None:
                car_x0 = cx[0]
            if kf is None or car_nav is None:
                raise RuntimeError("no fixed GNSS baseline or car state during the warm-up; scenario too lossy")
            rel = kf.estimate(t)
            ev, ea, egam, echi, eroll = uav_err.next()
            v_m, a_m, gamma_m = tru.v + ev, tru.a + ea, tru.gamma + egam
            chi_m, roll_m = tru.chi + echi, tru.roll + eroll
            if AUTOPILOT_ON_NAV:
                chi_nav_err = echi
            chi_dot_m = -9.80665 * math.tan(roll_m) / max(v_m, 1.0)
            if X3_MODE == "observer":
                x3 = course_obs.update(chi_m, u_uav[2])
            else:
                # the C.1 course model's second state from the course rate and the last command
                x3 = (chi_dot_m + fw.k1 * (chi_m - u_uav[2])) / fw.k2
            age_car = t - car_nav.t
            # The MPC sees the along-track closing speed as v_uav - v_ugv. Both speeds carry
            # their own nav errors, while the filtered relative velocity (RTK + Doppler) is
            # much better: the car speed handed to the controller is the UAV's along-track
            # speed minus the relative one, so their difference is the measured closing speed.
            chi_car = car_nav.chi
            v_car = (v_m * math.cos(gamma_m) * math.cos(chi_m) - rel.vel[0]) / max(math.cos(chi_car), 0.5)
            x_h = np.array([rel.pos[0], rel.pos[1], v_m, a_m, chi_m, x3, v_car, car_nav.a, chi_car])
            # the quality the supervisor judges is that of the relative position the controller
            # flies on: the filter's (fixed baselines aid it, Doppler keeps it through a float
            # period), not the float solution's own sigma (which aborted descents at once on
            # every float epoch, ~0.3 m, while the filter was still at a few cm); as the
            # quad-boat engine (tools.sim.engine)
            inp = FwSupervisorInput(t, x_h, float(rel.pos[2]), gamma_m, rel.t_meas, other_age_s=age_car,
                                    rel_sigma_m=rel.pos_sigma if t - last_gnss_t < 1.0 else math.inf,
                                    car_x=car_nav.x + car_nav.v * age_car, car_y=car_nav.y)
            c0 = time.process_time()
            res = sup.step(inp)
            step_cpu = time.process_time() - c0
            collector.collect()  # in the sample's idle time, after the timed step (tools.sim.idle_gc)
            u_uav = res.command[0:3].copy()
            if res.mode == Mode.TOUCHDOWN:
                # motor cut at h_cut: without thrust the aircraft settles onto the roof; the
                # autopilot holds the touchdown flight-path angle of 4.2.4 until contact
                u_uav = np.array([0.0, gamma_td, u_uav[2]])
            downlink.send(t, tuple(res.command[3:5]))
            if record:
                T["t"].append(t - WARMUP_S)
                T["dx"].append(tru.x - cx[0]), T["dy"].append(tru.y - cx[1]), T["h_rel"].append(tru.h - roof)
                T["mode"].append(res.mode.value)
                st = res.step
                T["horizon"].append(horizon_of(st) if st is not None else np.nan)
                solved = st is not None and st.status.value != "motor_cutoff"
                T["solver_ms"].append(1e3 * st.solve_time if solved else np.nan)
                T["solver_cpu_ms"].append(1e3 * step_cpu if solved else np.nan)  # supervisor + controller step
                T["est_dx"].append(rel.pos[0]), T["est_dy"].append(rel.pos[1]), T["gnss"].append(quality)
                T["rel_sigma"].append(rel.pos_sigma)
                T["car_x"].append(cx[0] - car_x0), T["v_uav"].append(tru.v), T["v_car"].append(cx[2])
                T["gamma"].append(tru.gamma)
                T["cmd_uav"].append(u_uav.tolist()), T["cmd_car"].append(tuple(res.command[3:5]))
            if res.mode == Mode.TOUCHDOWN:
                cut_t = t
            if sup.mode == Mode.FAILED:
                break
        if cut_t is not None and t - cut_t > AFTER_CUT_S:
            break  # motors cut but no contact (not expected at h_cut = 0.05 m): not a landing

        # ---- truth: advance, then contact and safety bookkeeping
        tru = uav_plant.step(float(u_uav[0]), float(u_uav[1]), float(u_uav[2]) - chi_nav_err, dt)
        car.step(float(u_car[0]), float(u_car[1]) - car_chi_err, dt)
        cx = car.x
        t = (i + 1) * dt
        dx, dy, h_rel = tru.x - cx[0], tru.y - cx[1], tru.h - roof
        max_car_y = max(max_car_y, abs(cx[1]))
        if abs(cx[1]) > sc.runway_half_width_m or cx[0] > sc.runway_length_m:
            runway_violation = True
        if i + 1 < n_warm:
            continue
        fb = float(zone.h_min(dx, dy))
        min_margin = min(min_margin, h_rel - fb)
        v = fb - h_rel if fb > 0 else -math.inf
        if v > viol:
            viol, viol_at = v, (round(t - WARMUP_S, 2), round(dx, 3), round(dy, 3), round(h_rel, 3))
        if h_rel <= 0.0:
            r = float(zone.radius(dx, dy))
            contact_before_cut = cut_t is None
            crashed = r > zone.dl
            # a roof contact while going around (the climb had not yet lifted the aircraft
            # clear) is not a landing, even inside the landing area
            go_around = sup.mode in (Mode.ABORT, Mode.HOLD, Mode.FAILED)
            if go_around and not crashed:
                sup.events.append(Event(t, "mode", Mode.FAILED.value, f"roof contact during the go-around: "
                                                                      f"{sup.mode.value}, radius {r:.2f} m"))
            td = (t - WARMUP_S, float(tru.vh), math.hypot(dx, dy), float(tru.gamma), r)
            break
    landed = td is not None and not crashed and not go_around
    trace = {k: np.asarray(v) for k, v in T.items()} if record else {}
    if record:
        track.into(trace, sup.events, WARMUP_S, (tru.x, tru.y, tru.h) if td else None,
                   (cx[0], cx[1], roof) if td else None)
    return FwRunResult(
        seed=seed, start=start, controller=controller, gnss_mode="model", landed=landed,
        attempts=1 + sup.retries, aborts=sup.aborts, climbs=sup.climbs, pauses=sup.pauses,
        abort_reasons=sup.abort_reasons,
        touchdown_t=td[0] if landed else None, touchdown_vz=td[1] if landed else None,
        touchdown_err=td[2] if landed else None, min_margin=min_margin, violation=viol,
        sim_time=t - WARMUP_S, wall_time=time.perf_counter() - wall0, contact_before_cutoff=contact_before_cut,
        trace=trace,
        gnss_counts=dict(gnss_src.counts), link_stats=dict(uplink.stats),
        ekf_rejected={"out_of_order": kf.rejected_old} if kf is not None else {}, clipped=sup.clipped,
        violation_at=viol_at, cpu_time=time.process_time() - cpu0, plant=plant_name,
        touchdown_gamma=td[3] if td else None,
        touchdown_radius=td[4] if td else None,
        runway_used_m=(cx[0] - car_x0) if landed and car_x0 is not None else None,
        max_car_offset_m=max_car_y, runway_violation=runway_violation, crashed=crashed)
