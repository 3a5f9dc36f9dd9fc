"""Fixed-wing landing controllers by name for the `fixedwing-car` simulator. Each has
``setup`` (control.fixedwing.controller.FixedWingSetup) and ``step(x_h, h, gamma)`` returning a
FixedWingStep-like result (status, command [a_uav, gamma, chi_uav, a_ugv, chi_ugv],
horizontal, vertical, solve_time).

* 'mpc': control.fixedwing.controller.FixedWingLandingController (decoupled MPC of 4.3, LTV vertical
  model 4.10, flight-path-angle touchdown constraint 4.2.4), fixed horizon;
* 'vhmpc': control.fixedwing.vhmpc.FixedWingVHController (variable horizon, chapter 5 / 7.5);
* 'pd': control.fixedwing.pd.FixedWingPDController (hybrid PD of 3.1, the baseline of 7.4.1).
"""
from __future__ import annotations

import numpy as np

from control.fixedwing.controller import (FixedWingLandingController, FixedWingSetup, fw_horizontal_config,
                                          intersample_worst)
from control.fixedwing.model import FixedWingParams
from control.mpc.horizontal import HorizontalMPC
from control.mpc.safety import SafetyZone
from control.qp.osqp_solver import SolverSettings

# Safety is judged on the thesis zone (ds 2.0, hs 4.0, dl 0.5); the controller plans on one
# with a 0.3 m landing area, so that the touchdown (which the vertical MPC takes at the first
# sample the bound allows) lands inside dl = 0.5 m despite the estimation error and the
# model gap, and with the slope 0.1 m outwards / plateau 0.1 m higher as the quad-boat sim.
EVAL_ZONE = SafetyZone()
PLAN_ZONE = SafetyZone(ds=1.9, hs=4.1, dl=0.3)
# No wall-clock limits: a seed must reproduce a run on any machine load; step times are
# measured and reported instead (solver_ms_p50/p99).
SETTINGS = SolverSettings(time_limit=0.0, first_time_limit=0.0)


# Thesis 7.5: the fixed-horizon MPC of the FlightGear simulations penalizes the dx, dy error
# with weight 5 (the VH-MPC uses c = 5 instead).
Q_DXDY = 5.0


def fw_setup(ctrl_dt: float, accel_limit: float = FixedWingSetup.accel_limit,
             fw: FixedWingParams | None = None) -> FixedWingSetup:
    return FixedWingSetup(dt=ctrl_dt, zone=PLAN_ZONE, settings=SETTINGS, accel_limit=accel_limit,
                          fw=fw or FixedWingParams())


class InterSampleVertical:
    """The vertical MPC with the safety bound held between samples (measured without it: the
    plan cut the zone's corner 0.27 m deep at r = ds on the identified model without any
    noise); see control.fixedwing.controller.intersample_worst."""

    def __init__(self, vertical):
        self.inner = vertical
        self.cfg = vertical.cfg

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def solve(self, x0, dx_pred, dy_pred, **kw):
        return self.inner.solve(x0, *intersample_worst(self.cfg.zone, dx_pred, dy_pred), **kw)


def _mpc(setup: FixedWingSetup, uav_accel_limit: float | None = None):
    c = FixedWingLandingController(setup)
    cfg = fw_horizontal_config(setup)
    cfg.Q = cfg.Q.copy()
    cfg.Q[0, 0] = cfg.Q[1, 1] = Q_DXDY
    if uav_accel_limit is not None:  # the UAV's own limit: command (input 0) and state (row 1)
        a = float(uav_accel_limit)
        cfg.u_lb, cfg.u_ub, cfg.g_lb, cfg.g_ub = (np.array(v, float) for v in (cfg.u_lb, cfg.u_ub, cfg.g_lb, cfg.g_ub))
        cfg.u_lb[0], cfg.u_ub[0], cfg.g_lb[1], cfg.g_ub[1] = -a, a, -a, a
    c.horizontal = HorizontalMPC(c.h_model, cfg)
    c.vertical = InterSampleVertical(c.vertical)
    return c, lambda step: float(setup.N)


VH_T_MAX = 1e9  # s: the VH horizon searches are bounded by VHConfig.max_trials only (determinism)


def _vhmpc(setup: FixedWingSetup, uav_accel_limit: float | None = None):
    from dataclasses import replace

    from control.fixedwing.vhmpc import FixedWingVHConfig, FixedWingVHController
    d = FixedWingVHConfig()
    cfg = replace(d, horizontal=replace(d.horizontal, t_max=VH_T_MAX, t_first=VH_T_MAX),
                  vertical=replace(d.vertical, t_max=VH_T_MAX, t_first=VH_T_MAX))
    c = FixedWingVHController(setup, cfg)

    def horizon_of(step):
        h = getattr(step, "horizontal", None)
        return float(h.extra.get("N", np.nan)) if h is not None else np.nan
    return c, horizon_of


def _pd(setup: FixedWingSetup, uav_accel_limit: float | None = None):
    from control.fixedwing.pd import FixedWingPDController
    c = FixedWingPDController(setup)
    return c, c.horizon_of


FACTORIES = {"mpc": _mpc, "vhmpc": _vhmpc, "pd": _pd}
NOTES = {"mpc": "mpc: fixed-horizon decoupled MPC of 4.3 (control.fixedwing.controller, N = {N}, dt = {dt} s, dx/dy weight "
                f"{Q_DXDY:g}) with the LTV vertical model, the flight-path-angle touchdown constraint and the "
                "safety bound held between samples",
         "vhmpc": "vhmpc: variable-horizon horizontal and vertical MPC (control.fixedwing.vhmpc, rendezvous "
                  "terminal set), dt = {dt} s, no wall-clock budget in the simulator",
         "pd": "pd: hybrid PD baseline of thesis 3.1 / 7.4.1 (control.fixedwing.pd: PD on dx, dy, flare law 3.2), "
               "dt = {dt} s"}
FW_CONTROLLERS = tuple(FACTORIES)


def make_fw_controller(name: str, ctrl_dt: float, accel_limit: float = FixedWingSetup.accel_limit,
                       fw: FixedWingParams | None = None, uav_accel_limit: float | None = None):
    """(controller, horizon_of(step) -> samples) for a controller name; accel_limit (m/s^2)
    bounds both vehicles' acceleration commands; fw: the UAV model the controller uses
    (default: the C.1 parameters); uav_accel_limit: a tighter UAV acceleration limit for the
    plan (m/s^2; 'mpc' only)."""
    try:
        f = FACTORIES[name]
    except KeyError:
        raise ValueError(f"unknown fixed-wing controller {name!r}; available: {', '.join(FACTORIES)}") from None
    return f(fw_setup(ctrl_dt, accel_limit, fw), uav_accel_limit)


def fw_controller_note(name: str, ctrl_dt: float) -> str:
    s = fw_setup(ctrl_dt)
    return NOTES.get(name, name).format(N=s.N, dt=s.dt)
