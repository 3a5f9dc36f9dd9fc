"""Every landing controller refuses a non-finite or implausible input (control.inputs) with
ok False, no command and a message naming the field, before it touches anything: the next
good sample gives exactly what a twin controller that never saw the bad one gives. Property
tests (hypothesis) over each field of each controller's step."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from control import inputs
from control.fixedwing.controller import FixedWingLandingController, FixedWingSetup
from control.fixedwing.pd import FixedWingPDController
from control.fixedwing.vhmpc import FixedWingVHConfig, FixedWingVHController
from control.qp.osqp_solver import SolverSettings
from control.quadboat.controller import QuadBoatLandingController, QuadBoatSetup, QuadBoatState
from control.quadboat.dmpc import BoatHorizontalMPC, DroneHorizontalMPC, PlanStore, constant_velocity_plan
from control.quadboat.pd import QuadBoatPDController
from control.quadboat.supervisor import SupervisorInput
from control.quadboat.vhmpc import quadboat_vh
from control.results import Status
from control.vhmpc.outer import INVALID_INPUT, VHConfig

# no wall-clock limits: the twin comparison must not depend on the machine's load
SETTINGS = SolverSettings(time_limit=0.0, first_time_limit=0.0)
N = 20
QUAD = QuadBoatSetup(N=N, settings=SETTINGS)
FW = FixedWingSetup(N=N, settings=SETTINGS)
NO_CLOCK = VHConfig(N_max=100, t_max=1e9, t_first=1e9, max_trials=8)
PROP = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                       HealthCheck.too_slow])

X_QUAD = np.array([-10.0, 2.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0])
HEAVE = 0.3 * np.sin(0.2 * np.arange(N + 1))
HEAVE_RATE = 0.06 * np.cos(0.2 * np.arange(N + 1))
X_FW = np.array([-80.0, 3.0, 20.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0])  # 80 m behind, 10 m up
H_FW = 10.0

# (label, limit) of every scalar field a quadcopter controller is handed, in the order of
# quad_fields(); heave / heave_rate entries at stages 0 and N
QUAD_FIELDS = ([(f"x_h[{i}] ({lim.name})", lim) for i, lim in enumerate(inputs.QUAD_X_H)]
               + [("h", inputs.QUAD_H), ("vz", inputs.QUAD_VZ), ("psi", inputs.QUAD_PSI)]
               + [(f"heave[{k}]", inputs.HEAVE) for k in (0, N)]
               + [(f"heave_rate[{k}]", inputs.HEAVE_RATE) for k in (0, N)])
FW_FIELDS = ([(f"x_h[{i}] ({lim.name})", lim) for i, lim in enumerate(inputs.FW_X_H)]
             + [("h", inputs.FW_H), ("gamma", inputs.FW_GAMMA)])


def bad_value(lim):
    """NaN, infinities, huge values and values just outside the field's limit."""
    return st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300]),
                     st.floats(min_value=lim.hi, max_value=max(10 * abs(lim.hi), 1.0), exclude_min=True),
                     st.floats(min_value=min(-10 * abs(lim.lo), -1.0), max_value=lim.lo, exclude_max=True))


def quad_inputs(x=X_QUAD, h=8.0, heave=HEAVE, heave_rate=HEAVE_RATE, field=None, value=None):
    """(state, heave, heave_rate) with the field number ``field`` of QUAD_FIELDS set to value."""
    x, heave, heave_rate = np.array(x, float), np.array(heave, float), np.array(heave_rate, float)
    sc = {"h": h, "vz": 0.0, "psi": 0.0}
    if field is not None:
        label = QUAD_FIELDS[field][0]
        if field < 10:
            x[field] = value
        elif label in sc:
            sc[label] = value
        else:
            arr = heave if label.startswith("heave[") else heave_rate
            arr[int(label[label.index("[") + 1:label.index("]")])] = value
    return QuadBoatState(x, sc["h"], sc["vz"], sc["psi"]), heave, heave_rate


class Distributed:
    """tools.sim's distributed controller as the engine drives it (before_step, then step)."""

    def __init__(self):
        from tools.sim.dmpc_controller import DistributedLandingController
        self.ctrl = DistributedLandingController(QUAD)
        self.t = 0.0

    def step(self, state, heave=None, heave_rate=None):
        self.t += QUAD.dt
        ekf = SimpleNamespace(drone=SimpleNamespace(pos=np.zeros(3)))
        self.ctrl.before_step(self.t, SupervisorInput(self.t, state, self.t), ekf)
        return self.ctrl.step(state, heave, heave_rate)


def _vh_quad():
    from tools.sim.vh_controller import VHLandingController
    return VHLandingController(QUAD, NO_CLOCK)


QUAD_MAKERS = {
    "mpc": lambda: QuadBoatLandingController(QUAD),
    "pd": lambda: QuadBoatPDController(QUAD),
    "pd_unsupervised": lambda: QuadBoatPDController(QUAD, supervised=False),
    "vhmpc": _vh_quad,
    "distributed": Distributed,
}
_FW_VH_CFG = FixedWingVHConfig(horizontal=VHConfig(N_max=100, c=50.0, t_max=1e9, t_first=1e9, max_trials=8),
                               vertical=VHConfig(N_max=120, c=10.0, t_max=1e9, t_first=1e9, max_trials=8))
FW_MAKERS = {
    "mpc": lambda: FixedWingLandingController(FW),
    "pd": lambda: FixedWingPDController(FW),
    "pd_unsupervised": lambda: FixedWingPDController(FW, supervised=False),
    "vhmpc": lambda: FixedWingVHController(FW, _FW_VH_CFG),
}


def _same(a, b):
    assert a.status == b.status, (a.message, b.message)
    ca, cb = a.command, b.command
    if hasattr(ca, "phi"):
        ca, cb = [getattr(ca, f) for f in inputs.LANDING_COMMAND_FIELDS], \
            [getattr(cb, f) for f in inputs.LANDING_COMMAND_FIELDS]
    np.testing.assert_allclose(np.asarray(ca, float), np.asarray(cb, float), rtol=0, atol=1e-9)


def twins(make, *good):
    """A controller to feed bad samples and its twin fed only the good ones (both warmed up)."""
    a, b = make(), make()
    for c in (a, b):
        assert c.step(*good).ok
    return a, b


def draw_bad(data, fields):
    """(field number, its label, a bad value for it)."""
    field = data.draw(st.integers(0, len(fields) - 1), label="field")
    label, lim = fields[field]
    return field, label, data.draw(bad_value(lim), label="value")


@pytest.fixture(scope="module", params=sorted(QUAD_MAKERS))
def quad_pair(request):
    return (request.param, *twins(QUAD_MAKERS[request.param], *quad_inputs()))


@PROP
@given(data=st.data())
def test_quad_controllers_refuse_each_bad_field_and_stay_usable(quad_pair, data):
    name, a, b = quad_pair
    field, label, value = draw_bad(data, QUAD_FIELDS)
    bad = a.step(*quad_inputs(field=field, value=value))
    assert bad.status == Status.INVALID_INPUT and not bad.ok and bad.command is None
    assert label in bad.message, bad.message
    # the next good sample as if the bad one had never arrived
    dx = data.draw(st.floats(-12.0, -6.0), label="dx")
    good = quad_inputs(x=np.r_[dx, X_QUAD[1:]])
    ra, rb = a.step(*good), b.step(*good)
    assert ra.ok, (name, ra.status, ra.message)
    _same(ra, rb)


@pytest.mark.parametrize("name", sorted(QUAD_MAKERS))
def test_quad_issue_cases_never_cut_the_motors(name):
    """Issue 19 items 1-3: h NaN / -inf and a NaN deck height refused (not a motor cut), psi NaN /
    inf refused (not a NaN yaw rate), a NaN x_h leaves the controller usable."""
    c = QUAD_MAKERS[name]()
    low = dict(x=np.r_[0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0], h=0.5)
    for field, value in ((10, math.nan), (10, -math.inf), (13, math.nan), (12, math.nan), (12, math.inf),
                         (0, math.nan)):
        r = c.step(*quad_inputs(**low, field=field, value=value))
        assert r.status == Status.INVALID_INPUT and r.command is None, (field, value, r.status)
    assert c.step(*quad_inputs()).ok
    cut = c.step(*quad_inputs(x=low["x"], h=HEAVE[0] + 0.04))  # real evidence still cuts
    assert cut.status == Status.MOTOR_CUTOFF and cut.command.motors_off


def test_quad_shape_and_type_errors_are_refusals():
    c = QuadBoatLandingController(QUAD)
    st_, hv, hr = quad_inputs()
    for args, word in (((QuadBoatState(X_QUAD[:9], 8.0, 0.0, 0.0), hv, hr), "x_h must be 10 numbers"),
                       ((st_, hv[:-1], hr), "heave must be 21 numbers"),
                       ((st_, hv, "fast"), "heave_rate must be"),
                       ((SimpleNamespace(x_h=X_QUAD), hv, hr), "QuadBoatState")):
        r = c.step(*args)
        assert r.status == Status.INVALID_INPUT and word in r.message, r.message
    assert c.step(st_, hv, hr).ok


@pytest.fixture(scope="module", params=sorted(FW_MAKERS))
def fw_pair(request):
    return (request.param, *twins(FW_MAKERS[request.param], X_FW, H_FW, 0.0))


@PROP
@given(data=st.data())
def test_fixedwing_controllers_refuse_each_bad_field_and_stay_usable(fw_pair, data):
    name, a, b = fw_pair
    field, label, value = draw_bad(data, FW_FIELDS)
    x, h, gamma = X_FW.copy(), H_FW, 0.0
    if field < 9:
        x[field] = value
    elif label == "h":
        h = value
    else:
        gamma = value
    bad = a.step(x, h, gamma)
    assert bad.status == Status.INVALID_INPUT and bad.command is None and label in bad.message, bad.message
    dx = data.draw(st.floats(-82.0, -78.0), label="dx")
    ra, rb = a.step(np.r_[dx, X_FW[1:]], H_FW, 0.0), b.step(np.r_[dx, X_FW[1:]], H_FW, 0.0)
    assert ra.ok, (name, ra.status)
    _same(ra, rb)


@pytest.mark.parametrize("name", sorted(FW_MAKERS))
def test_fixedwing_nan_height_never_cuts_the_motor(name):
    c = FW_MAKERS[name]()
    on_roof = np.r_[0.0, 0.0, 20.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0]
    for h, gamma in ((math.nan, -0.01), (-math.inf, -0.01), (0.02, math.nan)):
        assert c.step(on_roof, h, gamma).status == Status.INVALID_INPUT
    assert c.step(on_roof, 0.02, -0.01).status == Status.MOTOR_CUTOFF


@PROP
@given(i=st.integers(0, 9), value=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_vhmpc_step_refuses_a_non_finite_state(i, value):
    prob = _VH_PROB
    x = np.r_[-10.0, 2.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0]
    before = (prob.mpc.N_prev, prob.mpc._resume)
    x_bad = x.copy()
    x_bad[i] = value
    r = prob.mpc.step(x_bad, N_guess=40)
    assert r.status == INVALID_INPUT and not r.ok and r.u0 is None and f"x0[{i}]" in r.message
    assert (prob.mpc.N_prev, prob.mpc._resume) == before


_VH_PROB = quadboat_vh(QUAD, NO_CLOCK)


@pytest.mark.parametrize("half", ["drone", "boat"])
def test_distributed_halves_refuse_non_finite_inputs(half):
    mpc = DroneHorizontalMPC(QUAD) if half == "drone" else BoatHorizontalMPC(QUAD)
    nx = mpc.A.shape[0]
    other = np.zeros((N + 1, 2))
    x0 = np.zeros(nx)
    x0[2] = 2.0
    assert mpc.solve(x0, other).ok
    for x, o, word in ((np.r_[math.nan, x0[1:]], other, "x0[0]"), (x0, np.where(other == 0, math.inf, 0), "other_pos")):
        r = mpc.solve(x, o)
        assert r.status == Status.INVALID_INPUT and r.command is None and word in r.message


def test_plan_store_refuses_a_corrupted_plan():
    p = constant_velocity_plan("boat", 1.0, 0.1, N, [0.0, 0.0], [2.0, 0.0], [2.0, 0.0])
    store = PlanStore()
    p.pos[3, 0] = math.nan  # the frozen plan's arrays were changed after construction
    assert not store.put(p) and store.plan is None and store.refused == 1 and "pos" in store.last_refusal
    q = constant_velocity_plan("boat", 2.0, 0.1, N, [0.0, 0.0], [2.0, 0.0], [2.0, 0.0])
    object.__setattr__(q, "t0", math.nan)
    assert not store.put(q) and store.refused == 2 and "t0" in store.last_refusal


def test_boat_node_refuses_a_bad_navigation_state():
    from tools.sim.dmpc_controller import BoatNode
    node = BoatNode(QUAD)
    node.receive(0.0, constant_velocity_plan("drone", 0.0, 0.1, N, [-5.0, 0.0], [2.0, 0.0], [0.0, 0.0]))
    assert node.step(0.0, [0.0, 0.0, 2.0, 0.0])[0] is not None
    u, _ = node.step(0.1, [0.0, 0.0, math.nan, 0.0])
    assert u is None and node.counts["refused_input"] == 1 and node._hist_t == [0.0]
    u, _ = node.step(0.2, [0.2, 0.0, 2.0, 0.0])
    assert u is not None and np.all(np.isfinite(u))


def test_check_values_messages():
    assert inputs.check_values("h", 3.0, inputs.QUAD_H) == ""
    assert inputs.check_values("h", math.nan, inputs.QUAD_H) == "h = nan is not finite"
    assert "outside [-20, 10000] m" in inputs.check_values("h", -21.0, inputs.QUAD_H)
    assert inputs.check_values("h", [1.0, 2.0], inputs.QUAD_H).startswith("h must be a number")
    assert "x_h[4] (chi_uav) = 7" in inputs.check_values("x_h", [0, 0, 20, 0, 7, 0, 20, 0, 0], inputs.FW_X_H)
    assert inputs.check_command(np.array([0, 1, math.nan, 0, 0]), inputs.FW_COMMAND_FIELDS) == \
        "command.chi_uav = nan is not finite"
