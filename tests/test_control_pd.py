"""Hybrid PD baseline of thesis 3.1 (control.quadboat.pd, control.fixedwing.pd): gains, flare law (3.2),
the Fig 3.2 zone automaton with abort/retry, and the controller interfaces."""
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from control.fixedwing.controller import FixedWingSetup, FixedWingStep, simulate_fixedwing_landing
from control.fixedwing.model import fw_ugv_horizontal_continuous, fw_ugv_horizontal_reduced
from control.fixedwing.pd import GAMMA_TD, FixedWingPDController, fw_horizontal_pd, fw_pd_gains, speed_loop
from control.mpc.linear_model import c2d_zoh
from control.mpc.safety import SafetyZone
from control.pd_law import FlareLaw, HybridConfig, HybridLogic, PDMode, flare_design
from control.quadboat.controller import QuadBoatSetup, QuadBoatState
from control.quadboat.model import quadboat_horizontal_continuous, quadboat_horizontal_reduced
from control.quadboat.pd import QuadBoatPDController, deck_rate_preview, quad_horizontal_pd, quad_pd_gains
from control.quadboat.sim import simulate_landing
from control.quadboat.supervisor import Supervisor, SupervisorInput
from control.results import Status
from control.supervision import Mode


def jacobian(f, x0, eps=1e-6):
    x0 = np.asarray(x0, float)
    cols = []
    for j in range(x0.size):
        d = np.zeros_like(x0)
        d[j] = eps
        cols.append((f(x0 + d) - f(x0 - d)) / (2 * eps))
    return np.column_stack(cols)


def pairs(ev):
    """(natural frequency, damping) of the complex-conjugate eigenvalues, slowest first."""
    out = sorted((abs(z), -z.real / abs(z)) for z in ev if z.imag > 1e-9)
    return out


# ------------------------------------------------------------------ gains / linear closed loop
def test_quad_gains_are_the_pole_placement_of_table_c1():
    g = quad_pd_gains()
    w = 9.0 / 5.0  # roll loop omega (Table C.1) / separation 5
    assert g.kp == pytest.approx(w**2)
    assert g.kd == pytest.approx(math.sqrt(2) * w)
    # altitude hold: tau_w s^2 + s + k = 0 with tau_w = 0.4 s has damping 1/sqrt 2
    r = np.roots([0.4, 1.0, g.k_hold])
    assert -r[0].real / abs(r[0]) == pytest.approx(1 / math.sqrt(2), rel=1e-9)


@pytest.mark.parametrize("boat_terms", [True, False])
def test_quad_pd_stabilises_the_linear_model(boat_terms):
    s = QuadBoatSetup()
    g = quad_pd_gains(s.quad, s.boat)
    if not boat_terms:
        g = dataclasses.replace(g, k_boat_v=0.0, k_boat_chi=0.0)
    x0 = np.array([0, 0, s.v_ref, 0, 0, 0, 0, 0, s.v_ref, 0.0])
    u0 = quad_horizontal_pd(x0, 0.0, g, s)
    assert u0[2] == pytest.approx(s.v_ref) and u0[3] == 0.0 and u0[0] == 0.0
    assert u0[1] == pytest.approx(0.1 * s.v_ref / 9.81)  # drag fed forward: kd v / g
    K = jacobian(lambda x: quad_horizontal_pd(x, 0.0, g, s), x0)
    full = quadboat_horizontal_continuous(s.quad, s.boat, psi0=0.0, v0=s.v_ref)
    m = quadboat_horizontal_reduced(full)
    ev = np.linalg.eigvals(m.A + m.B @ K)
    assert np.all(ev.real < -0.1)
    md = quadboat_horizontal_reduced(c2d_zoh(full, s.dt))
    assert max(abs(np.linalg.eigvals(md.A + md.B @ K))) < 0.99  # sampled at 10 Hz too
    slow = pairs(ev)[:2]  # the x and y relative-position pairs
    assert all(z > 0.6 for _, z in slow)
    if not boat_terms:
        # the attitude lag keeps the designed damping 1/sqrt 2 and moves the designed
        # 1.8 rad/s up (measured 2.23, 2.33 rad/s), staying well below the attitude loops
        for w, z in slow:
            assert 1.8 <= w <= 1.8 * 1.35 and z == pytest.approx(0.707, abs=0.06)
        # with a boat holding course the boat modes are its own lags (3 s, 2 s)
        real = sorted(-z.real for z in ev if abs(z.imag) < 1e-9)
        assert real[:2] == pytest.approx([1 / 3.0, 1 / 2.0], rel=1e-6)


def test_speed_loop_places_the_poles():
    for tau, k, w in ((0.6, 0.98, 1 / 0.6), (10.0, 1.0, 1 / 0.6)):
        kv, ka = speed_loop(tau, k, w)
        r = np.roots([tau, 1 + k * ka, k * kv])
        assert abs(r[0]) == pytest.approx(w) and -r[0].real / abs(r[0]) == pytest.approx(1 / math.sqrt(2))


def test_fixedwing_pd_stabilises_the_linear_model():
    s = FixedWingSetup()
    g = fw_pd_gains(s)
    x0 = np.array([0, 0, s.v_ref, 0, 0, 0, s.v_ref, 0, 0.0])
    assert np.allclose(fw_horizontal_pd(x0, g, s), 0.0)
    K = jacobian(lambda x: fw_horizontal_pd(x, g, s), x0)
    full = fw_ugv_horizontal_continuous(s.fw, s.ugv, v0=s.v_ref)
    m = fw_ugv_horizontal_reduced(full)
    ev = np.linalg.eigvals(m.A + m.B @ K)
    assert np.all(ev.real < -0.05)
    md = fw_ugv_horizontal_reduced(c2d_zoh(full, s.dt))
    assert max(abs(np.linalg.eigvals(md.A + md.B @ K))) < 0.99


# ------------------------------------------------------------------ flare law (3.2)
def test_flare_law_is_continuous_and_matches_3_2():
    f = FlareLaw(T=1.5, hb=0.3, rate0=-2.0)
    assert f.h_flare == pytest.approx(-(1.5 * -2.0 + 0.3))  # -(T v0 sin gamma0 + hb)
    assert float(f.rate(f.h_flare + 1.0)) == -2.0
    assert float(f.rate(f.h_flare - 1e-9)) == pytest.approx(-2.0)
    h = np.linspace(0.0, f.h_flare - 0.1, 5)
    assert np.allclose(f.rate(h) + (h + f.hb) / f.T, 0.0)  # h' + (h + hb)/T = 0
    with pytest.raises(ValueError):
        FlareLaw(T=1.0, hb=-0.1, rate0=-2.0)


def _vertical_touchdown(f: FlareLaw, tau, h0, v0):
    """Integrate h' = v, v' = (flare(h) - v)/tau (independent of flare_design's closed form)
    to h = 0; returns the rate at touchdown."""
    def rhs(t, x):
        return [x[1], (float(f.rate(x[0])) - x[1]) / tau]

    def ground(t, x):
        return x[0]
    ground.terminal = True
    sol = solve_ivp(rhs, (0, 60), [h0, v0], events=ground, max_step=0.01, rtol=1e-9, atol=1e-9)
    assert sol.t_events[0].size == 1
    return sol.y_events[0][0][1]


def test_flare_reaches_the_touchdown_rate_through_the_velocity_lag():
    g = quad_pd_gains(td_rate=-0.3)
    f = g.flare
    assert f.T == pytest.approx(4 * 0.4)  # critically damped around tau_w = 0.4 s
    # entering the flare at h_f, sinking at the v_z limit
    assert _vertical_touchdown(f, 0.4, f.h_flare, -2.5) == pytest.approx(-0.3, abs=2e-3)
    # from the 5 m hold (level) the touchdown is softer, never harder than the target
    assert -0.3 - 1e-3 <= _vertical_touchdown(f, 0.4, 5.0, 0.0) < 0.0
    # the naive bias hb/T would command -0.3 and land harder than that
    assert f.touchdown_rate > -0.3
    with pytest.raises(ValueError):
        flare_design(0.4, -2.5, -0.3, zeta=0.5)  # underdamped flare overshoots the deck


def test_fixedwing_flare_meets_the_flight_path_touchdown_constraint():
    s = FixedWingSetup()
    f = fw_pd_gains(s).flare
    v, tau = s.v_ref, s.fw.tau_gamma

    def rhs(t, x):  # h' = v sin gamma, gamma' = (gamma_cmd - gamma)/tau, gamma_cmd from (3.2)
        gc = math.asin(max(-1.0, min(1.0, float(f.rate(x[0])) / v)))
        return [v * math.sin(x[1]), (gc - x[1]) / tau]

    def ground(t, x):
        return x[0]
    ground.terminal = True
    sol = solve_ivp(rhs, (0, 60), [f.h_flare, math.radians(-10)], events=ground, max_step=0.01)
    gamma_td = sol.y_events[0][0][1]
    assert GAMMA_TD < gamma_td < 0.0
    assert v * math.sin(gamma_td) == pytest.approx(0.6 * v * math.sin(GAMMA_TD), abs=0.02)


def test_deck_rate_preview_reads_the_prediction_tau_ahead():
    t = 0.1 * np.arange(51)
    assert deck_rate_preview(np.sin(t), 0.1, 0.4) == pytest.approx(math.sin(0.4))
    assert deck_rate_preview(np.sin(t), 0.1, 0.45) == pytest.approx((math.sin(0.4) + math.sin(0.5)) / 2)
    with pytest.raises(ValueError):
        deck_rate_preview([], 0.1, 0.4)


# ------------------------------------------------------------------ Fig 3.2 automaton
def test_abort_inside_the_danger_zone_then_climb_hold_retry_and_give_up():
    zone = SafetyZone()  # ds 2, hs 4, dl 0.5
    L = HybridLogic(zone, HybridConfig(danger_tol=0.1, safe_altitude=5.0, rearm_s=1.0, max_retries=1))
    assert L.update(0.0, -10.0, 0.0, 6.0) == PDMode.HOLD
    assert L.update(0.1, -1.0, 0.0, 6.0) == PDMode.DESCEND
    # bound at radius 1.8: 4 (1.8 - 0.5)/1.5 = 3.467 m; 0.09 m below it is within the tolerance
    assert L.update(0.2, -1.8, 0.0, 4 * 1.3 / 1.5 - 0.09) == PDMode.DESCEND
    assert L.update(0.3, -1.8, 0.0, 4 * 1.3 / 1.5 - 0.11) == PDMode.ABORT and L.aborts == 1
    assert "danger zone" in L.events[-1][2]
    assert L.update(0.4, -1.8, 0.0, 4.0) == PDMode.ABORT  # still climbing
    assert L.update(0.5, -1.8, 0.0, 4.95) == PDMode.SAFE_HOLD
    assert L.update(1.4, -1.0, 0.0, 5.0) == PDMode.SAFE_HOLD
    assert L.update(1.5, -1.0, 0.0, 5.0) == PDMode.HOLD and L.retries == 1
    assert L.update(1.6, -1.0, 0.0, 5.0) == PDMode.DESCEND
    L.update(1.7, 2.5, 0.0, 3.0)  # left the area low: plateau 4 m
    assert L.mode == PDMode.ABORT and L.aborts == 2
    L.update(1.8, 2.5, 0.0, 5.0)
    assert L.update(2.8, 2.5, 0.0, 5.0) == PDMode.FAILED


def test_touchdown_only_on_the_landing_area_else_go_around():
    zone = SafetyZone()
    L = HybridLogic(zone)
    L.update(0.0, 0.3, 0.0, 2.0)
    assert L.update(0.1, 0.3, 0.2, 0.04) == PDMode.LANDED
    L = HybridLogic(zone)
    L.update(0.0, 0.52, 0.0, 2.0)
    # bound 4 * 0.02 / 1.5 = 0.053 m: 0.013 m deep is tolerated, but 0.52 m > dl is off the pad
    assert L.update(0.1, 0.52, 0.0, 0.04) == PDMode.ABORT and "go around" in L.events[-1][2]


def test_unsupervised_pd_aborts_inside_the_zone_and_lands_on_retry():
    """Closed loop on the nonlinear quadcopter and boat: from 15 m behind the PD overshoots
    the descent area while descending (the 3.1 failure mode); each abort happens with the
    drone truly inside the danger zone, and the retry lands on the deck."""
    s = QuadBoatSetup(dt=0.1, v_ref=2.0)
    ctrl = QuadBoatPDController(s, supervised=False)
    drone0 = np.zeros(12)
    drone0[0:3] = [-15.0, 0.0, 5.0]
    drone0[3] = 2.0
    log = simulate_landing(ctrl, drone0, np.array([0.0, 0.0, 2.0, 0.0]), T=60.0)
    aborts = [e for e in ctrl.logic.events if e[1] == "abort"]
    assert ctrl.logic.aborts == len(aborts) >= 1
    zone = s.zone
    for t_ev, _, _ in aborts:
        i = int(round(t_ev / s.dt)) - 1  # the automaton's clock counts steps from dt
        assert zone.h_min(log.dx[i], log.dy[i]) - log.h_rel[i] > 0.1 - 1e-6
    assert ctrl.mode == PDMode.LANDED and log.touchdown_time is not None
    assert max(abs(v) for v in log.touchdown_offset) <= zone.dl
    assert -0.5 <= log.touchdown_rel_vz < 0.0


# ------------------------------------------------------------------ interfaces
def _state(dx=-8.0, dy=1.0, h=6.0, v=2.0, vz=0.0):
    return QuadBoatState(np.array([dx, dy, v, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0]), h, vz, 0.0)


def test_quad_pd_commands_stay_within_the_mpc_limits():
    rng = np.random.default_rng(3)
    ctrl = QuadBoatPDController(QuadBoatSetup())
    for _ in range(300):
        x = rng.normal(0, [20, 20, 5, 5, 0.2, 0.2, 1, 1, 2, 0.5])
        x[8] = abs(x[8])
        st = QuadBoatState(x, rng.uniform(1.0, 15), rng.normal(0, 2), rng.normal(0, 0.3))
        hv = 0.8 * np.sin(0.6 * np.arange(51) * 0.1 + rng.uniform(0, 6))
        step = ctrl.step(st, hv, np.gradient(hv, 0.1))
        assert step.status == Status.SOLVED
        assert ctrl.command_within_limits(step.command)


def test_quad_pd_modes_and_invalid_input():
    ctrl = QuadBoatPDController(QuadBoatSetup())
    far = ctrl.step(_state(dx=-8.0, h=8.0))
    assert far.ok and far.horizontal.extra["mode"] == "hold" and far.command.vz < 0  # down to the 5 m hold
    assert ctrl.step(_state(dx=-8.0, h=5.0)).command.vz == pytest.approx(0.0, abs=1e-12)
    near = ctrl.step(_state(dx=-0.3, dy=0.2, h=5.0))
    assert near.horizontal.extra["mode"] == "descend" and near.command.vz == pytest.approx(-2.5)
    assert ctrl.step(_state(dx=0.0, dy=0.0, h=0.04)).status == Status.MOTOR_CUTOFF
    bad = ctrl.step(_state(dx=float("nan")))
    assert bad.status == Status.INVALID_INPUT and bad.command is None and "x_h[0] (dx)" in bad.message


class Recorder:
    def __init__(self):
        self.drone, self.boat = [], []

    def send_drone(self, t, cmd):
        self.drone.append(cmd)

    def send_boat(self, t, cmd):
        self.boat.append(cmd)


def test_supervisor_drives_the_pd_and_replays_its_held_command():
    ctrl = QuadBoatPDController(QuadBoatSetup())
    sup = Supervisor(ctrl, Recorder())
    out = sup.step(SupervisorInput(0.0, _state(), 0.0))
    assert out.mode == Mode.ALIGN and out.step.status == Status.SOLVED
    held = out.step.horizontal.command
    # a stale estimate (0.2 s and older): the supervisor replays the PD's held (uncorrected)
    # attitude command, then aborts after m = 5 samples
    for k in range(1, 6):
        out = sup.step(SupervisorInput(0.1 + 0.1 * k, _state(), 0.0))
        assert out.replayed == k and (out.drone.phi, out.drone.theta) == pytest.approx(tuple(held[:2]))
    out = sup.step(SupervisorInput(0.7, _state(), 0.0))
    assert sup.aborts == 1 and "no plan left to replay" in sup.abort_reasons[0]
    assert out.mode == Mode.HOLD  # already above the 5 m safe altitude


def test_fixedwing_pd_interface_and_landing():
    s = FixedWingSetup()
    ctrl = FixedWingPDController(s)
    step = ctrl.step(np.array([-30.0, 5.0, 25.0, 0, 0, 0, 10.0, 0, 0]), 20.0, 0.0)
    assert isinstance(step, FixedWingStep) and step.ok and step.command.shape == (5,)
    a = s.accel_limit
    assert abs(step.command[0]) <= a and abs(step.command[3]) <= a
    assert math.radians(-10) <= step.command[1] <= math.radians(10)
    assert step.command[0] == -a  # 15 m/s faster than the car: brake
    assert ctrl.step(np.zeros(9), 0.04, 0.0).status == Status.MOTOR_CUTOFF
    assert ctrl.step(np.full(9, np.nan), 5.0, 0.0).status == Status.INVALID_INPUT
    # the Fig 3.2 automaton on the nonlinear models (3.7, 3.8): lands on the roof
    c = FixedWingPDController(s, supervised=False)
    log = simulate_fixedwing_landing(c, [-20.0, -10.0, 20.0, 25.0, 0, 0, 0, 0], [0, 0, 10.0, 0, 0], 120.0)
    assert c.mode == PDMode.LANDED and log.touchdown_time is not None
    assert max(abs(log.dx[-1]), abs(log.dy[-1])) <= s.zone.dl + 0.5  # the last sample is one 0.4 s step early
    assert 20.0 * math.sin(GAMMA_TD) <= log.touchdown_w < 0.0


def test_simulator_registers_pd_with_the_mpc_limits():
    from tools.sim.controllers import CONTROLLERS, controller_note, make_controller
    from tools.sim.scenarios import get_scenario
    sc = get_scenario("quad-boat")
    assert "pd" in CONTROLLERS and "3.1" in controller_note("pd")
    pd, horizon_of = make_controller("pd", sc)
    mpc, _ = make_controller("mpc", sc)
    assert isinstance(pd, QuadBoatPDController) and math.isnan(horizon_of(None))
    for f in ("attitude_limit", "boat_speed_max", "course_cmd_limit", "zone", "dt", "v_ref", "psi0"):
        assert getattr(pd.setup, f) == getattr(mpc.setup, f)
    assert (pd.vertical.cfg.u_min, pd.vertical.cfg.u_max) == (mpc.vertical.cfg.u_min, mpc.vertical.cfg.u_max)
    assert pd.vertical.cfg.zone == mpc.vertical.cfg.zone and pd.vertical.cfg.h_cut == mpc.vertical.cfg.h_cut
