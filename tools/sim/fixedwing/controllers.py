"""Fixed-wing landing controllers by name for the `fixedwing-car` simulator. Each has
``setup`` (control.landing_fw.FixedWingSetup) and ``step(x_h, h, gamma)`` returning a
FixedWingStep-like result (status, command [a_uav, gamma, chi_uav, a_ugv, chi_ugv],
horizontal, vertical, solve_time).

* 'mpc': control.landing_fw.FixedWingLandingController (decoupled MPC of 4.3, LTV vertical
  model 4.10, flight-path-angle touchdown constraint 4.2.4), fixed horizon.
"""
from __future__ import annotations

import numpy as np

from control.landing_fw import FixedWingLandingController, FixedWingSetup
from control.safety import SafetyZone
from control.solver import SolverSettings

# Safety is judged on the thesis zone (ds 2.0, hs 4.0, dl 0.5); the controller plans on one
# with a 0.3 m landing area, so that the touchdown (which the vertical MPC takes at the first
# sample the bound allows) lands inside dl = 0.5 m despite the estimation error and the
# model gap, and with the slope 0.1 m outwards / plateau 0.1 m higher as the quad-boat sim.
EVAL_ZONE = SafetyZone()
PLAN_ZONE = SafetyZone(ds=1.9, hs=4.1, dl=0.3)
# No wall-clock limits: a seed must reproduce a run on any machine load; step times are
# measured and reported instead (solver_ms_p50/p99).
SETTINGS = SolverSettings(time_limit=0.0, first_time_limit=0.0)


def fw_setup(ctrl_dt: float) -> FixedWingSetup:
    return FixedWingSetup(dt=ctrl_dt, zone=PLAN_ZONE, settings=SETTINGS)


class InterSampleVertical:
    """The vertical MPC with the safety bound held between samples.

    The bound f_b is imposed at the sample instants only; at 0.4 s and a few m/s of
    relative speed the UAV moves 1-2 m between samples, and a plan that drops from the
    plateau (outside ds) to the slope in one sample cuts the zone's corner in between
    (measured: 0.27 m deep at r = ds on the identified model without any noise). Along one
    sample the relative motion is close to a straight segment, on which the square (or
    circular) radius is convex and f_b non-decreasing in it, so f_b there is at most its
    larger end value; requiring h_k >= f_b at stages k-1, k, k+1 therefore keeps both ends
    of every segment above the bound over the whole segment. Done by handing the vertical
    MPC, per stage, the neighbouring relative position with the largest radius.
    """

    def __init__(self, vertical):
        self.inner = vertical
        self.cfg = vertical.cfg

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def solve(self, x0, dx_pred, dy_pred, **kw):
        dx, dy = np.asarray(dx_pred, float), np.asarray(dy_pred, float)
        r = self.cfg.zone.radius(dx, dy)
        n = r.size
        idx = np.arange(n)
        cand = np.stack([np.maximum(idx - 1, 0), idx, np.minimum(idx + 1, n - 1)])
        pick = cand[np.argmax(r[cand], axis=0), idx]
        return self.inner.solve(x0, dx[pick], dy[pick], **kw)


def _mpc(setup: FixedWingSetup):
    c = FixedWingLandingController(setup)
    c.vertical = InterSampleVertical(c.vertical)
    return c, lambda step: float(setup.N)


FACTORIES = {"mpc": _mpc}
NOTES = {"mpc": "mpc: fixed-horizon decoupled MPC of 4.3 (control.landing_fw, N = {N}, dt = {dt} s) with the "
                "LTV vertical model and the flight-path-angle touchdown constraint"}
FW_CONTROLLERS = tuple(FACTORIES)


def make_fw_controller(name: str, ctrl_dt: float):
    """(controller, horizon_of(step) -> samples) for a controller name."""
    try:
        f = FACTORIES[name]
    except KeyError:
        raise ValueError(f"unknown fixed-wing controller {name!r}; available: {', '.join(FACTORIES)}") from None
    return f(fw_setup(ctrl_dt))


def fw_controller_note(name: str, ctrl_dt: float) -> str:
    s = fw_setup(ctrl_dt)
    return NOTES.get(name, name).format(N=s.N, dt=s.dt)
