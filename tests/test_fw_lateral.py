"""Lateral tracking of the fixed-wing landing on a car (issue 10): the JSBSim Rascal's course
response after the yaw-damper retune, the supervisor's flight-path floor over the zone's
plateau and its ceiling at touchdown height (worked by hand), the car velocity / autopilot
course consistency of the simulator (no steady lateral offset on the identified model), and
JSBSim landings from starts that limit-cycled or dipped below the plateau before (first
attempt, no safety violation). JSBSim parts skip without jsbsim or ../shared/jsbsim."""
import math

import numpy as np
import pytest

import tools.sim.fixedwing.engine as fw_engine
from control.fixedwing.supervisor import FixedWingSupervisor, FwSupervisorConfig, FwSupervisorInput
from tools.sim.engine import Start
from tools.sim.fixedwing.autopilot import AutopilotGains
from tools.sim.fixedwing.controllers import EVAL_ZONE, PLAN_ZONE, make_fw_controller
from tools.sim.fixedwing.engine import VIOLATION_TOL_M, run_fixedwing_landing
from tools.sim.fixedwing.montecarlo import run_seed, touchdown_requirements
from tools.sim.fixedwing.scenario import FIXEDWING_SCENARIOS
from tests.conftest import JSB_ROOT, jsbsim_root_or_skip

SC = FIXEDWING_SCENARIOS["fixedwing-car"]
DEG = math.radians(1.0)
OLD_LATERAL = dict(k_chi=1.5, k_phi=4.0, k_p=0.1, k_r=0.5, k_beta=0.5)  # the gains before the retune


def _inp(dx, dy, h, gamma, v=20.0):
    x_h = np.array([dx, dy, v, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0])
    return FwSupervisorInput(0.0, x_h, h, gamma, 0.0)


def test_flare_floor_rides_the_zone_floor():
    ctrl, _ = make_fw_controller("mpc", SC.ctrl_dt, SC.accel_limit)
    sup = FixedWingSupervisor(ctrl, FwSupervisorConfig())
    hs = PLAN_ZONE.hs  # 4.1 m: the plateau of the planning zone outside its descent area (ds 1.9 m)
    # 10 m ahead of the car, 6 m up, diving at -7.3 deg at 16.5 m/s (a VH-MPC dive onto the
    # plateau on JSBSim): 0.8 s ahead the height above the plateau is 6 - 0.8 * 2.096 - 4.1 = 0.22 m
    h_pred = 6.0 - 0.8 * 16.5 * math.sin(7.3 * DEG) - hs
    assert 0.2 < h_pred < 0.25
    got = sup._flare_floor(_inp(10.0, 0.0, 6.0, -7.3 * DEG, v=16.5))
    assert got == pytest.approx((-1.6 * h_pred - 2.0 + 0.5) * DEG, abs=1e-9)
    assert got > -2.0 * DEG  # lifts a -8 deg command
    # on the slope (radius 1.1 m: floor 4.1 * (1.1 - 0.3) / 1.6 = 2.05 m), level at 3 m
    f = hs * (1.1 - 0.3) / (1.9 - 0.3)
    assert sup._flare_floor(_inp(1.1, -0.4, 3.0, 0.0)) == pytest.approx((-1.6 * (3.0 - f) - 1.5) * DEG, abs=1e-9)
    # over the roof's landing area the floor is the one of the roof (as before)
    assert sup._flare_floor(_inp(0.1, 0.1, 3.0, 0.0)) == pytest.approx((-1.6 * 3.0 - 1.5) * DEG, abs=1e-9)
    roof_only = FixedWingSupervisor(ctrl, FwSupervisorConfig(flare_over_zone=False))
    # above the roof alone the line is 4.3 m away: -8.4 deg, below the -8 deg the dive commanded
    old = roof_only._flare_floor(_inp(10.0, 0.0, 6.0, -7.3 * DEG, v=16.5))
    assert old == pytest.approx((-1.6 * (h_pred + hs) - 1.5) * DEG, abs=1e-9) and old < -8 * DEG


def test_flare_ceiling_only_over_the_landing_area_at_touchdown_height():
    ctrl, _ = make_fw_controller("mpc", SC.ctrl_dt, SC.accel_limit)
    sup = FixedWingSupervisor(ctrl, FwSupervisorConfig())
    # 0.19 m above the roof centre sinking at 20 m/s * sin(1.8 deg) = 0.63 m/s: the roof within 0.8 s
    assert sup._flare_ceiling(_inp(0.1, 0.1, 0.19, -1.8 * DEG)) == 0.0
    # 0.6 m up at the same sink: the roof is 0.95 s away, no cap yet
    assert sup._flare_ceiling(_inp(0.1, 0.1, 0.6, -1.8 * DEG)) == math.inf
    # outside the landing area of the zone the supervisor watches (here the planning zone's,
    # dl 0.3 m) a climb may be needed: never capped
    assert sup._flare_ceiling(_inp(0.35, 0.0, 0.05, -1.8 * DEG)) == math.inf
    # the simulator watches the thesis zone (dl 0.5 m): 0.35 m off the centre is on the landing
    # area, where the planning zone's floor (0.23 m) would have the MPC climb into a balloon
    watched = FixedWingSupervisor(ctrl, FwSupervisorConfig(zone=EVAL_ZONE))
    assert watched._flare_ceiling(_inp(0.35, 0.0, 0.05, -1.8 * DEG)) == 0.0
    assert watched._flare_ceiling(_inp(0.0, -0.55, 0.05, -1.8 * DEG)) == math.inf
    assert FixedWingSupervisor(ctrl, FwSupervisorConfig(flare_ceiling=None))._flare_ceiling(
        _inp(0.1, 0.1, 0.19, -1.8 * DEG)) == math.inf
    # through step(): the MPC's own command there is a climb (it ends its plan level on the roof)
    x_h = np.array([0.05, 0.05, 20.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0])
    o = FixedWingSupervisor(ctrl, FwSupervisorConfig(zone=EVAL_ZONE)).step(
        FwSupervisorInput(0.4, x_h, 0.15, -1.8 * DEG, 0.3, other_age_s=0.1, rel_sigma_m=0.02))
    assert o.step.ok and o.step.command[1] > 0.5 * DEG
    assert o.command[1] == 0.0


def test_no_steady_lateral_offset_from_the_course_nav_error(monkeypatch):
    # identified model, start dx -40 m, dy 5 m, seed 7: with the autopilots holding the truth
    # course while the MPC reads the nav courses (0.3 deg error), the course model never settles
    # and dy stays ~ -0.28 m (the touchdown used to wait for the 0.3 m landing area of the plan;
    # since the flare ceiling covers the watched zone's 0.5 m landing area it no longer does)
    start = Start(-40.0, 5.0, 20.0, 25.0)
    dy_mean, t_td = {}, {}
    for on in (True, False):
        monkeypatch.setattr(fw_engine, "AUTOPILOT_ON_NAV", on)
        r = run_fixedwing_landing(SC, "mpc", seed=7, start=start, plant="model")
        late = r.trace["t"] > 8.0
        dy_mean[on], t_td[on] = float(np.mean(r.trace["dy"][late])), r.touchdown_t
        assert r.landed and r.first_attempt
    assert abs(dy_mean[True]) < 0.1 < 0.2 < abs(dy_mean[False])
    assert t_td[True] <= t_td[False]


def _course_step(gains, amp=0.05, v=22.0, dt=0.025, T=3.0):
    from tools.sim.fixedwing.jsbsim_plant import RascalPlant
    p = RascalPlant(root=JSB_ROOT, gains=gains)
    p.reset(0.0, 0.0, 100.0, v, 0.0)
    n = int(round(T / dt))
    y = np.array([p.step(0.0, 0.0, amp, dt).chi / amp for _ in range(n)])
    t = dt * np.arange(1, n + 1)
    return t, y


def test_jsbsim_course_step_has_no_sideslip_lag():
    jsbsim_root_or_skip()
    t, y = _course_step(AutopilotGains())
    t10 = t[np.argmax(y > 0.1)]
    assert t10 < 0.4 and y.min() > -0.01 and y.max() < 1.1
    # the gains before the retune: 0.6 s to 10 %, a wrong-way start and 33 % overshoot
    t, y = _course_step(AutopilotGains(**OLD_LATERAL))
    assert t[np.argmax(y > 0.1)] > 0.55 and y.min() < -0.02 and y.max() > 1.25


@pytest.mark.parametrize("controller,k", [("mpc", 2), ("vhmpc", 5)])
def test_jsbsim_landing_first_attempt_without_violation(controller, k, monkeypatch):
    # seed 3: mpc k 2 (dx -44, dy -5.5) went into a +-2 m lateral limit cycle and aborted in the
    # danger zone; vhmpc k 5 (dx -3.5, dy -2.4) dived onto the plateau and dipped 0.4 m below it
    jsbsim_root_or_skip()
    monkeypatch.setenv("COOPLAND_JSBSIM_ROOT", JSB_ROOT)
    w_td, gamma_td, err_max = touchdown_requirements(SC)
    r = run_fixedwing_landing(SC, controller, seed=run_seed(3, k), plant="jsbsim", record=False)
    assert r.plant == "jsbsim"
    assert r.landed and r.attempts == 1 and r.aborts == 0, r.abort_reasons
    assert r.violation <= VIOLATION_TOL_M
    assert r.touchdown_vz >= w_td and r.touchdown_err <= err_max and not r.runway_violation


def test_jsbsim_vhmpc_start_that_swung_past_the_car(monkeypatch):
    # seed 1 k 95: the horizontal plan kept N_prev - 1 alone (on-plan shortcut) while the Rascal
    # lagged it, overshot the car by 2.4 m, left the descent area at 4.4 m sinking at 2 m/s and
    # went 0.29 m into the zone (go-around); the horizontal search now always tries a neighbour
    jsbsim_root_or_skip()
    monkeypatch.setenv("COOPLAND_JSBSIM_ROOT", JSB_ROOT)
    r = run_fixedwing_landing(SC, "vhmpc", seed=run_seed(1, 95), plant="jsbsim", record=False)
    assert r.landed and r.attempts == 1 and r.aborts == 0, r.abort_reasons
    assert r.violation <= VIOLATION_TOL_M


def test_jsbsim_vhmpc_passes_the_car_no_further_than_the_mpc(monkeypatch):
    # seed 1 k 89 (13 m behind, closing at 15 m/s): the UAV cannot avoid passing the car; both
    # controllers command full braking. The VH's vertical plan descended through the braking and
    # the Rascal's energy controller turned the dive into speed (overshoot 51.5 m, then 46.9 m with
    # the b1-scaled height weight and a slack horizon, 48.4 m with the tight horizon growth). With
    # no descent planned while braking at the limit (level_while_braking) the largest dx is 42.4 m,
    # the MPC's 47.6 m.
    jsbsim_root_or_skip()
    monkeypatch.setenv("COOPLAND_JSBSIM_ROOT", JSB_ROOT)
    peak = {}
    for controller in ("mpc", "vhmpc"):
        r = run_fixedwing_landing(SC, controller, seed=run_seed(1, 89), plant="jsbsim")
        assert r.landed and r.attempts == 1 and r.violation <= VIOLATION_TOL_M, r.abort_reasons
        assert r.trace["dx"][0] < -10.0
        peak[controller] = float(np.max(r.trace["dx"]))
    assert peak["vhmpc"] < peak["mpc"] - 2.0, peak
