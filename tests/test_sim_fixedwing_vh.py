"""fixedwing-car with the variable-horizon controller and the supervisor's climb bridging:
seeded scenario landings (Fig 7.11 starts) on the identified-model plant, the plan tail the
vertical problem sees after the rendezvous, and the climb on an infeasible vertical QP."""
import math

import numpy as np
import pytest

from control.fixedwing.controller import FixedWingStep
from control.fixedwing.supervisor import FixedWingSupervisor, FwSupervisorConfig, FwSupervisorInput
from control.mpc.safety import SafetyZone
from control.results import MPCResult, Status
from control.supervision import Mode
from tools.sim.fixedwing.controllers import PLAN_ZONE, make_fw_controller
from tools.sim.fixedwing.engine import run_fixedwing_landing
from tools.sim.fixedwing.montecarlo import touchdown_requirements
from tools.sim.fixedwing.scenario import FIXEDWING_SCENARIOS
from tools.sim.montecarlo import run_seed

SC = FIXEDWING_SCENARIOS["fixedwing-car"]


# run_seed(1, 0): dx -33.7 m, dy 4.8 m; run_seed(1, 3): dx -13.2 m, dy -2.6 m (a close start:
# the car at 10 m/s must speed up past the UAV's 15 m/s minimum, so the UAV overshoots first).
# Before the fixes every horizon of the first vertical problem failed and neither landed.
@pytest.mark.parametrize("k", [0, 3])
def test_vhmpc_lands_scenario_starts_on_the_first_attempt(k):
    r = run_fixedwing_landing(SC, "vhmpc", seed=run_seed(1, k), plant="model", record=False)
    w_td, gamma_td, err_max = touchdown_requirements(SC)
    assert r.landed and r.first_attempt and r.aborts == 0, r.abort_reasons
    assert r.violation <= 0.0  # never below the thesis zone's floor (truth, between samples too)
    assert r.touchdown_vz >= w_td and r.touchdown_radius <= err_max


def test_vh_plan_tail_stays_on_the_landing_area():
    """The vertical problem's floor follows the horizontal plan past its rendezvous; a plan
    that reaches the rendezvous set with the accelerations still up (as from the scenario
    starts) must not drift back out of the landing area along the tail (with the VH's own
    token-weight gain it drifted 1.7 m out and the floor rose back to 3.8 m)."""
    ctrl, _ = make_fw_controller("vhmpc", 0.4)
    x_end = np.array([0.5, 0.31, 19.24, 2.56, 0.0, 0.0, 19.74, 0.46, 0.0])  # measured plan end
    X, U = ctrl._extend([x_end], [], 120)
    assert X.shape == (121, 9) and U.shape == (120, 4)
    tail = X[15:]
    assert np.max(PLAN_ZONE.radius(tail[:, 0], tail[:, 1])) < PLAN_ZONE.dl
    assert np.all(PLAN_ZONE.h_min(tail[:, 0], tail[:, 1]) < 0.0)  # the deck is reachable there
    assert ctrl.in_rendezvous(np.array([0.2, -0.2, 20.3, 1.0, 0.01, 0.0, 20.0, 0.0, 0.0]))
    assert not ctrl.in_rendezvous(np.array([0.3, 0.0, 20.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0]))


class _VerticalInfeasible:
    """A landing controller whose horizontal plan solves and whose vertical QP is infeasible
    on the samples listed in `bad` (by call number)."""

    def __init__(self, bad):
        self.inner, _ = make_fw_controller("mpc", 0.4)
        self.setup, self.vertical, self.bad, self.calls = self.inner.setup, self.inner.vertical, set(bad), 0

    def step(self, x_h, h, gamma):
        self.calls += 1
        st = self.inner.step(x_h, h, gamma)
        if self.calls in self.bad:
            v = MPCResult(Status.INFEASIBLE, None, None, None, 0.0, message="safety constraint cannot be met")
            return FixedWingStep(Status.INFEASIBLE, None, st.horizontal, v, 0.0)
        return st


def _inp(t, dx=-30.0, h=15.0):
    x_h = np.array([dx, 0.0, 20.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0])
    return FwSupervisorInput(t, x_h, h, 0.0, t - 0.1, other_age_s=0.1)


def test_supervisor_climbs_on_an_infeasible_vertical_qp_then_aborts():
    ctrl = _VerticalInfeasible(bad={2, 3, 5, 6, 7, 8})
    sup = FixedWingSupervisor(ctrl, FwSupervisorConfig(zone=SafetyZone(), climb_max=3))
    outs = [sup.step(_inp(0.4 * (i + 1))) for i in range(7)]
    # calls 2, 3: climbing at gamma_max on the horizontal plan, still approaching
    for o in outs[1:3]:
        assert o.mode == Mode.ALIGN and o.command[1] == pytest.approx(math.radians(10.0))
        assert o.command[0] == pytest.approx(np.clip(o.step.horizontal.command[0], -3, 3))
    assert outs[3].mode == Mode.ALIGN and outs[3].step.ok  # call 4 solved: the count restarts
    # calls 5, 6, 7 bridged (3 = climb_max), call 8 aborts
    assert [o.mode for o in outs[4:7]] == [Mode.ALIGN] * 3 and sup.aborts == 0 and sup.climbs == 5
    o = sup.step(_inp(3.2))
    assert o.mode in (Mode.ABORT, Mode.HOLD) and sup.aborts == 1
    assert "QP infeasible for 4 samples" in sup.abort_reasons[0]
    assert sum(e.kind == "climb" for e in sup.events) == 5
    with pytest.raises(ValueError, match="climb_max"):
        FwSupervisorConfig(climb_max=-1)



def test_mpc_climbs_through_an_infeasible_vertical_qp_instead_of_going_around():
    # run_seed(1, 44): dx -19.3 m, dy -6.4 m. The car's slow speed-up makes the UAV pass it and
    # come back low over the zone's slope, where one vertical QP is infeasible; without the
    # climb bridging (climb_max 0) the supervisor goes around (2 attempts); with it one climb
    # sample restores it. Without the flare floor: with it the plan never gets that low and no
    # QP is infeasible
    from tools.sim.fixedwing.controllers import EVAL_ZONE
    runs = {}
    for climb_max in (FwSupervisorConfig.climb_max, 0):
        cfg = FwSupervisorConfig(runway_end_m=SC.runway_length_m - SC.stop_margin_m, zone=EVAL_ZONE,
                                 flare_margin=None, climb_max=climb_max)
        runs[climb_max] = run_fixedwing_landing(SC, "mpc", seed=run_seed(1, 44), plant="model", supervisor=cfg,
                                                record=False)
    r = runs[FwSupervisorConfig.climb_max]
    w_td, _, err_max = touchdown_requirements(SC)
    assert r.landed and r.first_attempt and r.aborts == 0, r.abort_reasons
    assert r.climbs >= 1 and r.violation <= 0.0
    assert r.touchdown_vz >= w_td and r.touchdown_radius <= err_max
    assert runs[0].attempts == 2 and "QP infeasible" in runs[0].abort_reasons[0]


def _desc_inp(t, sigma, h=3.0):
    x_h = np.array([-0.3, 0.2, 20.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0])
    return FwSupervisorInput(t, x_h, h, 0.0, t - 0.1, other_age_s=0.1, rel_sigma_m=sigma)


def test_supervisor_pauses_the_descent_on_a_poor_estimate_then_resumes_or_aborts():
    ctrl, _ = make_fw_controller("mpc", 0.4)
    # flare floor off: the checks below compare with the MPC's own command at h 3 m
    cfg = FwSupervisorConfig(zone=SafetyZone(), gnss_grace_s=0.8, pause_max_s=2.0, flare_margin=None)
    sup = FixedWingSupervisor(ctrl, cfg)
    assert sup.step(_desc_inp(0.4, 0.02)).mode == Mode.DESCEND
    # sigma 0.2 > 0.15 from 0.8 s on; the grace (0.8 s) is over after 1.6 s
    outs = [sup.step(_desc_inp(0.4 * k, 0.2)) for k in range(2, 7)]
    assert [o.mode for o in outs] == [Mode.DESCEND] * 5 and sup.aborts == 0 and sup.pauses == 1
    for o in outs[:3]:  # within the grace: the MPC's own command
        assert o.command[1] == pytest.approx(np.clip(o.step.command[1], -0.2, 0.2))
    # past the grace: the height is held 1 m above the zone at the radius widened by 3 sigma
    h_hold = float(SafetyZone().h_min(0.3 + 0.6, 0.0)) + 1.0  # 1.8 m
    for o in outs[3:]:
        assert o.command[1] == pytest.approx(0.05 * (h_hold - 3.0))
        assert o.step.ok and o.command[1] != pytest.approx(np.clip(o.step.command[1], -0.2, 0.2))
    o = sup.step(_desc_inp(2.8, 0.02))  # fix back: the MPC's own command again
    assert o.mode == Mode.DESCEND and o.command[1] == pytest.approx(np.clip(o.step.command[1], -0.2, 0.2))
    assert [e.reason for e in sup.events if e.kind == "pause"][-1] == "descent resumed"
    # too poor (> pause_sigma_max_m 0.5 m) after the grace: go around
    t = 2.8
    for _ in range(4):
        t += 0.4
        o = sup.step(_desc_inp(t, 0.6))
    assert o.mode in (Mode.ABORT, Mode.HOLD) and "sigma 0.600 m > 0.15 m" in sup.abort_reasons[0]
