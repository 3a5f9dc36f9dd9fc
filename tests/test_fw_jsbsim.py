"""Rascal 110 JSBSim truth plant, its autopilots, the identification of the closed
loop against thesis appendix C.1, and the UGV truth plant."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from tools.sim.fixedwing.autopilot import AirframeState, FwAutopilot, wrap_pi
from tools.sim.fixedwing.jsbsim_plant import FT, DATUM_MSL_M, RascalPlant, resolve_root
from tools.sim.fixedwing.ugv import UgvPlant
from tests.conftest import JSB_ROOT, jsbsim_root_or_skip



@pytest.fixture(scope="module")
def plant():
    return RascalPlant(root=jsbsim_root_or_skip())


# ---------- without JSBSim ----------

def test_bad_root_names_the_path(tmp_path):
    bad = tmp_path / "nowhere"
    with pytest.raises(OSError, match="nowhere"):
        RascalPlant(root=str(bad))


def test_root_from_env(tmp_path, monkeypatch):
    monkeypatch.setenv("COOPLAND_JSBSIM_ROOT", str(tmp_path / "envroot"))
    with pytest.raises(OSError, match="envroot"):
        resolve_root(None)


def test_missing_jsbsim_says_how_to_install(monkeypatch):
    if not (Path(JSB_ROOT) / "aircraft").is_dir():
        pytest.skip(f"JSBSim aircraft root not present: {JSB_ROOT}")
    monkeypatch.setitem(sys.modules, "jsbsim", None)  # makes `import jsbsim` raise ImportError
    with pytest.raises(ImportError, match="pip install jsbsim"):
        RascalPlant(root=JSB_ROOT)


def test_wrap_pi():
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_pi(-3 * math.pi / 2) == pytest.approx(math.pi / 2)
    assert wrap_pi(0.3) == pytest.approx(0.3)


def _level(**kw):
    s = dict(v=25.0, a=0.0, gamma=0.0, chi=0.0, airspeed=25.0, roll=0.0, pitch=0.02, p=0.0, q=0.0, r=0.0, beta=0.0)
    s.update(kw)
    return AirframeState(**s)


def test_autopilot_signs():
    """A left (anticlockwise, ENU +) course change needs a left bank = negative
    aileron; a climb needs nose-up = elevator below trim, and more throttle."""
    ap = FwAutopilot()
    ap.reset(0.3, 0.02, -0.1, throttle_now=0.3)
    s = ap.update(_level(), 0.0, 0.0, 0.2, 0.01)
    assert s.aileron < 0
    assert ap.last_phi_cmd < 0
    ap.reset(0.3, 0.02, -0.1, throttle_now=0.3)
    for _ in range(50):
        s = ap.update(_level(), 0.0, 0.05, 0.0, 0.01)
    assert s.elevator < -0.1 and s.throttle > 0.3
    # course error across +-pi takes the short way: from chi 3.0 to -3.0 is +0.28 rad
    ap.reset(0.3, 0.02, -0.1, throttle_now=0.3)
    ap.update(_level(chi=3.0), 0.0, 0.0, -3.0, 0.01)
    assert ap.last_phi_cmd < 0


def test_throttle_slew_limited():
    ap = FwAutopilot()
    ap.reset(0.9, 0.0, 0.0, throttle_now=0.0)
    s = ap.update(_level(), 3.0, 0.0, 0.0, 1 / 120)
    assert s.throttle == pytest.approx(ap.g.throttle_slew / 120)


def test_ugv_matches_first_order_solution():
    u = UgvPlant()
    u.reset(5.0, -3.0, 10.0, 0.0)
    for _ in range(100):
        tr = u.step(1.0, 0.0, 0.1)
    # v(t) = v0 + k (t - tau (1 - e^-t/tau)), a(t) = k (1 - e^-t/tau), tau 10 s (C.1)
    assert tr.v == pytest.approx(10 + (10 - 10 * (1 - math.exp(-1))), abs=1e-6)
    assert tr.a == pytest.approx(1 - math.exp(-1), abs=1e-6)
    x_exact = 5.0 + 10 * 10 + (10 ** 2 / 2 - 10 * (10 - 10 * (1 - math.exp(-1))))
    assert tr.x == pytest.approx(x_exact, abs=1e-3)
    assert tr.y == pytest.approx(-3.0)


def test_ugv_heading_and_no_reverse():
    u = UgvPlant()
    u.reset(0.0, 0.0, 2.0, 0.0)
    for _ in range(60):
        tr = u.step(-4.0, 1.0, 0.5)
    assert tr.v == 0.0 and tr.a >= 0.0
    assert tr.chi == pytest.approx(1.0, abs=1e-6)  # 30 s >> 0.7 s heading time constant
    with pytest.raises(ValueError, match="speed"):
        u.reset(0, 0, -1.0, 0)


# ---------- JSBSim ----------

def test_reset_is_trimmed_level_flight(plant):
    chi0 = 0.7
    tr0 = plant.reset(100.0, -50.0, 20.0, 25.0, chi0)
    assert (tr0.x, tr0.y, tr0.h) == pytest.approx((100.0, -50.0, 20.0), abs=1e-3)
    assert tr0.v == pytest.approx(25.0, abs=1e-6) and tr0.chi == pytest.approx(chi0, abs=1e-9)
    assert tr0.gamma == pytest.approx(0.0, abs=1e-9) and abs(tr0.roll) < 1e-9
    hs, vs, chis = [], [], []
    for _ in range(100):
        tr = plant.step(0.0, 0.0, chi0, 0.1)
        hs.append(tr.h), vs.append(tr.v), chis.append(tr.chi)
    assert max(abs(h - 20.0) for h in hs) < 0.3
    assert max(abs(v - 25.0) for v in vs) < 0.2
    assert max(abs(c - chi0) for c in chis) < 0.01
    # the displacement is the one of 25 m/s along the course for 10 s
    d = np.hypot(tr.x - 100.0, tr.y + 50.0)
    assert d == pytest.approx(250.0, abs=2.0)
    assert math.atan2(tr.y + 50.0, tr.x - 100.0) == pytest.approx(chi0, abs=0.01)
    assert tr.t == pytest.approx(10.0, abs=1e-9)
    assert not plant.on_ground


def test_units_against_raw_jsbsim(plant):
    """Truth fields vs JSBSim's own ft / ft/s / rad properties, and dv/dt vs the
    finite difference of v."""
    plant.set_wind((0.0, 0.0, 0.0))
    plant.reset(0.0, 0.0, 30.0, 22.0, -1.2)
    vs, ts, acc = [], [], []
    for k in range(240):
        tr = plant.step(1.0 if k < 120 else -0.5, 0.03, -1.0, 1 / 120)
        vs.append(tr.v), ts.append(tr.t), acc.append(tr.a)
    f = plant.fdm
    assert tr.h == pytest.approx(f["position/h-sl-ft"] * FT - DATUM_MSL_M, abs=1e-9)
    assert tr.airspeed == pytest.approx(f["velocities/vt-fps"] * FT, rel=1e-9)
    assert tr.vy == pytest.approx(f["velocities/v-north-fps"] * FT, abs=1e-9)
    assert tr.vh == pytest.approx(-f["velocities/v-down-fps"] * FT, abs=1e-9)
    assert tr.roll == pytest.approx(f["attitude/phi-rad"])
    assert tr.pitch == pytest.approx(-f["attitude/theta-rad"])
    assert tr.yaw == pytest.approx(wrap_pi(math.pi / 2 - f["attitude/psi-rad"]))
    # no wind: ground speed = airspeed
    assert tr.v == pytest.approx(tr.airspeed, abs=1e-6)
    fd = np.gradient(np.array(vs), np.array(ts))
    assert np.max(np.abs(fd[5:-5] - np.array(acc)[5:-5])) < 0.05


def test_wind_gives_ground_speed_not_airspeed(plant):
    """Tailwind along the course: ground speed 25 m/s is flown at 20 m/s airspeed
    and held, the aircraft keeps its ENU course."""
    plant.set_wind((5.0, 0.0, 0.0))
    try:
        tr = plant.reset(0.0, 0.0, 20.0, 25.0, 0.0)
        assert tr.airspeed == pytest.approx(20.0, abs=0.05)
        for _ in range(50):
            tr = plant.step(0.0, 0.0, 0.0, 0.1)
        assert tr.v == pytest.approx(25.0, abs=0.3)
        assert tr.airspeed == pytest.approx(20.0, abs=0.3)
        assert tr.x == pytest.approx(125.0, abs=2.0) and abs(tr.y) < 1.0
    finally:
        plant.set_wind((0.0, 0.0, 0.0))


def test_crosswind_course_is_ground_track(plant):
    """5 m/s wind from the south on an eastward course: the autopilot crabs (yaw
    into the wind) and the ground track stays east."""
    plant.set_wind((0.0, 5.0, 0.0))
    try:
        plant.reset(0.0, 0.0, 20.0, 25.0, 0.0)
        for _ in range(100):
            tr = plant.step(0.0, 0.0, 0.0, 0.1)
        assert abs(tr.y) < 2.0 and abs(tr.chi) < 0.01
        assert tr.yaw == pytest.approx(-math.atan2(5.0, 25.0), abs=0.03)  # nose right of the track (south)
        assert tr.airspeed == pytest.approx(math.hypot(25.0, 5.0), abs=0.3)
    finally:
        plant.set_wind((0.0, 0.0, 0.0))


def test_gamma_step_climbs_as_commanded(plant):
    plant.reset(0.0, 0.0, 20.0, 25.0, 0.0)
    g_cmd = 0.06
    hs = []
    for _ in range(80):
        tr = plant.step(0.0, g_cmd, 0.0, 0.1)
        hs.append(tr.h)
    assert tr.gamma == pytest.approx(g_cmd, abs=0.004)
    # climb rate over the last 3 s = v sin(gamma)
    climb = (hs[-1] - hs[-31]) / 3.0
    assert climb == pytest.approx(tr.v * math.sin(g_cmd), rel=0.08)
    assert abs(tr.v - 25.0) < 0.5  # TECS: the climb is not paid for with speed


def test_accel_command_changes_speed(plant):
    plant.reset(0.0, 0.0, 20.0, 25.0, 0.0)
    for _ in range(30):
        tr = plant.step(1.0, 0.0, 0.0, 0.1)
    # first order tau ~0.6 s: after 3 s, v ~ 25 + k (3 - tau) ~ 27.3
    assert 26.6 < tr.v < 28.0
    assert abs(tr.h - 20.0) < 0.5  # and speed is not bought with height


@pytest.mark.parametrize("chi0,dchi", [(0.0, 0.5), (3.0, 0.5), (-1.0, -0.4)])
def test_course_step_settles(plant, chi0, dchi):
    """Course step (incl. across +-pi) settles within 4 s to 0.03 rad (the C.1
    model settles to 5 % in 4.6 s) and turns the commanded way."""
    tr = plant.reset(0.0, 0.0, 20.0, 25.0, chi0)
    cmd = wrap_pi(chi0 + dchi)
    errs = []
    for k in range(80):
        tr = plant.step(0.0, 0.0, cmd, 0.1)
        errs.append(abs(wrap_pi(tr.chi - cmd)))
        if k == 5:  # after 0.6 s the bank is the one that turns towards the command
            assert -math.copysign(1.0, dchi) * tr.roll > 0.05
    assert max(errs[40:]) < 0.03
    assert abs(tr.h - 20.0) < 1.0


def test_no_nan_under_full_throttle_ramp(plant):
    """The throttle starts at 0 in reset and is slew limited; a long full-power
    demand and a long idle keep the FDM finite (truth raises on non-finite)."""
    plant.reset(0.0, 0.0, 50.0, 25.0, 0.0)
    for _ in range(50):
        tr = plant.step(3.0, 0.0, 0.0, 0.1)
    assert tr.throttle == pytest.approx(1.0) and tr.v > 28.0
    v_top = tr.v
    for _ in range(50):
        tr = plant.step(-3.0, 0.0, 0.0, 0.1)
    assert tr.throttle == 0.0 and tr.v < v_top - 3.0
    assert all(math.isfinite(v) for v in (tr.x, tr.y, tr.h, tr.v, tr.a, tr.gamma, tr.chi))


def test_bad_commands(plant):
    plant.reset(0.0, 0.0, 20.0, 25.0, 0.0)
    with pytest.raises(ValueError, match="gamma_cmd"):
        plant.step(0.0, float("nan"), 0.0, 0.1)
    with pytest.raises(ValueError, match="dt"):
        plant.step(0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="ground speed"):
        plant.reset(0.0, 0.0, 20.0, 3.0, 0.0)


def test_identified_closed_loop_near_appendix_c1(plant):
    """Closed-loop responses fitted in the C.1 model forms. Tolerances: time
    constants 15 %, gains 8 %; the course loop in C.1 form reproduces JSBSim's
    course to 0.02 rad RMS on a 0.3 rad step (k1..k4 themselves differ from C.1: see the report)."""
    from tools.sim.fixedwing.identify import THESIS_C1, identify
    r = identify(plant)
    assert r.tau_a_s == pytest.approx(THESIS_C1["tau_a_s"], rel=0.15)
    assert r.k_a == pytest.approx(THESIS_C1["k_a"], rel=0.08)
    assert r.tau_gamma_s == pytest.approx(THESIS_C1["tau_gamma_s"], rel=0.15)
    assert r.k_gamma == pytest.approx(THESIS_C1["k_gamma"], rel=0.08)
    assert r.rmse_a < 0.1 and r.rmse_gamma < 0.006
    assert r.rmse_chi < 0.02 and r.rmse_x3 < 0.03
    # the fitted course model is stable and has unit DC gain (chi -> chi_cmd)
    A = np.array([[-r.k1, r.k2], [-r.k3, r.k4]])
    assert np.all(np.linalg.eigvals(A).real < 0)


def test_plant_clock_follows_odd_dt(plant):
    plant.reset(0.0, 0.0, 20.0, 25.0, 0.0)
    for _ in range(50):
        tr = plant.step(0.0, 0.0, 0.0, 0.023)  # 2.76 FDM steps per call
    assert tr.t == pytest.approx(50 * 0.023, abs=0.5 / plant.rate_hz + 1e-9)


def test_jsbsim_ground_is_100_m_below_the_road(plant):
    """JSBSim's terrain lies DATUM_MSL_M below h = 0, so its gear touches only
    there (CG ~0.4 m above the wheels' contact), never at the car roof."""
    plant.reset(0.0, 0.0, -95.0, 25.0, 0.0)
    assert not plant.on_ground
    for _ in range(200):
        tr = plant.step(0.0, -0.1, 0.0, 0.05)
        if plant.on_ground:
            break
    assert plant.on_ground
    assert -DATUM_MSL_M < tr.h < -DATUM_MSL_M + 1.0


def test_motor_cut_holds_gamma_and_slows(plant):
    plant.reset(0.0, 0.0, 20.0, 25.0, 0.0)
    plant.set_motor_cut()
    gs = []
    for _ in range(20):
        tr = plant.step(0.0, -0.06, 0.0, 0.1)
        gs.append(tr.gamma)
    assert tr.throttle == 0.0
    assert max(abs(g + 0.06) for g in gs[12:]) < 0.01
    assert tr.v < 24.5
    plant.reset(0.0, 0.0, 20.0, 25.0, 0.0)  # reset clears the cut
    assert plant.step(0.0, 0.0, 0.0, 0.1).throttle > 0.2
