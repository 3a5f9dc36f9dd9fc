"""Fixed-wing-on-car closed loop (tools.sim.fixedwing): the identified-model truth plant,
the late-measurement relative filter, the fixed-wing supervisor's go-around / retry /
runway logic, the inter-sample safety bound, full landings and the CLI (--plant model:
no jsbsim needed)."""
import argparse
import json
import math

import numpy as np
import pytest

from control.fixedwing.controller import (FixedWingLandingController, FixedWingSetup,
                                          simulate_fixedwing_landing)
from control.fixedwing.model import FixedWingParams
from control.fixedwing.supervisor import FixedWingSupervisor, FwSupervisorConfig, FwSupervisorInput
from control.mpc.safety import SafetyZone
from control.supervision import Mode
from page_helpers import check_page
from tools.sim.engine import Start
from tools.sim.fixedwing.controllers import InterSampleVertical, make_fw_controller
from tools.sim.fixedwing.engine import CourseObserver, run_fixedwing_landing
from tools.sim.fixedwing.estimator import RelativeKF
from tools.sim.fixedwing.montecarlo import summarize_fw, touchdown_requirements
from tools.sim.fixedwing.plants import ModelPlant
from tools.sim.fixedwing.scenario import FIXEDWING_SCENARIOS

SC = FIXEDWING_SCENARIOS["fixedwing-car"]
START = Start(dx=-40.0, dy=5.0, h=20.0, speed=25.0)


def test_model_plant_first_order_responses_and_kinematics():
    p = FixedWingParams()
    plant = ModelPlant(p)
    plant.reset(0.0, 0.0, 50.0, 20.0, 0.0)
    tr = plant.step(0.0, -0.1, 0.0, 2.0)  # flight-path step: gamma = k_g g_c (1 - exp(-t/tau_g))
    assert tr.gamma == pytest.approx(-0.1 * p.k_gamma * (1 - math.exp(-2.0 / p.tau_gamma)), abs=1e-6)
    # height lost: integral of v sin(gamma), gamma(t) as above
    t = np.linspace(0, 2.0, 20001)
    g = -0.1 * (1 - np.exp(-t / p.tau_gamma))
    assert tr.h == pytest.approx(50.0 + np.trapezoid(20.0 * np.sin(g), t), abs=1e-3)
    assert tr.vh == pytest.approx(20.0 * math.sin(tr.gamma), rel=1e-9)
    plant.reset(0.0, 0.0, 50.0, 20.0, 0.0)
    tr = plant.step(1.0, 0.0, 0.0, 3.0)  # acceleration: a = k_a (1 - exp(-t/tau_a)), v = v0 + int a
    assert tr.a == pytest.approx(p.k_a * (1 - math.exp(-3.0 / p.tau_a)), abs=1e-6)
    assert tr.v == pytest.approx(20.0 + p.k_a * (3.0 - p.tau_a * (1 - math.exp(-3.0 / p.tau_a))), abs=1e-5)


def test_course_observer_tracks_the_model_state_exactly():
    p = FixedWingParams()
    plant = ModelPlant(p)
    plant.reset(0.0, 0.0, 50.0, 20.0, 0.0)
    obs = CourseObserver(p, 0.4)
    obs.update(0.0, 0.0)
    cmds = [0.1, 0.1, -0.05, 0.2, 0.0, 0.0, 0.15]
    for c in cmds:
        plant.step(0.0, 0.0, c, 0.4)
        x3 = obs.update(plant.x[6], c)
        assert x3 == pytest.approx(plant.x[7], abs=1e-9)


def test_relative_kf_late_measurements_and_order():
    kf = RelativeKF(0.0, [10.0, 0.0, 5.0], [-2.0, 0.5, -0.5], pos_sigma0=1e-3, vel_sigma0=1e-3, accel_psd=1e-6)
    truth = lambda t: np.array([10.0 - 2.0 * t, 0.5 * t, 5.0 - 0.5 * t])  # noqa: E731
    for k in range(1, 30):
        tm = 0.1 * k
        kf.update(tm, truth(tm), np.eye(3) * 1e-4, np.array([-2.0, 0.5, -0.5]), np.eye(3) * 1e-4)
        est = kf.estimate(tm + 0.075)  # queried one link delay after the epoch was taken
        assert np.allclose(est.pos, truth(tm + 0.075), atol=1e-6)
        assert est.t_meas == pytest.approx(tm)
    kf.update(1.0, truth(1.0), np.eye(3) * 1e-4)  # older than the posterior: skipped, counted
    assert kf.rejected_old == 1


def test_inter_sample_bound_covers_the_segments():
    zone = SafetyZone()
    ctrl = FixedWingLandingController(FixedWingSetup(zone=zone))
    wrapped = InterSampleVertical(ctrl.vertical)
    seen = {}
    wrapped.inner = type("Spy", (), {"cfg": ctrl.vertical.cfg,
                                     "solve": lambda self, x0, dx, dy, **kw: seen.update(dx=dx, dy=dy)})()
    dx = np.linspace(-6.0, 0.0, ctrl.setup.N + 1)  # 0.12 m per stage through the corner at ds
    dy = np.zeros_like(dx)
    wrapped.solve([5.0, 0.0], dx, dy)
    bound = zone.h_min(seen["dx"], seen["dy"])
    for k in range(dx.size - 1):  # both ends of every segment above f_b all along it
        seg = np.linspace(dx[k], dx[k + 1], 50)
        assert min(bound[k], bound[k + 1]) >= zone.h_min(seg, 0 * seg).max() - 1e-12


def _sup_input(t, dx, dy, h, **kw):
    x_h = np.array([dx, dy, 20.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0])
    return FwSupervisorInput(t, x_h, h, 0.0, t - 0.1, other_age_s=0.1, **kw)


def test_supervisor_go_around_retry_and_runway_end():
    ctrl, _ = make_fw_controller("mpc", 0.4)
    sup = FixedWingSupervisor(ctrl, FwSupervisorConfig(zone=SafetyZone(), runway_end_m=1000.0, max_retries=1))
    out = sup.step(_sup_input(0.4, -1.2, 0.0, 1.0))  # f_b(1.2) = 1.87 m: 0.87 m inside the danger zone
    assert out.mode == Mode.ABORT and "danger zone: 0.87 m deep" in sup.abort_reasons[0]
    assert out.command[1] == pytest.approx(math.radians(10.0))  # go-around climb at gamma_max
    out = sup.step(_sup_input(0.8, -1.2, 0.0, 9.6))
    assert out.mode == Mode.HOLD
    t = 0.8
    for _ in range(3):
        t += 0.4
        out = sup.step(_sup_input(t, -30.0, 0.0, 10.0))
    assert out.mode == Mode.ALIGN and sup.retries == 1 and "retry 1" in sup.events[-1].reason
    t += 0.4
    out = sup.step(_sup_input(t, -30.0, 0.0, 10.0))  # the MPC plans the re-approach
    assert out.mode == Mode.ALIGN and out.step is not None and out.step.ok
    out = sup.step(_sup_input(t + 0.4, -30.0, 0.0, 10.0, car_x=1001.0))
    assert out.mode == Mode.FAILED and "runway end" in sup.abort_reasons[-1]
    assert out.command[3] == pytest.approx(-ctrl.setup.accel_limit)  # the car brakes
    with pytest.raises(ValueError, match="not after"):
        sup.step(_sup_input(t - 1.0, -30.0, 0.0, 10.0))


def test_supervisor_stale_estimate_replays_then_aborts():
    ctrl, _ = make_fw_controller("mpc", 0.4)
    sup = FixedWingSupervisor(ctrl, FwSupervisorConfig(replay_max=2))
    out = sup.step(_sup_input(0.4, -40.0, 0.0, 20.0))
    assert out.step.ok and out.replayed == 0
    plan = sup._plan.copy()
    for k, t in enumerate((0.8, 1.2), start=1):
        old = FwSupervisorInput(t, _sup_input(t, -40, 0, 20).x_h, 20.0, 0.0, state_t=0.0)  # estimate stuck at 0 s
        o = sup.step(old)
        assert o.replayed == k and np.allclose(o.command, np.clip(plan[k], -3, 3))
    o = sup.step(FwSupervisorInput(1.6, _sup_input(1.6, -40, 0, 20).x_h, 20.0, 0.0, state_t=0.0))
    # aborted (and, already at the safe altitude, straight into HOLD)
    assert sup.aborts == 1 and o.mode in (Mode.ABORT, Mode.HOLD) and "no plan left to replay" in sup.abort_reasons[0]


@pytest.fixture(scope="module")
def landing():
    return run_fixedwing_landing(SC, "mpc", seed=7, start=START, plant="model")


def test_mpc_lands_first_attempt_within_the_requirements(landing):
    r = landing
    w_td, gamma_td, err_max = touchdown_requirements(SC)
    assert w_td == pytest.approx(20.0 * math.radians(-2.0))
    assert r.landed and r.first_attempt and not r.crashed and r.plant == "model"
    assert r.violation <= 0.0 and r.min_margin > -0.05
    assert r.touchdown_vz >= w_td and r.touchdown_gamma >= gamma_td
    assert r.touchdown_err <= err_max and r.touchdown_radius <= err_max
    # the touchdown is truth contact: the trace ends within one sample above the roof
    assert r.trace["h_rel"][-1] < 0.5 and r.touchdown_t >= r.trace["t"][-1]
    # same start without noise, delay and supervisor (control.fixedwing.controller's own loop): the
    # sensors and link cost at most a few seconds
    ctrl, _ = make_fw_controller("mpc", 0.4)
    uav = np.array([START.dx, START.dy, START.h, START.speed, 0, 0, 0, 0])
    log = simulate_fixedwing_landing(ctrl, uav, np.array([0.0, 0.0, 10.0, 0, 0]), 60.0)
    assert log.touchdown_time is not None and abs(r.touchdown_t - log.touchdown_time) < 3.0


def test_runs_are_deterministic_and_summarized(landing):
    again = run_fixedwing_landing(SC, "mpc", seed=7, start=START, plant="model")
    assert again.touchdown_t == landing.touchdown_t and again.touchdown_err == landing.touchdown_err
    s = summarize_fw(SC, [landing, again])
    assert s["runs"] == 2 and s["first_attempt_rate"] == 1.0 and s["touchdown_constraint_met"] == 2
    assert s["touchdown_err_ok"] == 2 and s["safety_violations"] == 0 and s["plant"] == ["model"]


def test_cli_fixedwing_car(tmp_path):
    from tools.cli import sim as cmd_sim
    p = argparse.ArgumentParser()
    cmd_sim.register(p.add_subparsers())
    a = p.parse_args(["sim", "--scenario", "fixedwing-car", "--controller", "pd", "--runs", "1", "--plant", "model",
                      "-o", str(tmp_path)])
    assert a.func(a) == 0
    s = json.loads((tmp_path / "summary.json").read_text())["pd"]
    for k in ("runs", "first_attempt_rate", "retries", "failures", "safety_violations", "touchdown_vz_min_mps",
              "touchdown_err_max_m", "time_to_land_s_median", "realtime_factor", "touchdown_constraint_met",
              "crashes", "runway_violations"):
        assert k in s
    assert s["runs"] == 1 and s["plant"] == ["model"]
    check_page((tmp_path / "index.html").read_text())
    bad = p.parse_args(["sim", "--scenario", "fixedwing-car", "--gnss", "raw", "-o", str(tmp_path / "x")])
    with pytest.raises(ValueError, match="gnss model"):
        bad.func(bad)
    bad = p.parse_args(["sim", "--scenario", "fixedwing-car", "--controller", "dmpc", "-o", str(tmp_path / "y")])
    with pytest.raises(ValueError, match="not available for the fixed-wing"):
        bad.func(bad)
    bad = p.parse_args(["sim", "--plant", "model", "-o", str(tmp_path / "z")])
    with pytest.raises(ValueError, match="--plant applies"):
        bad.func(bad)


def test_course_model_identified_on_the_jsbsim_rascal():
    """The constants the controllers use on --plant jsbsim are what the identification gives,
    and they fit the JSBSim autopilot's course response far better than the thesis' C.1."""
    pytest.importorskip("jsbsim")
    from tools.sim.fixedwing.identify import RASCAL_JSBSIM_COURSE, course_fit_rms, identify_rascal_course
    from tools.sim.fixedwing.jsbsim_plant import RascalPlant, resolve_root
    try:
        root = resolve_root()
    except OSError as e:
        pytest.skip(f"shared JSBSim data not present: {e}")
    k, rms, rms_c1 = identify_rascal_course(RascalPlant(root))
    # k2 and k3 trade off along a flat valley of the fit (the least-squares run lands at different points
    # of it: 3.33/2.91 and 3.18/3.05 fit to 1e-12 rad alike), so the constants are checked by
    # how well they fit, and the well-determined k1, k4 by value
    assert course_fit_rms(RascalPlant(root), RASCAL_JSBSIM_COURSE) <= rms * (1 + 1e-3)
    assert np.allclose(np.asarray(k)[[0, 3]], np.asarray(RASCAL_JSBSIM_COURSE)[[0, 3]], rtol=1e-3)
    assert rms < 0.03 and rms_c1 > 4 * rms


def test_jsbsim_plant_without_its_data_explains_the_install(tmp_path, monkeypatch):
    from tools.sim.fixedwing.plants import make_plant
    monkeypatch.setenv("COOPLAND_JSBSIM_ROOT", str(tmp_path))  # a root without the Rascal files
    with pytest.raises((OSError, ImportError), match="pip install jsbsim"):
        make_plant("jsbsim")
    plant, name = make_plant("auto")  # auto falls back to the identified model
    assert name == "model" and isinstance(plant, ModelPlant)
