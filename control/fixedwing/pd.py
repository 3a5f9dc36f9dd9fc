"""Hybrid PD landing controller of thesis section 3.1 for the fixed-wing drone landing on
a car (the controller of the original experiments, and the baseline of thesis 7.4.1 /
Fig 7.8), with the step() interface of control.fixedwing.controller.FixedWingLandingController.

Horizontal, equations (3.1) in the runway frame (dx, dy = UAV - car, m):
    v_ref_uav = k1 v0 - k0 dx          v_ref_ugv = k3 v_uav + k2 dx + v_ref
    chi_ref_uav = -k4 dy               chi_ref_ugv = k5 dy
The UAV's reference speed v0 is the car's measured speed (k1 = 1), which makes the UAV law
a PD on dx and its rate (the PD of thesis 7.4.1); the car tracks the scenario reference
speed FixedWingSetup.v_ref (k3 = 0) and, by default, k2 = 0: with the car's 10 s
acceleration lag (C.1) a car position term made the relative loop oscillate (measured on
the nonlinear models: dx swinging +-19 m with a 20 s period), so the UAV closes the gap
(3.1 allows any k_i >= 0). The identified autopilots (appendix C.1) take accelerations, so each
speed reference is tracked by a PD speed loop a_cmd = kv (v_ref - v) - ka a (the measured
acceleration is the D term). Vertical: hold a safe altitude outside the descent area, and
the flare law (3.2) on the height above the roof inside it,
    gamma = gamma0 above h_f, else h' + (h + hb)/T = 0, i.e. gamma = asin(-(h + hb) / (T v)).
Limits are the MPC's (FixedWingSetup speeds, accelerations, course; flight-path angle
+-10 deg of the vertical MPC). Gains by pole placement on the C.1 models (fw_pd_gains).
Abort/retry: the fixed-wing supervisor (control.fixedwing.supervisor) in the simulator; the Fig 3.2
automaton control.quadboat.pd.HybridLogic with ``supervised=False``. Units m, s, rad.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from control.fixedwing.controller import FixedWingSetup, FixedWingStep, checked_fw_step, motor_cut
from control.fixedwing.model import FixedWingParams
from control.pd_law import (REPLAY_SAMPLES, SEPARATION, ZETA, FlareLaw, HybridConfig, HybridLogic, PDMode,
                            PDVerticalConfig, PDVertical, first_order_loop_gain, flare_design)
from control.results import MPCResult, Status

GAMMA_MIN, GAMMA_MAX = math.radians(-10.0), math.radians(10.0)  # the vertical MPC's limits
GAMMA_TD = math.radians(-2.0)  # flight-path angle touchdown requirement (4.2.4)
TD_FRACTION = 0.6  # aim at 60 % of the touchdown limit, the margin the quad simulator's MPC plan uses (-0.3/-0.5)


def speed_loop(tau: float, k: float, omega: float, zeta: float = ZETA) -> tuple[float, float]:
    """(kv, ka) of a_cmd = kv (v_ref - v) - ka a around v' = a, a' = (k a_cmd - a)/tau:
    tau s^2 + (1 + k ka) s + k kv = 0 placed at natural frequency omega, damping zeta."""
    if not (tau > 0 and k > 0 and omega > 0):
        raise ValueError(f"speed_loop needs tau, k, omega > 0; got {tau}, {k}, {omega}")
    return tau * omega**2 / k, (2.0 * zeta * omega * tau - 1.0) / k


@dataclass(frozen=True)
class FwPDGains:
    """k0, k2 (1/s): speed reference per m of dx (UAV, car); kv_*, ka_*: speed loops (1/s, s^0);
    lam_uav, lam_ugv (1/s): lateral closing rate per m of dy each vehicle takes on (k4 = lam_uav
    / v_uav, k5 = lam_ugv / v_ugv); k_hold (1/s): altitude hold; flare on the vertical rate
    (m/s); hold_altitude (m above the roof); descend_radius (m, None = zone ds)."""

    k0: float
    k2: float
    kv_uav: float
    ka_uav: float
    kv_ugv: float
    ka_ugv: float
    lam_uav: float
    lam_ugv: float
    k_hold: float
    flare: FlareLaw
    hold_altitude: float
    descend_radius: float | None = None


def course_loop_omega(p: FixedWingParams) -> float:
    """Natural frequency (rad/s) of the identified course response (C.1): sqrt(det) of its
    [chi, x3] system matrix."""
    return math.sqrt(-p.k1 * p.k4 + p.k2 * p.k3)


def fw_pd_gains(setup: FixedWingSetup = FixedWingSetup(), td_fraction: float = TD_FRACTION) -> FwPDGains:
    """Pole placement on appendix C.1. Both speed loops at the UAV autopilot's acceleration
    corner 1/tau_a = 1.67 rad/s, damping 1/sqrt 2 (the MPC weighs both accelerations alike,
    R = 1, 1; the car's 10 s acceleration lag is compensated by the D term). The relative
    position loop k0 is SEPARATION times slower than the UAV speed loop (k2 = 0, see the
    module docstring); laterally each vehicle takes half of its own separated course bandwidth (UAV: natural
    frequency of the C.1 course model; car: 1/tau_chi). Altitude hold: P loop around the
    gamma lag. Flare: control.quadboat.pd.flare_design on the gamma lag at v_ref, descending at
    gamma_min and aiming at td_fraction of the touchdown limit v_ref sin(-2 deg)."""
    fw, ugv, v0 = setup.fw, setup.ugv, setup.v_ref
    w_s = 1.0 / fw.tau_a
    kv_u, ka_u = speed_loop(fw.tau_a, fw.k_a, w_s)
    kv_g, ka_g = speed_loop(ugv.tau_a, ugv.k_a, w_s)
    flare = flare_design(fw.tau_gamma / fw.k_gamma, v0 * math.sin(GAMMA_MIN), td_fraction * v0 * math.sin(GAMMA_TD))
    return FwPDGains(k0=w_s / SEPARATION, k2=0.0, kv_uav=kv_u, ka_uav=ka_u, kv_ugv=kv_g, ka_ugv=ka_g,
                     lam_uav=course_loop_omega(fw) / SEPARATION / 2.0,
                     lam_ugv=1.0 / ugv.tau_chi / SEPARATION / 2.0,
                     k_hold=first_order_loop_gain(fw.tau_gamma / fw.k_gamma), flare=flare,
                     hold_altitude=setup.zone.hs + 1.0)


def fw_horizontal_pd(x_h: np.ndarray, g: FwPDGains, s: FixedWingSetup) -> np.ndarray:
    """[a_cmd_uav, chi_cmd_uav, a_cmd_ugv, chi_cmd_ugv] from x_h = [dx, dy, v_uav, a_uav,
    chi_uav, x3, v_ugv, a_ugv, chi_ugv] (m, m/s, m/s^2, rad)."""
    dx, dy, v_u, a_u, _, _, v_g, a_g, _ = (float(v) for v in x_h)
    a_lim, c_lim = s.accel_limit, s.course_limit
    vr_u = float(np.clip(v_g - g.k0 * dx, s.v_min, s.v_max))
    vr_g = float(np.clip(s.v_ref + g.k2 * dx, 0.0, s.v_max))  # k3 = 0
    a_cmd_u = float(np.clip(g.kv_uav * (vr_u - v_u) - g.ka_uav * a_u, -a_lim, a_lim))
    a_cmd_g = float(np.clip(g.kv_ugv * (vr_g - v_g) - g.ka_ugv * a_g, -a_lim, a_lim))
    chi_u = float(np.clip(-g.lam_uav * dy / max(v_u, 1.0), -c_lim, c_lim))
    chi_g = float(np.clip(g.lam_ugv * dy / max(v_g, 1.0), -c_lim, c_lim))
    return np.array([a_cmd_u, chi_u, a_cmd_g, chi_g])


class FixedWingPDController:
    """Hybrid PD of 3.1 for the fixed-wing/car scenario. step() returns a FixedWingStep whose
    status is SOLVED (MOTOR_CUTOFF at h <= h_cut; INVALID_INPUT for an input control.inputs
    refuses) and
    whose horizontal/vertical "plans" are the current command held (for the supervisor's replay)."""

    def __init__(self, setup: FixedWingSetup = FixedWingSetup(), gains: FwPDGains | None = None,
                 supervised: bool = True, hybrid: HybridConfig | None = None):
        self.setup = s = setup
        self.gains = g = gains or fw_pd_gains(s)
        self.vertical = PDVertical(PDVerticalConfig(zone=s.zone, u_min=GAMMA_MIN, u_max=GAMMA_MAX,
                                                    td_rate=GAMMA_TD))
        self.supervised = supervised
        self.hybrid_cfg = hybrid or HybridConfig(safe_altitude=g.hold_altitude)
        self.reset()

    def reset(self) -> None:
        self.logic = HybridLogic(self.setup.zone, self.hybrid_cfg, self.gains.descend_radius)
        self._t = 0.0

    @staticmethod
    def horizon_of(step) -> float:
        return float("nan")

    @property
    def mode(self) -> PDMode:
        return self.logic.mode

    def step(self, x_h, h: float, gamma: float, warm: bool = True) -> FixedWingStep:
        """One sample (setup.dt): x_h as fw_horizontal_pd, h height above the roof (m), gamma
        flight-path angle (rad); warm is ignored. An input control.inputs refuses gives
        Status.INVALID_INPUT (the automaton's clock does not advance)."""
        return checked_fw_step(self._step, x_h, h, gamma)

    def _step(self, x_h: np.ndarray, h: float, gamma: float) -> FixedWingStep:
        s, g, vc = self.setup, self.gains, self.vertical.cfg
        if self.supervised:
            if motor_cut(h, gamma, vc.h_cut):
                return FixedWingStep(Status.MOTOR_CUTOFF, np.zeros(5), None, None, 0.0)
            r = float(s.zone.radius(x_h[0], x_h[1]))
            mode = PDMode.DESCEND if r < (s.zone.ds if g.descend_radius is None else g.descend_radius) \
                else PDMode.HOLD
        else:
            self._t += s.dt
            mode = self.logic.update(self._t, x_h[0], x_h[1], h)
            if mode == PDMode.LANDED:
                return FixedWingStep(Status.MOTOR_CUTOFF, np.zeros(5), None, None, 0.0)
        u = fw_horizontal_pd(x_h, g, s)
        v = max(float(x_h[2]), 1.0)
        if mode == PDMode.DESCEND:
            rate = float(g.flare.rate(h))
        elif mode == PDMode.ABORT:
            rate = v * math.sin(vc.u_max)
        else:  # HOLD, SAFE_HOLD, FAILED
            rate = g.k_hold * (g.hold_altitude - h)
        gam = float(np.clip(math.asin(float(np.clip(rate / v, -1.0, 1.0))), vc.u_min, vc.u_max))
        cmd = np.array([u[0], gam, u[1], u[2], u[3]])
        hres = MPCResult(Status.SOLVED, u, None, np.tile(u, (REPLAY_SAMPLES, 1)), 0.0, extra={"mode": mode.value})
        vres = MPCResult(Status.SOLVED, np.array([gam]), None, np.full((REPLAY_SAMPLES, 1), gam), 0.0)
        return FixedWingStep(Status.SOLVED, cmd, hres, vres, 0.0)
