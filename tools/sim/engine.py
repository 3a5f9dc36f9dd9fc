"""One closed-loop landing: truth plant, IMUs and GNSS, the Wi-Fi link, the
drone's cooperative EKF at 50 Hz, the boat's heave estimator, and the
supervisor + landing controller at 10 Hz. Deterministic given the seed.

Information flow (thesis 6.2): the controller and supervisor run on the
drone. The drone's EKF takes its own IMU and GNSS directly; the boat's GNSS
solution, its RTCM-derived moving baseline and its heave estimate arrive over
the link (latency, loss, outages); the boat's commands go back over the link.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from control.mpc.safety import SafetyZone
from control.quadboat.model import boat_accel
from control.quadboat.supervisor import BoatCommand, DroneCommand, Supervisor, SupervisorConfig
from control.supervision import Mode
from estimation import CooperativeEKF, EkfConfig, HeaveEstimator, VehicleInit

from tools.blas import single_blas_thread
from tools.onboard import supervisor_input
from tools.sim.controllers import EVAL_ZONE, make_controller
from tools.sim.gnss_model import ErrorModelGnss
from tools.sim.idle_gc import collection_between_samples
from tools.sim.link import Link
from tools.sim.plant import Plant, draw_environment
from tools.sim.plant_kernels import sinusoid_sum
from tools.sim.scenarios import Scenario
from tools.sim.track import Track

VIOLATION_TOL_M = 0.05  # truth depth inside the danger zone counted as a violation (estimation noise ~2 cm)
HEAVE_HISTORY_S = 50.0  # boat's heave estimator window (thesis M = 1000 samples at 20 Hz = 50 s),
HEAVE_RATE_DIV = 2      # fed at 25 Hz; it has been running for a full window before the landing starts
WARMUP_S = 2.0          # estimator runs before the supervisor takes over
BOAT_CMD_TIMEOUT_S = 0.5  # boat-side rule: without commands this long it returns to its reference course/speed


@dataclass
class Start:
    """Initial drone position relative to the boat (m; ENU offsets, height above the deck) and speed (m/s, east)."""

    dx: float
    dy: float
    h: float
    speed: float


def draw_start(sc: Scenario, rng: np.random.Generator) -> Start:
    r = rng.uniform(*sc.start_radius)
    b = rng.uniform(*sc.start_bearing)
    return Start(r * math.cos(b), r * math.sin(b), rng.uniform(*sc.start_height), rng.uniform(*sc.start_speed))


@dataclass
class RunResult:
    """Outcome and traces of one landing. Traces at the controller rate:
    t, dx, dy, h_rel (truth), mode, horizon, solver_ms, cmd_drone (phi, theta, psidot, vz), cmd_boat (v, chi);
    from t = 0 (the warm-up included) the world track and the supervisor's events (tools.sim.track);
    touchdown_* are truth values at motor cut-off.
    violation: deepest truth entry (m) into the danger zone, f_b - h where f_b > 0 (<= 0: never entered;
    the deck itself, f_b <= 0 inside dl, is where the drone lands)."""

    seed: int
    start: Start
    controller: str
    gnss_mode: str
    landed: bool
    attempts: int
    aborts: int
    abort_reasons: list
    touchdown_t: float | None
    touchdown_vz: float | None
    touchdown_err: float | None
    min_margin: float
    violation: float
    sim_time: float
    wall_time: float
    contact_before_cutoff: bool
    trace: dict = field(default_factory=dict)
    gnss_counts: dict = field(default_factory=dict)
    link_stats: dict = field(default_factory=dict)
    ekf_rejected: dict = field(default_factory=dict)
    clipped: int = 0
    violation_at: tuple | None = None  # (t s, dx m, dy m, h m) where the zone was entered deepest
    cpu_time: float = 0.0   # CPU seconds of the run (process time: insensitive to other load on the machine)
    pauses: int = 0         # descents paused on an uncertain relative estimate (supervisor PAUSE)
    climbs: int = 0         # samples bridged by climbing after an infeasible vertical QP

    @property
    def first_attempt(self) -> bool:
        return self.landed and self.aborts == 0


class SimVehicle:
    """VehicleInterface of the simulator: drone commands go straight to the autopilot
    (the supervisor runs on the drone), boat commands over the link."""

    def __init__(self, plant: Plant, downlink: Link):
        self.plant, self.downlink = plant, downlink
        self.boat_cmd: BoatCommand | None = None  # the newest command sent (delivered or not)

    def send_drone(self, t: float, cmd: DroneCommand) -> None:
        self.plant.u_drone = np.array([cmd.phi, cmd.theta, cmd.psidot, cmd.vz])
        if cmd.motors_off and not self.plant.motors_off:
            self.plant.cut_motors()

    def send_boat(self, t: float, cmd: BoatCommand) -> None:
        self.boat_cmd = cmd
        self.downlink.send(t, ("boat_cmd", cmd))


def _ekf_init(plant: Plant, rng) -> CooperativeEKF:
    d, b = plant.drone, plant.boat
    cov = np.array([1.0] * 3 + [0.3] * 3 + [0.05] * 3 + [0.05] * 3 + [0.01] * 3) ** 2
    dinit = VehicleInit(d[0:3] + rng.normal(0, 1.0, 3), d[3:6] + rng.normal(0, 0.3, 3), plant.drone_quat(), cov)
    binit = VehicleInit(plant.boat_pos() + rng.normal(0, 1.0, 3), plant.boat_vel() + rng.normal(0, 0.3, 3),
                        np.array([math.cos(b[3] / 2), 0, 0, math.sin(b[3] / 2)]), cov)
    return CooperativeEKF(plant.t - 0.02, dinit, binit, EkfConfig(own="drone"))


def _zone_bound(zone: SafetyZone, dx: float, dy: float) -> float:
    """zone.h_min for one point (m above the deck), without numpy's per-call cost (50 Hz)."""
    r = max(abs(dx), abs(dy)) if zone.shape == "square" else math.hypot(dx, dy)
    return zone.hs * min(1.0, (r - zone.dl) / (zone.ds - zone.dl))


def _heave_prediction(model, tk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Deck heave z (m) and its rate (m/s) of the boat's sinusoid model at the times tk (s)."""
    cs = model.components
    return sinusoid_sum(tk - model.t_ref, np.array([c.amplitude_m for c in cs], float),
                        np.array([2.0 * math.pi * c.freq_hz for c in cs], float),
                        np.array([c.phase_rad for c in cs], float))


def _heave_accel(model, t: float) -> float:
    """Deck vertical acceleration (m/s^2) of the boat's sinusoid model at time t (s)."""
    a = 0.0
    for c in model.components:
        w = 2.0 * math.pi * c.freq_hz
        a -= c.amplitude_m * w * w * math.sin(w * (t - model.t_ref) + c.phase_rad)
    return a


def _boat_accel(vehicle: SimVehicle, ekf: CooperativeEKF, heave_model, t: float):
    """The boat's acceleration (ENU m/s^2) over the next filter step as the drone predicts it:
    the boat model's response to the newest command the drone sent, from the filter's boat
    velocity, and the deck heave of the boat's heave model. None (the free model) until both
    exist, and in the distributed MPC, where the boat commands itself."""
    cmd = vehicle.boat_cmd
    if cmd is None or heave_model is None:
        return None
    vx, vy = float(ekf.X[1, 3]), float(ekf.X[1, 4])
    ax, ay = boat_accel(math.hypot(vx, vy), math.atan2(vy, vx), cmd.v, cmd.chi, vehicle.plant.bp)
    return (ax, ay, _heave_accel(heave_model, t))


def run_landing(sc: Scenario, controller: str = "mpc", seed: int = 0, gnss: str = "model",
                start: Start | None = None, supervisor: SupervisorConfig | None = None,
                record: bool = True) -> RunResult:
    """Simulate one landing attempt sequence (with retries) until touchdown, give-up or sc.t_max
    (with one BLAS thread, tools.blas)."""
    with single_blas_thread(), collection_between_samples() as collector:
        return _run_landing(sc, controller, seed, gnss, start, supervisor, record, collector)


def _run_landing(sc: Scenario, controller: str, seed: int, gnss: str, start: Start | None,
                 supervisor: SupervisorConfig | None, record: bool, collector) -> RunResult:
    wall0, cpu0 = time.perf_counter(), time.process_time()
    rng = np.random.default_rng(seed)
    env_rng, sens_rng, link_rng, gnss_rng = (np.random.default_rng(s) for s in rng.integers(0, 2**63, 4))
    start = start or draw_start(sc, rng)
    waves, wind = draw_environment(sc, env_rng)
    dt, n_ctrl = sc.est_dt, int(round(sc.ctrl_dt / sc.est_dt))
    boat0 = np.array([0.0, 0.0, sc.v_ref, 0.0])
    drone0 = np.zeros(12)
    drone0[0:3] = [start.dx, start.dy, start.h + waves.z(0.0)]
    drone0[3] = start.speed
    plant = Plant(drone0, boat0, waves, wind)
    outages = sc.outages(env_rng, WARMUP_S)
    uplink = Link(sc.comm_delay_s, sc.comm_loss, link_rng, outages)    # boat -> drone
    downlink = Link(sc.comm_delay_s, sc.comm_loss, link_rng, outages)  # drone -> boat
    if gnss == "model":
        gnss_src = ErrorModelGnss(sc.gnss, gnss_rng)
    elif gnss == "raw":
        from tools.sim.gnss_raw import RawGnss
        gnss_src = RawGnss(sc.gnss, gnss_rng)
    else:
        raise ValueError(f"gnss mode must be 'raw' or 'model', got {gnss!r}")
    ctrl, horizon_of = make_controller(controller, sc)
    # Distributed MPC (tools.sim.dmpc_controller): half of the controller runs on the boat and
    # the halves exchange plans over the link. Centralized controllers have no boat node.
    node = getattr(ctrl, "boat_node", None)
    vehicle = SimVehicle(plant, downlink)
    sup = Supervisor(ctrl, vehicle, supervisor or SupervisorConfig())
    zone: SafetyZone = EVAL_ZONE
    ekf = _ekf_init(plant, sens_rng)
    accel_bias = sc.accel_bias * sens_rng.standard_normal(3)

    # the boat's heave estimator has seen the last HEAVE_HISTORY_S of its vertical acceleration
    hdt = HEAVE_RATE_DIV * dt
    heave_est = HeaveEstimator(window=int(round(HEAVE_HISTORY_S / hdt)), n_components=max(1, len(sc.waves)))
    th = np.arange(-HEAVE_HISTORY_S, -1e-9, hdt)
    heave_est.add(th, waves.zddot(th) + sc.accel_noise * sens_rng.standard_normal(th.size))
    heave_model, heave_rx_t = None, -np.inf
    last_boat_rx = -np.inf
    gyro = np.zeros(3)
    boat_cmd_t = WARMUP_S

    T = {k: [] for k in ("t", "dx", "dy", "h_rel", "mode", "horizon", "solver_ms", "solver_cpu_ms", "est_dx",
                         "est_dy", "gnss", "rel_sigma", "cmd_drone", "cmd_boat")}
    track = Track()
    n_steps = int(round((sc.t_max + WARMUP_S) / dt))
    n_heave_fit = int(round(1.0 / dt))                    # boat's heave model refit: 1 Hz
    n_gnss = int(round(1.0 / (sc.gnss.rate_hz * dt)))
    k_stage = ctrl.setup.dt * np.arange(ctrl.setup.N + 1)  # controller stage times (s from now)
    min_margin, viol, viol_at = np.inf, -np.inf, None
    td = None
    contact = False
    quality = "none"
    for i in range(n_steps + 1):
        t = plant.t
        # ---- boat side: IMU into its heave estimator; heave model and GNSS over the link
        if i % HEAVE_RATE_DIV == 0:
            heave_est.add(t, plant.boat_vertical_accel(sens_rng, sc.accel_noise))
        if i % n_heave_fit == 0:
            est = heave_est.estimate()
            if est.trusted:
                uplink.send(t, ("heave", est))
        if i % n_gnss == 0:
            ep = gnss_src.epoch(t, plant.drone[0:3].copy(), plant.drone[3:6].copy(), plant.boat_pos(),
                                plant.boat_vel())
            meas = [ep.drone_fix] if ep.drone_fix is not None else []
            # the baseline needs the boat's RTCM, so it is only known on the drone after the link
            uplink.send(t, ("gnss", ep))
        else:
            meas = []
        for kind, msg in uplink.receive(t):
            if kind == "heave":
                heave_model, heave_rx_t = msg, t
            elif kind == "plan":
                ctrl.receive(t, msg)
            else:
                last_boat_rx = max(last_boat_rx, msg.t)
                if msg.boat_fix is not None:
                    meas.append(msg.boat_fix)
                # Only fixed baselines aid the EKF: a float solution's error is a bias that wanders
                # over tens of seconds, and fusing it epoch by epoch as white noise made the filter
                # overconfident in a 0.5 m-biased relative position that then gated out the fixed
                # baselines once they returned (seen in a waves-gust run). Its quality still
                # reaches the supervisor.
                if msg.baseline is not None and msg.quality == "fix":
                    meas.append(msg.baseline)
                quality = msg.quality
        for kind, cmd in downlink.receive(t):
            if kind == "plan":
                node.receive(t, cmd)
                continue
            plant.u_boat = np.array([cmd.v, cmd.chi])
            boat_cmd_t = t
        if node is not None and i % n_ctrl == 0 and t >= WARMUP_S - 1e-9 and td is None:
            # the boat's half of the distributed MPC; None: it follows the drone's commands
            u_b, plans = node.step(t, plant.boat.copy())
            for m in plans:
                uplink.send(t, ("plan", m))
            if u_b is not None:
                plant.u_boat, boat_cmd_t = np.asarray(u_b, float), t
        if t - boat_cmd_t > BOAT_CMD_TIMEOUT_S:
            plant.u_boat = np.array([0.0 if sc.boat_no_command == "stop" else sc.v_ref, ctrl.setup.psi0])
        imu = plant.drone_imu(t, sens_rng, sc.accel_noise, sc.gyro_noise, accel_bias)
        gyro = imu.gyro
        accel_boat = None if node is not None else _boat_accel(
            vehicle, ekf, heave_model if t - heave_rx_t < 5.0 else None, t)
        ekf.step(t, imu_drone=imu if not plant.motors_off else None, measurements=meas, accel_boat=accel_boat)

        if record and i % n_ctrl == 0:  # world frame, from t = 0: the warm-up included
            d, b = plant.drone, plant.boat
            track.add(t, d[0], d[1], d[2], b[0], b[1], plant.deck_z(), b[3], d[5] - plant.deck_zdot())
        # ---- drone side: supervisor + controller at 10 Hz
        if i % n_ctrl == 0 and t >= WARMUP_S - 1e-9 and td is None:
            out = ekf.output()
            rel = out.relative
            heave = heave_rate = None
            if heave_model is not None and t - heave_rx_t < 5.0:
                heave, heave_rate = _heave_prediction(heave_model, t + k_stage)
            # the quality the supervisor judges is that of the relative position the controller
            # uses: the filter's (fed by fixed baselines only), not the float solution's own sigma
            inp = supervisor_input(t, out, gyro, ctrl.setup.psi0, t - last_boat_rx, heave, heave_rate,
                                   gnss_quality=quality)
            rel_sigma = inp.rel_sigma_m
            if node is not None:
                inp = ctrl.before_step(t, inp, out)
            res = sup.step(inp)
            collector.collect()  # in the sample's idle time, after the timed step (tools.sim.idle_gc)
            if node is not None:
                for m in ctrl.outbox(t):
                    downlink.send(t, ("plan", m))
            st = res.step
            if record:
                T["t"].append(t)
                dx, dy = plant.drone[0] - plant.boat[0], plant.drone[1] - plant.boat[1]
                T["dx"].append(dx), T["dy"].append(dy), T["h_rel"].append(plant.drone[2] - plant.deck_z())
                T["mode"].append(res.mode.value)
                T["horizon"].append(horizon_of(st) if st is not None else np.nan)
                solved = st is not None and st.status.value != "motor_cutoff"
                T["solver_ms"].append(1e3 * st.solve_time if solved else np.nan)
                T["solver_cpu_ms"].append(1e3 * st.cpu_time if solved else np.nan)
                T["est_dx"].append(rel.pos[0]), T["est_dy"].append(rel.pos[1]), T["gnss"].append(quality)
                T["rel_sigma"].append(rel_sigma)
                bc = vehicle.boat_cmd
                T["cmd_drone"].append(plant.u_drone.tolist()), T["cmd_boat"].append((np.nan, np.nan) if bc is None
                                                                                    else (bc.v, bc.chi))
            if res.mode == Mode.TOUCHDOWN:
                dvz = plant.drone[5] - plant.deck_zdot()
                td = (t, float(dvz), float(math.hypot(plant.drone[0] - plant.boat[0], plant.drone[1] - plant.boat[1])))
            if sup.mode == Mode.FAILED:
                break
        # ---- truth safety bookkeeping
        if not plant.motors_off:
            dx, dy = float(plant.drone[0] - plant.boat[0]), float(plant.drone[1] - plant.boat[1])
            h_rel = float(plant.drone[2]) - plant.deck_z()
            fb = _zone_bound(zone, dx, dy)
            min_margin = min(min_margin, h_rel - fb)
            # inside the danger zone proper (bound above the deck); below the deck is the
            # touchdown itself, caught by the contact check right after
            v = fb - h_rel if fb > 0 else -np.inf
            if v > viol:
                viol, viol_at = v, (round(plant.t - WARMUP_S, 2), round(float(dx), 3), round(float(dy), 3),
                                    round(float(h_rel), 3))
            if h_rel <= 0.0 and td is None:
                # the deck came up before the controller cut the motors: count it as a touchdown
                contact = True
                td = (t, float(plant.drone[5] - plant.deck_zdot()), float(math.hypot(dx, dy)))
                plant.cut_motors()
        if td is not None:
            break
        plant.advance(dt)
    trace = {k: np.asarray(v) for k, v in T.items()} if record else {}
    if record:
        track.into(trace, sup.events, 0.0, plant.drone[0:3] if td else None, plant.boat_pos() if td else None)
    return RunResult(
        seed=seed, start=start, controller=controller, gnss_mode=gnss, landed=td is not None,
        attempts=1 + sup.retries, aborts=sup.aborts, abort_reasons=sup.abort_reasons,
        touchdown_t=None if td is None else td[0] - WARMUP_S, touchdown_vz=None if td is None else td[1],
        touchdown_err=None if td is None else td[2], min_margin=min_margin, violation=viol,
        sim_time=plant.t, wall_time=time.perf_counter() - wall0, contact_before_cutoff=contact, trace=trace,
        gnss_counts=dict(gnss_src.counts), link_stats=dict(uplink.stats), ekf_rejected=dict(ekf.rejected),
        clipped=sup.clipped, violation_at=viol_at, cpu_time=time.process_time() - cpu0,
        pauses=sum(e.kind == "mode" and e.mode == Mode.PAUSE.value for e in sup.events),
        climbs=sum(e.kind == "climb" for e in sup.events))
