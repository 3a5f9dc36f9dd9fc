"""Hybrid PD landing controller of thesis section 3.1 (the controller of the original
fixed-wing-on-car experiments, Fig 3.2) for the quadcopter landing on a boat, and the
pieces it shares with the fixed-wing variant (control.fixedwing.pd): the flare law (3.2), the
pole-placement gain design and the Fig 3.2 zone automaton with abort and retry.

Horizontal (3.1): PD on the relative position and velocity (drone - boat, ENU m, m/s)
to a horizontal acceleration, inverted to roll/pitch with the small-angle model the MPC
uses; the boat is commanded too, as the ground vehicle is in (3.1): its speed grows
with the along-track offset (k2 term) and its course turns towards the cross-track
offset (k5 term). Vertical: hold a safe altitude above the deck outside the descent
area (zone radius >= ds, the supervisor's DESCEND test); inside it descend with the
altitude-dependent flare law (3.2) written for the vertical speed relative to the deck:
    v_z = v_z0                     for h >= h_f = -v_z0 T - h_b
    h' + (h + h_b)/T = 0           below (h = height above the deck),
plus the predicted deck rate tau_w ahead (deck_rate_preview) in both modes.
Limits are those of the MPC (QuadBoatSetup: attitude +-0.25 rad, boat speed and course;
vertical speed +-2.5 m/s). Gains come from the Table C.1 models, not from tuning:
see ``quad_pd_gains``.

Abort and retry: in the simulator the supervisor (control.quadboat.supervisor, the "outer
controller" of thesis 7.4.1 that watches both MPC and PD) does it. ``HybridLogic`` is the
same Fig 3.2 automaton for running the PD without that supervisor (``supervised=False``)
and for the fixed-wing PD.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from control.pd_law import (REPLAY_SAMPLES, SEPARATION, FlareLaw, HybridConfig, HybridLogic, PDMode,
                            PDVertical, PDVerticalConfig, first_order_loop_gain, flare_design,
                            pd_second_order)
from control.quadboat.attitude import correct_attitude
from control.quadboat.controller import (YAW_RATE_LIMIT, LandingCommand, LandingStep, QuadBoatSetup,
                                         QuadBoatState, checked_step)
from control.quadboat.model import G, BoatParams, QuadParams
from control.results import MPCResult, Status

@dataclass(frozen=True)
class QuadPDGains:
    """kp (1/s^2), kd (1/s): horizontal PD; k_hold (1/s): altitude hold; k_boat_v (1/s): boat
    speed per m of along-track offset (k2 of 3.1); k_boat_chi (1/s): boat course (rad) per
    m/s of cross-track closing wanted (k5 of 3.1, divided by v_ref in use); hold_altitude
    (m above the deck) outside the descent area; descend_radius (m, None = the zone's ds)."""

    kp: float
    kd: float
    k_hold: float
    k_boat_v: float
    k_boat_chi: float
    flare: FlareLaw
    hold_altitude: float = 5.0
    descend_radius: float | None = None


def quad_pd_gains(quad: QuadParams = QuadParams(), boat: BoatParams = BoatParams(), vz_min: float = -2.5,
                  td_rate: float = -0.3, hold_altitude: float = 5.0) -> QuadPDGains:
    """Gains by pole placement on the Table C.1 responses.

    Horizontal: the slower attitude loop (roll, omega 9 rad/s) is the inner loop; the
    relative-position loop gets omega_p = 9/5 = 1.8 rad/s at damping 1/sqrt 2 (drag is fed
    forward, so the outer plant is a double integrator). Altitude hold: P loop around the
    first-order v_z response (tau_w 0.4 s) at damping 1/sqrt 2. Boat (3.1's k2, k5): P loops
    around the boat's speed and course lags at damping 1/sqrt 2. Flare: flare_design on
    tau_w, descending at the v_z limit, aiming at td_rate (the simulator passes the MPC's
    planned touchdown rate, so both controllers aim at the same value)."""
    omega_p = min(quad.w_phi, quad.w_theta) / SEPARATION
    kp, kd = pd_second_order(omega_p)
    return QuadPDGains(kp=kp, kd=kd, k_hold=first_order_loop_gain(quad.tau_w / quad.k_w),
                       k_boat_v=first_order_loop_gain(boat.tau_v) / boat.k_v,
                       k_boat_chi=first_order_loop_gain(boat.tau_chi) / boat.k_chi,
                       flare=flare_design(quad.tau_w, vz_min, td_rate), hold_altitude=hold_altitude)


def quad_horizontal_pd(x_h: np.ndarray, psi: float, g: QuadPDGains, s: QuadBoatSetup) -> np.ndarray:
    """[phi, theta (rad), boat speed (m/s), boat course offset (rad)] from the horizontal
    state x_h of QuadBoatState (B.2 order) and the drone heading psi (rad)."""
    dp = x_h[0:2]
    v = x_h[2:4]
    chi_b = s.psi0 + x_h[9]
    v_rel = v - x_h[8] * np.array([math.cos(chi_b), math.sin(chi_b)])
    a = -g.kp * dp - g.kd * v_rel + np.array([s.quad.kd_x * v[0], s.quad.kd_y * v[1]])  # drag fed forward
    c, sn = math.cos(psi), math.sin(psi)
    lim = s.attitude_limit
    theta = float(np.clip((c * a[0] + sn * a[1]) / G, -lim, lim))
    phi = float(np.clip((sn * a[0] - c * a[1]) / G, -lim, lim))
    c0, s0 = math.cos(s.psi0), math.sin(s.psi0)
    along, cross = c0 * dp[0] + s0 * dp[1], -s0 * dp[0] + c0 * dp[1]
    v_b = float(np.clip(s.v_ref + g.k_boat_v * along, 0.0, s.boat_speed_max))
    dchi = float(np.clip(g.k_boat_chi * cross / max(s.v_ref, 0.5), -s.course_cmd_limit, s.course_cmd_limit))
    return np.array([phi, theta, v_b, dchi])


VZ_DOT_MAX = 5.0  # m/s^2, the SDK's vertical acceleration limit (thesis 4.5.3)


def _compose(s: QuadBoatSetup, state: QuadBoatState, u: np.ndarray, vz: float) -> LandingCommand:
    """control.quadboat.controller.compose_command (attitude correction 4.15, yaw hold on psi0) with the
    predicted vertical acceleration bounded by the SDK's +-5 m/s^2 (4.5.3): a PD steps its
    v_z command (hold -> descend, -> cut-off) where the MPC's plan is smooth, and the
    first-order prediction (k_w vz_cmd - vz)/tau_w of such a step can exceed g, which leaves
    4.15 undefined."""
    phi, theta, sat = float(u[0]), float(u[1]), False
    if s.attitude_correction:
        vz_dot = float(np.clip((s.quad.k_w * vz - state.vz) / s.quad.tau_w, -VZ_DOT_MAX, VZ_DOT_MAX))
        phi, theta, sat = correct_attitude(phi, theta, vz_dot, limit=s.attitude_limit)
    err = (s.psi0 - state.psi + math.pi) % (2 * math.pi) - math.pi
    psidot = float(np.clip(s.yaw_gain * err, -YAW_RATE_LIMIT, YAW_RATE_LIMIT))
    return LandingCommand(phi, theta, psidot, vz, float(u[2]), s.psi0 + float(u[3]), attitude_saturated=sat)


def deck_rate_preview(heave_rate, dt: float, tau: float) -> float:
    """Deck rate (m/s) predicted tau seconds ahead, from the heave-rate prediction at stages
    0, dt, 2 dt, ...: a first-order velocity loop (time constant tau) delivers a slowly
    varying command about tau late, so feeding the deck rate forward tau early compensates
    the lag (the MPC gets the same prediction over its horizon)."""
    r = np.asarray(heave_rate, float).ravel()
    if r.size == 0:
        raise ValueError("deck_rate_preview: empty heave-rate prediction")
    return float(np.interp(tau, dt * np.arange(r.size), r))


class QuadBoatPDController:
    """Hybrid PD of thesis 3.1 with the step() interface of QuadBoatLandingController, so the
    supervisor and the simulator drive it unchanged. A PD has no optimisation: the status is
    SOLVED (or MOTOR_CUTOFF at h <= h_cut) unless control.inputs refuses the input
    (INVALID_INPUT).

    supervised=True (simulator): the supervisor does abort/retry and only calls step() in its
    landing modes. supervised=False: the built-in Fig 3.2 automaton (``self.logic``) does."""

    def __init__(self, setup: QuadBoatSetup = QuadBoatSetup(), gains: QuadPDGains | None = None,
                 supervised: bool = True, hybrid: HybridConfig | None = None):
        self.setup = s = setup
        lo, hi = -2.5, 2.5  # vertical speed command limits of the vertical MPC (appendix B.2)
        self.gains = gains or quad_pd_gains(s.quad, s.boat, vz_min=lo)
        self.vertical = PDVertical(PDVerticalConfig(zone=s.zone, u_min=lo, u_max=hi,
                                                    td_rate=self.gains.flare.touchdown_rate))
        self.supervised = supervised
        self.hybrid_cfg = hybrid or HybridConfig(safe_altitude=self.gains.hold_altitude)
        self.reset()

    def reset(self) -> None:
        self.logic = HybridLogic(self.setup.zone, self.hybrid_cfg, self.gains.descend_radius)
        self._t = 0.0

    @staticmethod
    def horizon_of(step) -> float:
        return float("nan")  # no prediction horizon

    @property
    def mode(self) -> PDMode:
        return self.logic.mode

    def command_within_limits(self, cmd: LandingCommand) -> bool:
        s, vc, e = self.setup, self.vertical.cfg, 1e-12
        return (abs(cmd.phi) <= s.attitude_limit + e and abs(cmd.theta) <= s.attitude_limit + e
                and abs(cmd.psidot) <= YAW_RATE_LIMIT + e and vc.u_min - e <= cmd.vz <= vc.u_max + e
                and -e <= cmd.v_usv <= s.boat_speed_max + e and abs(cmd.chi_usv - s.psi0) <= s.course_cmd_limit + e)

    def step(self, state: QuadBoatState, heave=None, heave_rate=None, warm: bool = True) -> LandingStep:
        """One sample (the controller's dt). heave, heave_rate: predicted deck height (m) and
        rate (m/s) at stages 0, dt, ... (None = flat deck): the height at stage 0 and the rate
        tau_w ahead are used; warm is ignored. An input control.inputs refuses gives
        Status.INVALID_INPUT (the automaton's clock does not advance)."""
        return checked_step(self._step, state, heave, heave_rate, None)

    def _step(self, state: QuadBoatState, heave, heave_rate) -> LandingStep:
        s, g, vc = self.setup, self.gains, self.vertical.cfg
        x_h = np.asarray(state.x_h, float)
        hv0 = 0.0 if heave is None else float(np.asarray(heave, float).ravel()[0])
        hr0 = 0.0 if heave_rate is None else deck_rate_preview(heave_rate, s.dt, s.quad.tau_w)
        h_rel = state.h - hv0
        if self.supervised:
            if h_rel <= vc.h_cut:
                return self._cutoff()
            r = float(s.zone.radius(x_h[0], x_h[1]))
            rd = s.zone.ds if g.descend_radius is None else g.descend_radius
            mode = PDMode.DESCEND if r < rd else PDMode.HOLD
        else:
            self._t += s.dt
            mode = self.logic.update(self._t, x_h[0], x_h[1], h_rel)
            if mode == PDMode.LANDED:
                return self._cutoff()
        u = quad_horizontal_pd(x_h, state.psi, g, s)
        if mode == PDMode.DESCEND:
            # flare (3.2) on the height above the deck, plus the deck's own rate
            vz = hr0 + float(g.flare.rate(h_rel))
        elif mode == PDMode.ABORT:
            vz = vc.u_max
        else:  # HOLD, SAFE_HOLD, FAILED: hold the safe altitude above the deck (as the supervisor does)
            vz = hr0 + g.k_hold * (g.hold_altitude - h_rel)
        vz = float(np.clip(vz, vc.u_min, vc.u_max))
        cmd = _compose(s, state, u, vz)
        # the "plan" a PD can offer for replay is its command held
        hres = MPCResult(Status.SOLVED, u, None, np.tile(u, (REPLAY_SAMPLES, 1)), 0.0, extra={"mode": mode.value})
        vres = MPCResult(Status.SOLVED, np.array([vz]), None, np.full((REPLAY_SAMPLES, 1), vz), 0.0)
        return LandingStep(Status.SOLVED, cmd, hres, vres, False, 0.0, f"PD {mode.value}")

    def _cutoff(self) -> LandingStep:
        s = self.setup
        cmd = LandingCommand(0.0, 0.0, 0.0, 0.0, s.v_ref, s.psi0, motors_off=True)
        return LandingStep(Status.MOTOR_CUTOFF, cmd, None, None, False, 0.0, "touchdown: motors cut")
