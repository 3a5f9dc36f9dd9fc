"""The fixed-wing supervisor's flare floor on the flight-path command (control.fixedwing.supervisor):
its value against the touchdown line of thesis 4.2.4 worked by hand, and, on the JSBSim
Rascal 110, touchdowns that meet gamma >= gamma_td where the unfloored MPC plans hit the
roof at -3..-7 deg (skips without jsbsim or ../shared/jsbsim)."""
import math

import numpy as np
import pytest

from control.fixedwing.supervisor import FixedWingSupervisor, FwSupervisorConfig, FwSupervisorInput
from tools.sim.fixedwing.controllers import EVAL_ZONE, make_fw_controller
from tools.sim.fixedwing.engine import run_fixedwing_landing
from tools.sim.fixedwing.montecarlo import run_seed, touchdown_requirements
from tools.sim.fixedwing.scenario import FIXEDWING_SCENARIOS
from tests.conftest import JSB_ROOT, jsbsim_root_or_skip

SC = FIXEDWING_SCENARIOS["fixedwing-car"]
DEG = math.radians(1.0)


def _inp(h, gamma, v=20.0):
    x_h = np.array([0.0, 0.0, v, 0.0, 0.0, 0.0, 10.0, 0.0, 0.0])
    return FwSupervisorInput(0.0, x_h, h, gamma, 0.0)


def test_flare_floor_is_the_touchdown_line_ahead():
    ctrl, _ = make_fw_controller("mpc", SC.ctrl_dt, SC.accel_limit)
    sup = FixedWingSupervisor(ctrl, FwSupervisorConfig())
    # 4.2.4 with gamma_min -10 deg, gamma_td -2 deg, h_f 5 m: slope -1.6 deg/m
    # h 3 m, gamma -3 deg, 20 m/s: sink 1.0467 m/s, 0.8 s ahead h = 2.1627 m
    h_pred = 3.0 - 0.8 * 20.0 * math.sin(3 * DEG)
    assert sup._flare_floor(_inp(3.0, -3 * DEG)) == pytest.approx((-1.6 * h_pred - 2.0 + 0.5) * DEG, abs=1e-9)
    # below the sink of one look-ahead the floor is the touchdown angle + margin
    assert sup._flare_floor(_inp(0.5, -4 * DEG)) == pytest.approx(-1.5 * DEG, abs=1e-12)
    # climbing: the height ahead is not raised (no credit for a climb)
    assert sup._flare_floor(_inp(2.0, 3 * DEG)) == pytest.approx((-1.6 * 2.0 - 1.5) * DEG, abs=1e-12)
    # far above the roof it lies below the command limit (-10 deg): inactive
    assert sup._flare_floor(_inp(10.0, -5 * DEG)) < -10 * DEG
    off = FixedWingSupervisor(ctrl, FwSupervisorConfig(flare_margin=None))
    assert off._flare_floor(_inp(0.5, -4 * DEG)) == -math.inf
    with pytest.raises(ValueError, match="flare_lookahead_s"):
        FwSupervisorConfig(flare_lookahead_s=-0.1)


def _jsbsim_or_skip(monkeypatch):
    jsbsim_root_or_skip()
    monkeypatch.setenv("COOPLAND_JSBSIM_ROOT", JSB_ROOT)


@pytest.mark.parametrize("controller,k", [("mpc", 0), ("mpc", 5), ("vhmpc", 1)])
def test_jsbsim_touchdown_meets_the_flight_path_constraint(controller, k, monkeypatch):
    _jsbsim_or_skip(monkeypatch)
    w_td, gamma_td, err_max = touchdown_requirements(SC)
    runs = {}
    # "none": the supervisor before the flare floor (no floor, no touchdown-height ceiling)
    for name, margin, ceiling in (("floor", FwSupervisorConfig.flare_margin, FwSupervisorConfig.flare_ceiling),
                                  ("none", None, None)):
        cfg = FwSupervisorConfig(runway_end_m=SC.runway_length_m - SC.stop_margin_m, zone=EVAL_ZONE,
                                 flare_margin=margin, flare_ceiling=ceiling)
        runs[name] = run_fixedwing_landing(SC, controller, seed=run_seed(1, k), plant="jsbsim", supervisor=cfg,
                                           record=False)
    r = runs["floor"]
    assert r.plant == "jsbsim"
    assert r.landed and r.attempts == 1 and r.touchdown_err <= err_max
    assert r.touchdown_gamma >= gamma_td and r.touchdown_vz >= w_td
    # the same start without the floor: the plan rides the line through the first-order model
    # and the slower JSBSim flight-path response carries the aircraft onto the roof steeply
    old = runs["none"]
    assert old.touchdown_gamma is not None and old.touchdown_gamma < gamma_td - 1 * DEG


def test_supervisor_step_raises_a_command_below_the_floor():
    # 3 m above the roof, level, 0.3 m off centre: the fixed-horizon MPC dives at its -10 deg limit
    # (the first-order model pulls out in time); the floor at 3 m (no sink yet) is -6.3 deg
    ctrl, _ = make_fw_controller("mpc", SC.ctrl_dt, SC.accel_limit)
    x_h = np.array([-0.3, 0.2, 20.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0])
    inp = FwSupervisorInput(0.4, x_h, 3.0, 0.0, 0.3, other_age_s=0.1, rel_sigma_m=0.02)
    o = FixedWingSupervisor(ctrl, FwSupervisorConfig(zone=EVAL_ZONE)).step(inp)
    assert o.step.ok and o.step.command[1] < -6.3 * DEG
    assert o.command[1] == pytest.approx((-1.6 * 3.0 - 1.5) * DEG, abs=1e-9)
