"""The decoupled landing controller of Algorithm 2 for the quadcopter/boat:
horizontal MPC (or LQR hand-over inside X_f), then the vertical MPC on the
altitude bound derived from the horizontal plan, attitude correction (4.15),
yaw hold and the motor cut-off."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from control.inputs import LANDING_COMMAND_FIELDS, check_command, check_quad_inputs
from control.mpc.horizontal import HorizontalConfig, HorizontalMPC
from control.mpc.linear_model import c2d_zoh
from control.mpc.observer import DisturbanceObserver
from control.mpc.safety import SafetyZone
from control.mpc.vertical import VerticalConfig, VerticalMPC
from control.qp.osqp_solver import SolverSettings
from control.quadboat.attitude import G, correct_attitude
from control.quadboat.model import (BoatParams, QuadParams, quad_vertical_continuous,
                                    quadboat_horizontal_continuous, quadboat_horizontal_reduced)
from control.results import MPCResult, Status

# Largest downward acceleration the attitude correction assumes, as a fraction of g
# (thrust near zero: the vertical-speed loop cannot do more).
VZ_DOT_MIN_FRACTION = 0.9

YAW_RATE_LIMIT = 5.0 / 6.0 * np.pi  # Table 6.2, rad/s


@dataclass
class QuadBoatState:
    """Measured (or estimated) state handed to the controller.

    x_h: [dx, dy, vx, vy, phi, theta, w1, w2, v_usv, dchi_usv] (m, m/s, rad,
    rad/s; dx = drone - boat; dchi = boat course - chi0). h: drone altitude
    (m, up) above the mean deck level; vz (m/s, up); psi drone heading (rad).
    """

    x_h: np.ndarray
    h: float
    vz: float
    psi: float = 0.0


@dataclass
class LandingCommand:
    """Commands to the low-level controllers (rad, rad/s, m/s; boat course absolute)."""

    phi: float
    theta: float
    psidot: float
    vz: float
    v_usv: float
    chi_usv: float
    motors_off: bool = False
    attitude_saturated: bool = False


@dataclass
class LandingStep:
    status: Status
    command: LandingCommand | None
    horizontal: MPCResult | None
    vertical: MPCResult | None
    used_lqr: bool
    solve_time: float  # wall-clock seconds of the whole step
    message: str = ""
    cpu_time: float = 0.0  # CPU seconds of this thread (insensitive to other load on the machine)

    @property
    def ok(self) -> bool:
        return self.status.ok

    @classmethod
    def refused(cls, why: str) -> "LandingStep":
        """The result of a sample whose input was refused (control.inputs): no command."""
        return cls(Status.INVALID_INPUT, None, None, None, False, 0.0, "input refused: " + why)


def checked_step(run, state, heave, heave_rate, n_stages, *args) -> LandingStep:
    """One quadcopter/boat controller sample through control.inputs, for every controller
    with the QuadBoatLandingController.step interface: the inputs are checked before
    ``run(state, heave, heave_rate, *args)`` sees them (refused: Status.INVALID_INPUT and
    nothing run, so no observer, warm start or clock is touched), and an ok result whose
    command has a non-finite field becomes SOLVER_ERROR without a command (never sent).
    n_stages: entries the heave prediction must have (N+1; None = any). Sets solve_time
    (wall-clock s) and cpu_time (CPU s of this thread) of the whole sample."""
    c0, t0 = time.thread_time(), time.perf_counter()
    why = check_quad_inputs(state, heave, heave_rate, n_stages)
    out = LandingStep.refused(why) if why else run(state, heave, heave_rate, *args)
    if out.ok:
        bad = "no command" if out.command is None else check_command(out.command, LANDING_COMMAND_FIELDS)
        if bad:
            out = LandingStep(Status.SOLVER_ERROR, None, out.horizontal, out.vertical, out.used_lqr, 0.0,
                              f"command refused: {bad} ({out.message or out.status.value})")
    out.solve_time = time.perf_counter() - t0
    out.cpu_time = time.thread_time() - c0
    return out


@dataclass
class QuadBoatSetup:
    """Design choices of the quadcopter/boat controller (defaults from B.2 / Table 6.2).

    boat_commanded: False for a platform that cannot be commanded (it sails on its own): the
    horizontal plan then holds the platform's inputs at the trim (speed v_ref, course psi0),
    i.e. the platform is predicted to keep its speed and course instead of being planned for."""

    N: int = 50
    dt: float = 0.1
    psi0: float = 0.0
    v_ref: float = 2.0
    quad: QuadParams = field(default_factory=QuadParams)
    boat: BoatParams = field(default_factory=BoatParams)
    attitude_limit: float = 0.25
    boat_speed_max: float = 5.0
    drone_speed_max: float = 30.0
    course_cmd_limit: float = np.pi / 2
    zone: SafetyZone = field(default_factory=SafetyZone)
    b1_scaling: bool = True
    offset_free: bool = True
    attitude_correction: bool = True
    yaw_gain: float = 1.0
    settings: SolverSettings = field(default_factory=SolverSettings)
    boat_commanded: bool = True


def quadboat_horizontal_config(s: QuadBoatSetup) -> HorizontalConfig:
    # B.2 weights: Q on [dx, dy, vx, vy, v_usv, chi_usv] = 5 5 5 5 15 150 and R on the
    # inputs 15 15 200 200; attitude states get a small weight to keep P definite.
    Q = np.diag([5.0, 5.0, 5.0, 5.0, 0.01, 0.01, 0.0, 0.0, 15.0, 150.0])
    R = np.diag([15.0, 15.0, 200.0, 200.0])
    H = np.zeros((4, 10))
    H[0, 0] = H[1, 1] = H[2, 8] = H[3, 9] = 1.0
    idx = [2, 3, 4, 5, 8]  # vx, vy, phi, theta, v_usv
    G = np.zeros((len(idx), 10))
    G[np.arange(len(idx)), idx] = 1.0
    a, vm = s.attitude_limit, s.drone_speed_max
    g_lb = np.array([-vm, -vm, -a, -a, 0.0])
    g_ub = np.array([vm, vm, a, a, s.boat_speed_max])
    u_lb = np.array([-a, -a, 0.0, -s.course_cmd_limit])
    u_ub = np.array([a, a, s.boat_speed_max, s.course_cmd_limit])
    if not s.boat_commanded:
        u_lb[2:4] = u_ub[2:4] = (s.v_ref, 0.0)  # predicted: the trim inputs (the stage IPM takes lb = ub)
    # Typical magnitudes for OSQP's variable scaling: relative positions of
    # tens of m, speeds of m/s, attitudes at their 0.25 rad limit, attitude
    # rates of ~2 rad/s (w ~ 10 rad/s natural frequency), boat course 0.5 rad.
    x_scale = np.array([10.0, 10.0, 5.0, 5.0, a, a, 2.0, 2.0, s.boat_speed_max, 0.5])
    u_scale = np.array([a, a, s.boat_speed_max, s.course_cmd_limit])
    return HorizontalConfig(N=s.N, Q=Q, R=R, H=H, G=G, g_lb=g_lb, g_ub=g_ub, soft=np.ones(len(idx), bool),
                            u_lb=u_lb, u_ub=u_ub, settings=s.settings, x_scale=x_scale, u_scale=u_scale)


def compose_command(s: "QuadBoatSetup", state: "QuadBoatState", u, vz_cmd: float) -> "LandingCommand":
    """The drone/boat command from the horizontal plan's first input ``u`` (roll, pitch [rad],
    boat speed [m/s], course offset [rad]) and the vertical plan's ``vz_cmd`` [m/s]: the attitude
    corrected for the commanded vertical acceleration (4.15) and a yaw-rate hold on psi0."""
    phi, theta, sat = float(u[0]), float(u[1]), False
    if s.attitude_correction:
        vz_dot = (s.quad.k_w * vz_cmd - state.vz) / s.quad.tau_w
        # the thrust cannot pull the drone down faster than gravity: a descent command right
        # after a climb asks the first-order speed model for more than that
        vz_dot = max(vz_dot, -VZ_DOT_MIN_FRACTION * G)
        phi, theta, sat = correct_attitude(phi, theta, vz_dot, limit=s.attitude_limit)
    err = (s.psi0 - state.psi + np.pi) % (2 * np.pi) - np.pi
    psidot = float(np.clip(s.yaw_gain * err, -YAW_RATE_LIMIT, YAW_RATE_LIMIT))
    return LandingCommand(phi, theta, psidot, vz_cmd, float(u[2]), s.psi0 + float(u[3]),
                          attitude_saturated=sat)


def motor_cutoff_step(s: "QuadBoatSetup", state: "QuadBoatState", heave, h_cut: float, t0: float):
    """Algorithm 2's motor cut-off: the step (motors off) when the drone is within h_cut (m) of
    the deck (heave[0], m; None = flat deck at 0), else None. t0: perf_counter at step start."""
    hv0 = 0.0 if heave is None else float(np.asarray(heave).ravel()[0])
    if not state.h - hv0 <= h_cut:  # written so that a NaN never cuts the motors
        return None
    cmd = LandingCommand(0.0, 0.0, 0.0, 0.0, s.v_ref, s.psi0, motors_off=True)
    return LandingStep(Status.MOTOR_CUTOFF, cmd, None, None, False, time.perf_counter() - t0, "touchdown: motors cut")


class QuadBoatLandingController:
    """Algorithm 2 for the quadcopter/boat scenario."""

    def __init__(self, setup: QuadBoatSetup = QuadBoatSetup()):
        self.setup = s = setup
        full = quadboat_horizontal_continuous(s.quad, s.boat, psi0=s.psi0, v0=s.v_ref)
        self.h_model = quadboat_horizontal_reduced(c2d_zoh(full, s.dt))
        self.v_model = c2d_zoh(quad_vertical_continuous(s.quad), s.dt)
        self.observer = None
        Bd = Cd = None
        if s.offset_free:
            self.observer = DisturbanceObserver.design(self.h_model.A, self.h_model.B)
            Bd, Cd = self.observer.Bd, self.observer.Cd
        self.horizontal = HorizontalMPC(self.h_model, quadboat_horizontal_config(s), Bd, Cd)
        self.vertical = VerticalMPC(VerticalConfig(N=s.N, zone=s.zone, b1_scaling=s.b1_scaling,
                                                   settings=s.settings), self.v_model.A, self.v_model.B)
        self.r = np.array([0.0, 0.0, s.v_ref, 0.0])
        self._observer_started = False

    def step(self, state: QuadBoatState, heave=None, heave_rate=None, warm: bool = True) -> LandingStep:
        """One sample of Algorithm 2. heave, heave_rate: predicted deck height (m) and
        rate (m/s) for stages 0..N (None = flat deck at 0). An input control.inputs refuses
        gives Status.INVALID_INPUT and leaves the controller as it was."""
        return checked_step(self._step, state, heave, heave_rate, self.setup.N + 1, warm)

    def _step(self, state: QuadBoatState, heave, heave_rate, warm: bool) -> LandingStep:
        s = self.setup
        t0 = time.perf_counter()
        x_h = np.asarray(state.x_h, float)
        d = None
        if self.observer is not None:
            if not self._observer_started:
                self.observer.reset(x_h)
                self._observer_started = True
            x_h, d = self.observer.correct(x_h)
        cut = motor_cutoff_step(s, state, heave, self.vertical.cfg.h_cut, t0)
        if cut is not None:
            return cut
        used_lqr = self.horizontal.in_terminal_set(x_h, self.r, d)
        hres = self.horizontal.lqr_command(x_h, self.r, d) if used_lqr else self.horizontal.solve(x_h, self.r, d,
                                                                                                  warm=warm)
        if not hres.ok:
            return LandingStep(hres.status, None, hres, None, used_lqr, time.perf_counter() - t0,
                               "horizontal: " + hres.message)
        vres = self.vertical.solve([state.h, state.vz], hres.x_pred[:, 0], hres.x_pred[:, 1], heave, heave_rate,
                                   warm=warm)
        if not vres.ok:
            return LandingStep(vres.status, None, hres, vres, used_lqr, time.perf_counter() - t0,
                               "vertical: " + vres.message)
        u = hres.command
        cmd = compose_command(s, state, u, float(vres.command[0]))
        if self.observer is not None:
            self.observer.predict(u)
        return LandingStep(Status.LQR if used_lqr else Status.SOLVED, cmd, hres, vres, used_lqr,
                           time.perf_counter() - t0)

    def command_within_limits(self, cmd: LandingCommand) -> bool:
        """Independent check of a command against the configured hard limits."""
        s = self.setup
        a = s.attitude_limit + 1e-12
        vc = self.vertical.cfg
        return (abs(cmd.phi) <= a and abs(cmd.theta) <= a and abs(cmd.psidot) <= YAW_RATE_LIMIT + 1e-12
                and vc.u_min - 1e-12 <= cmd.vz <= vc.u_max + 1e-12
                and -1e-12 <= cmd.v_usv <= s.boat_speed_max + 1e-12
                and abs(cmd.chi_usv - s.psi0) <= s.course_cmd_limit + 1e-12)
