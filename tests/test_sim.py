"""Closed-loop landing simulator (tools.sim): physics and sensor facts, the error-model
GNSS statistics, the link, full landings, comm loss and the CLI output."""
import json
import math

import numpy as np
import pytest

from control.quadboat.supervisor import SupervisorConfig
from estimation.quaternion import quat_multiply, quat_exp, quat_to_rot
from page_helpers import check_page
from tools.sim import Start, get_scenario, run_landing
from tools.sim.controllers import EVAL_ZONE
from tools.sim.gnss_model import FIX, FLOAT, ErrorModelGnss
from tools.sim.link import Link
from tools.sim.plant import Plant, Waves, Wind
from tools.sim.scenarios import BURST_GAP_S
from tools.sim.scenarios import GnssErrorModel

NEAR = Start(dx=-7.0, dy=2.0, h=6.0, speed=2.0)


def test_drone_imu_integrates_back_to_the_truth():
    """Strapdown integration of the noise-free IMU (EKF's conventions) follows the plant."""
    waves = Waves(np.array([0.0]), np.array([1.0]), np.array([0.0]))
    d0 = np.zeros(12)
    d0[2], d0[3] = 10.0, 1.0
    p = Plant(d0, np.array([0.0, 0.0, 2.0, 0.0]), waves, Wind(np.zeros(2), []))
    p.u_drone = np.array([0.1, 0.15, 0.3, 0.5])  # roll, pitch, yaw rate and climb at once
    rng = np.random.default_rng(0)
    dt = 0.002
    imu = p.drone_imu(0.0, rng, 0.0, 0.0, np.zeros(3))
    # at rest-like level hover the accelerometer reads +g up
    assert imu.accel[2] == pytest.approx(9.80665 + (0.5 - 0.0) / 0.4, rel=1e-9)
    q, v, pos = p.drone_quat(), p.drone[3:6].copy(), p.drone[0:3].copy()
    for k in range(1000):
        imu = p.drone_imu(k * dt, rng, 0.0, 0.0, np.zeros(3))
        a = quat_to_rot(q) @ imu.accel + np.array([0, 0, -9.80665])
        pos, v = pos + v * dt + 0.5 * a * dt * dt, v + a * dt
        q = quat_multiply(q, quat_exp(imu.gyro * dt))
        p.advance(dt)
    assert np.linalg.norm(v - p.drone[3:6]) < 0.02
    assert np.linalg.norm(pos - p.drone[0:3]) < 0.02
    assert np.abs(q - p.drone_quat()).max() < 5e-3 or np.abs(q + p.drone_quat()).max() < 5e-3


def test_compiled_plant_is_the_reference_model():
    """plant_kernels integrates control.quadboat.model's equations: same RK4 result as
    rk4_step(quad_nonlinear / boat_nonlinear) and the same ideal IMU, also across a gust edge."""
    from control.mpc.linear_model import rk4_step
    from control.quadboat.model import BoatParams, QuadParams, boat_nonlinear, quad_nonlinear
    from tools.sim import plant_kernels as K
    from tools.sim.plant import body_rates, rot_zyx
    rng = np.random.default_rng(1)
    wind = Wind(np.array([0.1, -0.2]), [(0.005, 0.013, np.array([3.0, 1.0]))])
    qp, bp = K.quad_params(QuadParams()), K.boat_params(BoatParams())
    for _ in range(10):
        x, u, t = rng.normal(size=12) * 0.3, rng.normal(size=4) * 0.2, rng.uniform(0.0, 0.015)
        ref = rk4_step(lambda x, u, t: quad_nonlinear(x, u, t, QuadParams(), wind), x, u, 0.02, substeps=2, t=t)
        assert np.abs(K.drone_rk4(x, u, t, 0.02, 2, qp, *wind.arrays()) - ref).max() < 1e-12
        b, ub = rng.normal(size=4), rng.normal(size=2)
        refb = rk4_step(lambda x, u, t: boat_nonlinear(x, u, t, BoatParams()), b, ub, 0.02, substeps=1)
        assert np.abs(K.boat_rk4(b, ub, 0.02, bp) - refb).max() < 1e-12
        d = quad_nonlinear(x, u, t, QuadParams(), wind)
        f, w = K.drone_imu_ideal(x, u, t, qp, *wind.arrays(), -9.80665)
        assert np.abs(f - rot_zyx(*x[6:9]).T @ (d[3:6] - np.array([0, 0, -9.80665]))).max() < 1e-12
        assert np.abs(w - body_rates(x[6], x[7], x[9], x[10], x[11])).max() < 1e-12


def test_waves_derivatives_are_consistent():
    w = Waves(np.array([0.8, 0.1]), 2 * np.pi / np.array([10.0, 4.0]), np.array([0.3, 1.0]))
    t = np.linspace(0, 20, 101)
    h = 1e-4
    assert np.allclose((w.z(t + h) - w.z(t - h)) / (2 * h), w.zdot(t), atol=1e-6)
    assert np.allclose((w.zdot(t + h) - w.zdot(t - h)) / (2 * h), w.zddot(t), atol=1e-6)
    assert w.z(t).max() <= 0.9 + 1e-12


def test_error_model_noise_and_fix_availability():
    m = GnssErrorModel(mtbf_fix_s=20.0, time_to_fix_s=5.0, start_fixed=True)
    g = ErrorModelGnss(m, np.random.default_rng(3))
    n = 15000
    fix_err, states = [], []
    p = np.zeros(3)
    for k in range(n):
        e = g.epoch(0.1 * k, p + 1.0, np.zeros(3), p, np.zeros(3))
        states.append(e.quality)
        if e.quality == FIX:
            fix_err.append(e.baseline.baseline - 1.0)
            assert e.sigma_h == m.sigma_fix_h
        else:
            assert e.sigma_h > 0.3
    fix_err = np.array(fix_err)
    assert np.std(fix_err[:, 0]) == pytest.approx(m.sigma_fix_h, rel=0.05)
    assert np.std(fix_err[:, 2]) == pytest.approx(m.sigma_fix_v, rel=0.05)
    # two-state Markov chain: float fraction = ttf / (mtbf + ttf) = 0.2
    assert states.count(FLOAT) / n == pytest.approx(0.2, abs=0.05)


def test_link_delay_loss_and_outage():
    link = Link(0.075, 0.1, np.random.default_rng(1), outages=[(50.0, 60.0)])
    got = []
    for k in range(1000):
        t = 0.1 * k
        link.send(t, t)
        got += [(t, m) for m in link.receive(t)]
    delays = np.array([t - m for t, m in got])
    assert np.all(delays >= 0.075 - 1e-9) and np.all(delays < 0.175)
    assert link.stats["lost_outage"] == 100
    assert link.stats["lost_random"] / 900 == pytest.approx(0.1, abs=0.03)
    assert not any(50.0 <= m < 60.0 for _, m in got)


def _check_landing(r):
    assert r.landed, r.abort_reasons
    assert r.violation <= 0.05
    assert r.touchdown_vz >= -0.5
    assert r.touchdown_err <= 0.3
    # the trace agrees with the zone bookkeeping
    tr = r.trace
    assert np.min(tr["h_rel"] - EVAL_ZONE.h_min(tr["dx"], tr["dy"])) >= r.min_margin - 1e-9


def test_mpc_landing_is_safe_and_deterministic():
    sc = get_scenario("quad-boat")
    r = run_landing(sc, "mpc", seed=4, start=NEAR)
    _check_landing(r)
    assert r.first_attempt and r.touchdown_t < 20.0
    r2 = run_landing(sc, "mpc", seed=4, start=NEAR)
    assert r2.touchdown_t == r.touchdown_t and r2.touchdown_vz == r.touchdown_vz


def test_vhmpc_landing_reports_its_decreasing_horizon():
    r = run_landing(get_scenario("quad-boat"), "vhmpc", seed=2, start=NEAR)
    _check_landing(r)
    N = r.trace["horizon"]
    N = N[np.isfinite(N) & (N > 0)]
    assert N.size > 10 and N[0] > N[-1]


def test_comm_loss_longer_than_m_aborts_safely_then_lands():
    sc = get_scenario("quad-boat-commloss-long").with_(comm_outage=(1.0, 1.0, 2.0))
    r = run_landing(sc, "mpc", seed=1, start=Start(-5.0, 1.0, 5.0, 2.0))
    assert r.aborts >= 1 and "other vehicle" in r.abort_reasons[0]
    assert r.violation <= 0.05
    assert r.landed and r.attempts == 2
    assert "abort" in set(r.trace["mode"]) and "hold" in set(r.trace["mode"])


def test_comm_bursts_are_short_separate_outages():
    sc = get_scenario("quad-boat-commloss")
    every, lo, hi = sc.comm_bursts
    assert hi <= 0.1 * SupervisorConfig().replay_max  # each one below m samples
    out = [o for k in range(200) for o in sc.outages(np.random.default_rng(k), 2.0)]
    assert all(a >= 2.0 for a, _ in out)
    d = np.array([b - a for a, b in out])
    assert d.min() >= lo and d.max() <= hi
    runs = [sc.outages(np.random.default_rng(k), 2.0) for k in range(200)]
    gaps = np.array([b[0] - a[1] for o in runs for a, b in zip(o, o[1:])])
    assert gaps.min() >= BURST_GAP_S
    # 60 s per run, one burst per 1 + 4 + 0.25 s on average
    assert 60.0 / (BURST_GAP_S + every + 0.5 * (lo + hi)) * 0.9 < len(out) / 200 < 60.0 / (BURST_GAP_S + every) * 1.1
    for bad in ((4.0, 0.5, 0.2), (4.0, 0.2), ("often", 0.1, 0.2), 4.0):
        with pytest.raises(ValueError, match="comm_bursts"):
            sc.with_(comm_bursts=bad)


def test_comm_bursts_below_m_are_bridged_without_an_abort():
    """Outages of up to 4 samples: the supervisor replays its last plan through them, the drone's
    filter predicts the boat from the commands it sent, and the landing goes on."""
    sc = get_scenario("quad-boat-commloss").with_(comm_bursts=(0.5, 0.35, 0.4))  # one every ~1.9 s
    r = run_landing(sc, "mpc", seed=3, start=Start(-6.0, 2.0, 6.0, 2.0))
    assert r.link_stats.get("lost_outage", 0) > 20
    assert r.landed and r.aborts == 0 and r.violation <= 0.05 and r.touchdown_err <= 0.3


def test_supervisor_defers_the_start_on_stale_data_instead_of_aborting():
    """Boat data lost for the first 0.4 s after the supervisor is engaged: it waits, holding
    height, and the first attempt starts once the data is fresh."""
    sc = get_scenario("quad-boat").with_(comm_outage=(-0.3, -0.3, 0.7))
    r = run_landing(sc, "mpc", seed=2, start=NEAR)
    assert r.landed and r.aborts == 0
    assert r.trace["h_rel"][3] == pytest.approx(r.trace["h_rel"][0], abs=0.3)


def test_float_rtk_during_the_descent_pauses_it_instead_of_aborting():
    """Fix lost every ~6 s for ~6 s: the filter dead-reckons with an honest covariance (its sigma
    bounds the true error), the supervisor continues or pauses the descent on it, never aborts.
    (With the boat predicted from its commands this run's sigma stays near 0.1 m: it lands
    without a pause; test_supervisor covers the pause itself.)"""
    sc = get_scenario("quad-boat").with_(gnss=GnssErrorModel(mtbf_fix_s=6.0, time_to_fix_s=6.0))
    r = run_landing(sc, "mpc", seed=0, start=Start(-8.0, 3.0, 6.0, 1.0))
    tr = r.trace
    assert r.gnss_counts["float"] > 100
    assert r.landed and r.aborts == 0 and r.violation <= 0.05 and r.touchdown_err <= 0.3
    fl = tr["gnss"] != "fix"
    z = np.hypot(tr["est_dx"] - tr["dx"], tr["est_dy"] - tr["dy"])[fl] / tr["rel_sigma"][fl]
    assert np.mean(z**2) < 3.0 and z.max() < 4.0  # 2-D: E[z^2] = 2 for a consistent filter
    # descending on a sigma above the supervisor's 0.1 m for at most its 0.3 s grace (3 samples)
    over = (tr["mode"] == "descend") & (tr["rel_sigma"] > 0.1)
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[0], over.astype(int), [0]]))))[::2]
    assert not over.any() or runs.max() <= 3


def test_bad_mode_names_are_clear_errors():
    with pytest.raises(ValueError, match="gnss mode"):
        run_landing(get_scenario("quad-boat"), "mpc", gnss="rinex")
    with pytest.raises(ValueError, match="unknown controller"):
        run_landing(get_scenario("quad-boat"), "pid")
    with pytest.raises(ValueError, match="unknown scenario"):
        get_scenario("quad-car")


def test_raw_gnss_baseline_is_centimetric_when_fixed():
    from tools.sim.gnss_raw import RawGnss
    g = RawGnss(GnssErrorModel(), np.random.default_rng(5))
    errs = []
    for k in range(20):
        t = 0.1 * k
        bp, bv = np.array([2.0 * t, 0.0, 0.3 * math.sin(t)]), np.array([2.0, 0.0, 0.3 * math.cos(t)])
        dp, dv = bp + np.array([-10.0 + 0.5 * t, 3.0, 8.0 - 0.5 * t]), np.array([2.5, 0.0, -0.5])
        e = g.epoch(t, dp, dv, bp, bv)
        if e.quality == FIX:
            errs.append(np.linalg.norm(e.baseline.baseline - (dp - bp)))
    assert len(errs) >= 15 and max(errs) < 0.05
    assert g.decoded_epochs == 20  # every boat epoch went through RTCM3 bytes


def test_cli_sim_writes_summary_and_report(tmp_path):
    import argparse

    from tools.cli import sim as cmd_sim
    p = argparse.ArgumentParser()
    cmd_sim.register(p.add_subparsers())
    a = p.parse_args(["sim", "--runs", "2", "--seed", "3", "-o", str(tmp_path)])
    assert a.func(a) == 0
    s = json.loads((tmp_path / "summary.json").read_text())["mpc"]
    for k in ("runs", "first_attempt_rate", "retries", "failures", "safety_violations", "touchdown_vz_min_mps",
              "touchdown_err_max_m", "time_to_land_s_median", "min_safety_margin_m", "solver_ms_p50",
              "solver_ms_p99", "realtime_factor"):
        assert k in s
    assert s["runs"] == 2 and s["landed"] + s["failures"] == 2
    check_page((tmp_path / "index.html").read_text())


def test_parallel_runs_give_the_serial_results(tmp_path):
    import argparse

    from tools.cli import sim as cmd_sim
    p = argparse.ArgumentParser()
    cmd_sim.register(p.add_subparsers())
    runs = {}
    for jobs in (1, 2):
        out = tmp_path / f"j{jobs}"
        a = p.parse_args(["sim", "--runs", "3", "--seed", "4", "--jobs", str(jobs), "-o", str(out)])
        assert a.func(a) == 0
        runs[jobs] = json.loads((out / "runs.json").read_text())["mpc"]
        assert json.loads((out / "summary.json").read_text())["mpc"]["jobs"] == jobs
    assert [r["seed"] for r in runs[2]] == [r["seed"] for r in runs[1]]
    for r1, r2 in zip(runs[1], runs[2]):
        for k in ("landed", "attempts", "touchdown_t_s", "touchdown_vz_mps", "touchdown_err_m", "min_margin_m",
                  "violation_m"):
            assert r1[k] == r2[k], k
    bad = p.parse_args(["sim", "--jobs", "0", "-o", str(tmp_path / "bad")])
    with pytest.raises(ValueError, match="--jobs"):
        bad.func(bad)


def test_parallel_fixedwing_runs_give_the_serial_results():
    from tools.sim.fixedwing.montecarlo import run_fw_seeds
    from tools.sim.fixedwing.scenario import FIXEDWING_SCENARIOS
    sc = FIXEDWING_SCENARIOS["fixedwing-car"]
    one = run_fw_seeds(sc, "mpc", 2, 2, plant="model", record=False)
    two = run_fw_seeds(sc, "mpc", 2, 2, plant="model", record=False, jobs=2)
    assert [r.seed for r in one] == [r.seed for r in two]
    for a, b in zip(one, two):
        assert (a.landed, a.attempts, a.touchdown_t, a.touchdown_err, a.violation) == \
            (b.landed, b.attempts, b.touchdown_t, b.touchdown_err, b.violation)


def test_heave_acceleration_is_the_second_derivative_of_the_heave_prediction():
    from estimation.heave import HeaveComponent, HeaveEstimate
    from tools.sim.engine import _heave_accel, _heave_prediction
    model = HeaveEstimate(3.0, (HeaveComponent(0.1, 0.8, 0.3), HeaveComponent(0.25, 0.1, -1.0)), 1.0, True, "",
                          1000, 1.0, 50.0)
    t, e = 7.3, 1e-3
    _, zd = _heave_prediction(model, np.array([t - e, t + e]))
    assert _heave_accel(model, t) == pytest.approx((zd[1] - zd[0]) / (2 * e), rel=1e-5)


def test_boat_acceleration_model_matches_boat_nonlinear_and_wraps_the_course():
    from control.quadboat.model import boat_accel, boat_nonlinear
    x, u, e = np.array([0.0, 0.0, 2.0, 0.3]), np.array([2.5, 0.1]), 1e-6
    d = boat_nonlinear(x, u)
    fd = (boat_nonlinear(x + e * d, u)[:2] - d[:2]) / e
    np.testing.assert_allclose(boat_accel(2.0, 0.3, 2.5, 0.1), fd, rtol=1e-5)
    # a course just past -pi and a command just below +pi: a 0.2 rad turn, not 2 pi - 0.2
    a = np.array(boat_accel(2.0, -math.pi + 0.1, 2.0, math.pi - 0.1))
    assert np.linalg.norm(a) == pytest.approx(2.0 * 0.2 / 2.0, rel=1e-9)
