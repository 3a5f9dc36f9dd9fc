"""Decoupled landing controller (Algorithm 2 / section 4.3) for the fixed-wing
drone landing on a ground vehicle, with the LTV vertical model (4.10) built
from the ground speed predicted by the horizontal plan, plus a closed-loop
simulation on the nonlinear models (3.7, 3.8). Frames and units as in
control.fixedwing.model (runway-aligned, m, rad, s)."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from control.fixedwing.model import (FixedWingParams, UGVParams, fixedwing_nonlinear, fixedwing_vertical_ltv,
                                     fw_ugv_horizontal_continuous, fw_ugv_horizontal_reduced, ugv_nonlinear)
from control.inputs import FW_COMMAND_FIELDS, check_command, check_fw_inputs
from control.mpc.horizontal import HorizontalConfig, HorizontalMPC
from control.mpc.linear_model import c2d_zoh, rk4_step
from control.mpc.safety import SafetyZone
from control.mpc.vertical import VerticalMPC, fixedwing_vertical_config
from control.qp.osqp_solver import SolverSettings
from control.results import MPCResult, Status


@dataclass
class FixedWingSetup:
    """Sampling time 0.4 s as in the thesis' section 4.4 simulations."""

    N: int = 50
    dt: float = 0.4
    v_ref: float = 20.0
    v_min: float = 15.0
    v_max: float = 30.0
    accel_limit: float = 3.0
    course_limit: float = 0.5
    zone: SafetyZone = field(default_factory=SafetyZone)
    b1_scaling: bool = True
    w_max: tuple[float, float] | None = (0.05, 0.005)  # altitude (m), flight path angle (rad) per step
    fw: FixedWingParams = field(default_factory=FixedWingParams)
    ugv: UGVParams = field(default_factory=UGVParams)
    settings: SolverSettings = field(default_factory=SolverSettings)
    # rad added to the touchdown line the fixed-horizon vertical MPC plans on (touchdown_line).
    # Its plans ride the line to the roof (JSBSim touchdowns within 0.1 deg of it), and the
    # JSBSim Rascal's flight path lags the identified first-order model: without the margin 2 of
    # 900 JSBSim landings (seeds 3, 5, 7) ended 0.02-0.06 deg below gamma_td. The VH-MPC, whose
    # plan ends at its own landing time, touched down 0.02-0.07 deg above the line in those
    # runs and plans on the linearized line (control.fixedwing.vhmpc).
    touchdown_margin: float = math.radians(0.25)


def touchdown_line(setup: FixedWingSetup, gamma_td: float, v_stage) -> np.ndarray:
    """Offset (rad) of the touchdown line gamma >= k1 h + offset at each stage, from the stage's
    predicted speed v_stage (m/s): the sink-rate constraint (3.11) w = v gamma >= w_td with
    w_td = v0 gamma_td, at the speed the plan flies there instead of linearized about v0
    (4.2.4; landing at 21 m/s the linearized line allows a sink 5 % beyond w_td), plus
    setup.touchdown_margin."""
    v = np.maximum(np.asarray(v_stage, float), 1.0)
    return setup.v_ref * gamma_td / v + setup.touchdown_margin


COURSE_R = (1.0, 30.0, 1.0, 100.0)  # input weights [a_uav, chi_uav, a_ugv, chi_ugv] (see fw_horizontal_config)


def fw_horizontal_config(s: FixedWingSetup) -> HorizontalConfig:
    """State [dx, dy, v_uav, a_uav, chi_uav, x3, v_ugv, a_ugv, chi_ugv]; inputs [a_uav, chi_uav, a_ugv, chi_ugv]."""
    H = np.zeros((4, 9))
    H[0, 0] = H[1, 1] = H[2, 6] = H[3, 8] = 1.0
    idx = [2, 3, 6, 7]
    G = np.zeros((4, 9))
    G[np.arange(4), idx] = 1.0
    a = s.accel_limit
    # Course-command weights 30 (UAV) and 100 (car) per rad^2: at 10 each the plan closed a
    # 1 m lateral error within one or two 0.4 s samples, mostly by swerving the car +-28 deg
    # at 20 m/s; on the JSBSim Rascal, whose course answers ~0.3 s late, that loop
    # limit-cycled at a 1.6 s period (+-2 m, measured: 6 of 10 starts into the danger zone).
    # The heavier weights keep the lateral loop well inside the band where the identified
    # course model holds, and a car's steering at speed gentle (JSBSim, seed 3, 30 starts,
    # fixed-horizon MPC, first attempt: 60 % / 63 % at 10/10 with the autopilot before / after
    # its yaw-damper retune, 100 % at 30/100 with either).
    return HorizontalConfig(N=s.N, Q=np.diag([1, 1, 1, 0.1, 1, 0.1, 1, 0.1, 10.0]), R=np.diag(COURSE_R),
                            H=H, G=G, g_lb=np.array([s.v_min, -a, 0.0, -a]), g_ub=np.array([s.v_max, a, s.v_max, a]),
                            soft=np.ones(4, bool), u_lb=np.array([-a, -s.course_limit, -a, -s.course_limit]),
                            u_ub=np.array([a, s.course_limit, a, s.course_limit]), settings=s.settings)


def intersample_worst(zone: SafetyZone, dx, dy) -> tuple[np.ndarray, np.ndarray]:
    """Per stage k, the relative position (m) among the plan's stages k-1, k, k+1 with the
    largest zone radius, for holding the safety bound between samples.

    The bound f_b is imposed at the sample instants only; at 0.4 s and a few m/s of relative
    speed the UAV moves 1-2 m between samples, and a plan that drops from the plateau (outside
    ds) to the slope in one sample cuts the zone's corner in between. Along one sample the
    relative motion is close to a straight segment, on which the (square or circular) radius
    is convex and f_b non-decreasing in it, so f_b there is at most its larger end value;
    requiring h_k >= f_b at the positions returned here keeps both ends of every segment, and
    so the whole segment, above the bound."""
    dx, dy = np.asarray(dx, float), np.asarray(dy, float)
    r = zone.radius(dx, dy)
    n = r.size
    idx = np.arange(n)
    cand = np.stack([np.maximum(idx - 1, 0), idx, np.minimum(idx + 1, n - 1)])
    pick = cand[np.argmax(r[cand], axis=0), idx]
    return dx[pick], dy[pick]


@dataclass
class FixedWingStep:
    status: Status
    command: np.ndarray | None  # [a_cmd_uav, gamma_cmd, chi_cmd_uav, a_cmd_ugv, chi_cmd_ugv]; None on failure
    horizontal: MPCResult | None
    vertical: MPCResult | None
    solve_time: float
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status.ok

    @classmethod
    def refused(cls, why: str) -> "FixedWingStep":
        """The result of a sample whose input was refused (control.inputs): no command."""
        return cls(Status.INVALID_INPUT, None, None, None, 0.0, "input refused: " + why)


def checked_fw_step(run, x_h, h, gamma, *args) -> FixedWingStep:
    """One fixed-wing controller sample through control.inputs (as control.quadboat.controller.checked_step):
    x_h, h, gamma are checked before ``run(x_h array, float h, float gamma, *args)`` sees them
    (refused: Status.INVALID_INPUT, nothing run), and an ok result with a non-finite command
    field becomes SOLVER_ERROR without a command. Sets solve_time (wall-clock s)."""
    t0 = time.perf_counter()
    why = check_fw_inputs(x_h, h, gamma)
    out = FixedWingStep.refused(why) if why else run(np.asarray(x_h, float).ravel(), float(h), float(gamma), *args)
    if out.ok:
        bad = "no command" if out.command is None else check_command(out.command, FW_COMMAND_FIELDS)
        if bad:
            out = FixedWingStep(Status.SOLVER_ERROR, None, out.horizontal, out.vertical, 0.0, "command refused: " + bad)
    out.solve_time = time.perf_counter() - t0
    return out


def motor_cut(h: float, gamma: float, h_cut: float) -> bool:
    """Algorithm 2's motor cut-off for the fixed-wing: at h <= h_cut (m above the roof), but not
    while the flight path (gamma, rad) still points up. An aircraft that balloons in the flare
    and has its motor cut at the roof floats on for seconds without control, falling behind
    the car (JSBSim Rascal: 2.7 s, then a roof contact 1.9 m from the centre); flown on, the
    controller settles it onto the roof."""
    return h <= h_cut and gamma <= 0.0


class FixedWingLandingController:
    def __init__(self, setup: FixedWingSetup = FixedWingSetup()):
        self.setup = s = setup
        full = fw_ugv_horizontal_continuous(s.fw, s.ugv, v0=s.v_ref)
        self.h_model = fw_ugv_horizontal_reduced(c2d_zoh(full, s.dt))
        self.horizontal = HorizontalMPC(self.h_model, fw_horizontal_config(s))
        self.vertical = VerticalMPC(fixedwing_vertical_config(s.N, zone=s.zone, b1_scaling=s.b1_scaling,
                                                              w_max=s.w_max, settings=s.settings), ltv=True)
        self.r = np.array([0.0, 0.0, s.v_ref, 0.0])

    def step(self, x_h, h: float, gamma: float, warm: bool = True) -> FixedWingStep:
        """x_h [dx, dy, v_uav, a_uav, chi_uav, x3, v_ugv, a_ugv, chi_ugv], h (m above the roof),
        gamma (rad); an input control.inputs refuses gives Status.INVALID_INPUT."""
        return checked_fw_step(self._step, x_h, h, gamma, warm)

    def _step(self, x_h: np.ndarray, h: float, gamma: float, warm: bool) -> FixedWingStep:
        t0 = time.perf_counter()
        if motor_cut(h, gamma, self.vertical.cfg.h_cut):
            return FixedWingStep(Status.MOTOR_CUTOFF, np.zeros(5), None, None, time.perf_counter() - t0)
        lqr = self.horizontal.in_terminal_set(x_h, self.r)
        hres = self.horizontal.lqr_command(x_h, self.r) if lqr else self.horizontal.solve(x_h, self.r, warm=warm)
        if not hres.ok:
            return FixedWingStep(hres.status, None, hres, None, time.perf_counter() - t0)
        v_star = np.maximum(hres.x_pred[:-1, 2], 1.0)  # predicted ground speed, stages 0..N-1
        A, B = fixedwing_vertical_ltv(v_star, self.setup.dt, self.setup.fw)
        td = touchdown_line(self.setup, self.vertical.cfg.td_rate, hres.x_pred[:, 2])
        vres = self.vertical.solve([h, gamma], hres.x_pred[:, 0], hres.x_pred[:, 1], A_seq=A, B_seq=B, warm=warm,
                                   td_offset=td)
        if not vres.ok:
            return FixedWingStep(vres.status, None, hres, vres, time.perf_counter() - t0)
        u = hres.command
        cmd = np.array([u[0], vres.command[0], u[1], u[2], u[3]])
        return FixedWingStep(Status.LQR if lqr else Status.SOLVED, cmd, hres, vres, time.perf_counter() - t0)


@dataclass
class FixedWingLog:
    t: np.ndarray
    uav: np.ndarray  # (T, 8) [x, y, h, v, a, gamma, chi, x3]
    ugv: np.ndarray  # (T, 5) [x, y, v, a, chi]
    status: list
    touchdown_time: float | None = None
    touchdown_w: float | None = None  # vertical speed v sin(gamma) at touchdown, m/s

    @property
    def dx(self):
        return self.uav[:, 0] - self.ugv[:, 0]

    @property
    def dy(self):
        return self.uav[:, 1] - self.ugv[:, 1]


def simulate_fixedwing_landing(ctrl: FixedWingLandingController, uav0, ugv0, T: float, accel_ext=None) -> FixedWingLog:
    """Closed loop on the nonlinear models; stops at touchdown or on the first failed step."""
    s = ctrl.setup
    uav, ugv = np.asarray(uav0, float).copy(), np.asarray(ugv0, float).copy()
    ts, U, G, st = [], [], [], []
    td = w = None
    for i in range(int(round(T / s.dt)) + 1):
        t = i * s.dt
        ts.append(t), U.append(uav.copy()), G.append(ugv.copy())
        x_h = np.array([uav[0] - ugv[0], uav[1] - ugv[1], uav[3], uav[4], uav[6], uav[7], ugv[2], ugv[3], ugv[4]])
        step = ctrl.step(x_h, uav[2], uav[5])
        st.append(step.status.value)
        if step.status is Status.MOTOR_CUTOFF:
            td, w = t, float(uav[3] * np.sin(uav[5]))
            break
        if not step.ok:
            break
        c = step.command
        uav = rk4_step(lambda x, u, t: fixedwing_nonlinear(x, u, t, s.fw, accel_ext), uav, c[:3], s.dt, t=t)
        ugv = rk4_step(lambda x, u, t: ugv_nonlinear(x, u, t, s.ugv), ugv, c[3:], s.dt, t=t)
    return FixedWingLog(np.array(ts), np.array(U), np.array(G), st, td, w)
