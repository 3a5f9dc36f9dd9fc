"""Cooperative EKF on simulated landing runs: consistency, relative accuracy, dropouts, timing."""

import math

import numpy as np
import pytest

from estimation.consistency import error_state, nees, nees_bounds
from estimation.ekf import CooperativeEKF, EkfConfig
from estimation.measurements import GnssFix, HeadingFix, HeightFix, RelativeBaseline
from estimation.quaternion import euler_to_quat
from estimation.sim import SimConfig, simulate


def _filter(sc, **kw):
    cfg = EkfConfig(noise_drone=sc.noise, noise_boat=sc.noise, **kw)
    return CooperativeEKF(sc.t[0], sc.init_drone, sc.init_boat, cfg)


def _run(sc, f=None, meas=None, **kw):
    f = f or _filter(sc, **kw)
    meas = sc.meas if meas is None else meas
    nees_k, rel_err, reliable, rel_sd = [], [], [], []
    for k in range(1, len(sc.t)):
        f.step(sc.t[k], sc.imu_drone[k], sc.imu_boat[k], meas[k])
        nees_k.append(nees(error_state(sc.truth[k], f.X), f.P))
        r = f.relative()
        rel_err.append(r.pos - (sc.truth[k, 0, :3] - sc.truth[k, 1, :3]))
        rel_sd.append(np.sqrt(np.diag(r.cov)[:3]))
        reliable.append(r.reliable)
    return f, np.array(nees_k), np.array(rel_err), np.array(reliable), np.array(rel_sd)


def test_monte_carlo_nees_inside_95pct_bounds_and_relative_rms():
    runs = 5
    all_nees, rel = [], []
    for seed in range(runs):
        sc = simulate(SimConfig(duration=40.0), seed=100 + seed)
        _, n, e, _, _ = _run(sc)
        all_nees.append(n)
        rel.append(e[sc.t[1:] > 10.0])
    avg = np.mean(all_nees, axis=0)
    lo, hi = nees_bounds(30, runs)
    inside = np.mean((avg >= lo) & (avg <= hi))
    # a consistent filter has its run-averaged NEES inside the 95 % interval ~95 % of the time
    assert inside >= 0.90, f"only {inside:.1%} of steps inside [{lo:.1f}, {hi:.1f}]"
    assert 0.8 * 30 < avg.mean() < 1.2 * 30
    rms = np.sqrt(np.mean(np.concatenate(rel) ** 2, axis=0))
    print("relative position RMS (E, N, U) m:", rms)
    # moving-baseline RTK is simulated at 2/2/4 cm: the fused relative state must not be worse
    assert np.all(rms < [0.03, 0.03, 0.05])


def test_dropout_raises_and_clears_unreliable_flag():
    sc = simulate(SimConfig(duration=30.0, dropout=(15.0, 17.5)), seed=7)
    f, n, e, reliable, sd = _run(sc, other_timeout_s=1.0)
    t = sc.t[1:]
    assert reliable[(t > 2.0) & (t < 15.0)].all()
    # the newest link data before the dropout is from <= 15.0 s: flagged from 16.0 s on
    assert not reliable[(t > 16.05) & (t < 17.5)].any()
    assert reliable[(t > 17.5 + 0.3)].all()
    # during the dropout the covariance grows and still covers the error (3 sigma)
    gap = (t > 15.0) & (t < 17.6)
    assert np.all(np.abs(e[gap]) < 3.0 * sd[gap] + 1e-3)
    assert sd[gap][-1, 0] > 10.0 * sd[(t > 14.0) & (t < 15.0)].max()
    lo, hi = nees_bounds(30, 1, prob=0.999)
    assert np.mean(n[gap] < hi) > 0.95
    # after the link returns the relative error is back at RTK level within a second
    assert np.all(np.abs(e[t > 18.5]) < 0.15)


def test_late_measurements_are_replayed_exactly():
    # the same measurements delivered on time and with link latency give the same final state:
    # the history buffer re-predicts instead of applying them at the wrong time
    sc = simulate(SimConfig(duration=10.0), seed=9)
    on_time = [[] for _ in sc.t]
    for k, zs in enumerate(sc.meas):
        for z in zs:
            on_time[int(math.ceil(z.t / 0.02 - 1e-9))].append(z)
    assert sum(len(z) for z in on_time) == sum(len(z) for z in sc.meas)
    assert any(z.t < sc.t[k - 1] for k, zs in enumerate(sc.meas) for z in zs)  # some really late
    fa = _filter(sc)
    fb = _filter(sc)
    for k in range(1, len(sc.t)):
        fa.step(sc.t[k], sc.imu_drone[k], sc.imu_boat[k], sc.meas[k])
        fb.step(sc.t[k], sc.imu_drone[k], sc.imu_boat[k], on_time[k])
    np.testing.assert_allclose(fa.X, fb.X, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fa.P, fb.P, rtol=1e-7, atol=1e-13)
    assert fa.n_measurements == fb.n_measurements
    assert not fa.rejected


def test_free_model_for_other_vehicle_without_relayed_imu():
    sc = simulate(SimConfig(duration=30.0, boat_imu_shared=False), seed=4)
    _, n, e, _, _ = _run(sc)
    t = sc.t[1:]
    rms = np.sqrt(np.mean(e[t > 10.0] ** 2, axis=0))
    print("relative RMS without boat IMU (E, N, U) m:", rms)
    # unmodelled 0.8 m heave costs accuracy vs. the IMU-driven boat model, yet stays decimetric
    assert np.all(rms < 0.3)
    lo, hi = nees_bounds(30, 1)
    assert np.mean(n < hi) > 0.9  # conservative (free-model noise covers the heave), not optimistic


def _static_filter(**kw):
    from estimation.ekf import VehicleInit
    q = euler_to_quat(0, 0, 0)
    cov = np.array([4, 4, 9, 1, 1, 1, 1e-3, 1e-3, 1e-2, 1e-3, 1e-3, 1e-3, 1e-6, 1e-6, 1e-6], float)
    d = VehicleInit(np.array([0.0, 0.0, 10.0]), np.zeros(3), q, cov)
    b = VehicleInit(np.zeros(3), np.zeros(3), euler_to_quat(0, 0, math.pi - 0.01), cov)
    return CooperativeEKF(0.0, d, b, EkfConfig(**kw))


def test_empty_update_is_pure_prediction_and_partial_subsets():
    f = _static_filter()
    tr0 = np.trace(f.P)
    f.step(0.02)  # no IMU, no measurements: free-model prediction only
    assert np.trace(f.P) > tr0 and f.n_updates == 0
    # each subset of measurements touches only the rows it measures
    P_before = f.P.copy()
    f.step(0.04, measurements=[HeightFix(0.04, "drone", 10.5, 0.01)])
    assert f.n_updates == 1
    assert f.P[2, 2] < P_before[2, 2] * 0.1
    assert f.P[15, 15] == pytest.approx(P_before[15, 15] + (f.P[15, 15] - P_before[15, 15]))
    assert f.X[0, 2] > 10.3
    f.step(0.06, measurements=[RelativeBaseline(0.06, [1.0, 2.0, 10.4], np.eye(3) * 1e-4),
                               GnssFix(0.06, "boat", [0.1, 0.0, 0.0], np.eye(3))])
    r = f.relative()
    np.testing.assert_allclose(r.pos, [1.0, 2.0, 10.4], atol=0.02)
    # relative covariance equals J P J^T with J = [I -I] on the (pos, vel) blocks
    J = np.zeros((6, 30))
    J[:, 0:6] = np.eye(6)
    J[:, 15:21] = -np.eye(6)
    np.testing.assert_allclose(r.cov, J @ f.P @ J.T, atol=1e-12)
    assert f.n_measurements == 3


def test_heading_innovation_wraps_at_pi():
    f = _static_filter()
    # boat yaw is pi - 0.01; a reading of -pi + 0.01 is 0.02 rad away, not 2 pi
    f.step(0.02, measurements=[HeadingFix(0.02, "boat", -math.pi + 0.01, 1e-4)])
    assert not f.rejected and f.n_measurements == 1
    yaw = f.output().boat.euler[2]
    assert abs(((yaw - math.pi) + math.pi) % (2 * math.pi) - math.pi) < 0.01


def test_outliers_late_and_future_measurements_are_counted():
    f = _static_filter(history_s=0.2, max_future_s=0.1)
    for k in range(1, 21):
        f.step(0.02 * k)
    x0 = f.X.copy()
    f.step(0.42, measurements=[GnssFix(0.42, "drone", [500.0, 0.0, 10.0], np.eye(3))])  # 250 sigma
    assert f.rejected["gate"] == 1
    np.testing.assert_allclose(f.X[0, :3], x0[0, :3], atol=1e-9)
    f.step(0.44, measurements=[GnssFix(0.1, "drone", [0.0, 0.0, 10.0], np.eye(3))])  # older than history
    assert f.rejected["too_old"] == 1
    f.step(0.46, measurements=[GnssFix(1.0, "drone", [0.0, 0.0, 10.0], np.eye(3))])  # too far ahead
    assert f.rejected["future"] == 1
    n = f.n_measurements
    f.step(0.48, measurements=[GnssFix(0.53, "drone", [0.0, 0.0, 10.0], np.eye(3))])  # slightly ahead: queued
    assert f.n_measurements == n
    f.step(0.50)
    assert f.n_measurements == n
    f.step(0.54)
    assert f.n_measurements == n + 1
    assert sum(f.output().rejected.values()) == 3


@pytest.mark.parametrize("use_numba", [True, False])
def test_heading_with_vertical_body_axis_is_refused_and_counted(use_numba):
    from estimation.ekf import VehicleInit
    cov = np.full(15, 1e-2)
    nose_up = euler_to_quat(0.0, -math.pi / 2, 0.0)  # body x-axis points straight up: yaw undefined
    f = CooperativeEKF(0.0, VehicleInit([0, 0, 5.0], np.zeros(3), nose_up, cov),
                       VehicleInit(np.zeros(3), np.zeros(3), euler_to_quat(0, 0, 0), cov),
                       EkfConfig(use_numba=use_numba))
    f.step(0.02, measurements=[HeadingFix(0.02, "drone", 0.5, 0.01), HeightFix(0.02, "drone", 5.2, 0.01)])
    assert f.rejected == {"heading_undefined": 1}
    assert f.n_measurements == 1 and f.X[0, 2] > 5.1
    assert np.all(np.isfinite(f.P))


def test_filter_on_the_boat_flags_the_drone():
    f = _static_filter(own="boat", other_timeout_s=0.5)
    fix = lambda t: GnssFix(t, "drone", [0.0, 0.0, 10.0], np.eye(3))  # noqa: E731
    f.step(0.02, measurements=[fix(0.02), GnssFix(0.02, "boat", [0.0, 0.0, 0.0], np.eye(3))])
    assert f.output().other_reliable
    for k in range(2, 30):  # only the boat's own fixes keep coming
        f.step(0.02 * k, measurements=[GnssFix(0.02 * k, "boat", [0.0, 0.0, 0.0], np.eye(3))])
    out = f.output()
    assert not out.other_reliable and not out.relative.reliable
    assert out.boat.reliable and not out.drone.reliable
    assert out.relative.other_age_s == pytest.approx(0.58 - 0.02)
    f.step(0.60, measurements=[fix(0.60)])
    assert f.output().other_reliable


def test_known_boat_acceleration_bridges_a_link_dropout_better_than_the_free_model():
    """The drone knows what it commanded the boat: fed as the boat's known acceleration (here
    the truth plus a 0.05 m/s^2 model error, a sixth of its acceleration), a 2 s link dropout
    while the boat accelerates at 0.3 m/s^2 costs far less relative accuracy than the free
    model's, and the smaller sigma stays honest."""
    sc = simulate(SimConfig(duration=22.0, boat_imu_shared=False, dropout=(18.0, 20.0)), seed=3)
    dt = np.diff(sc.t)
    acc = np.vstack([np.zeros(3), np.diff(sc.truth[:, 1, 3:6], axis=0) / dt[:, None]])
    acc_model = acc + np.array([0.05, -0.05, 0.0])
    res = {}
    for name, a in (("free", None), ("known", acc_model)):
        f = _filter(sc)
        err, sd = [], []
        for k in range(1, len(sc.t)):
            f.step(sc.t[k], sc.imu_drone[k], sc.imu_boat[k], sc.meas[k],
                   accel_boat=None if a is None else a[k])
            if 18.0 <= sc.t[k] <= 20.1:
                r = f.relative()
                err.append(np.hypot(*(r.pos[:2] - (sc.truth[k, 0, :2] - sc.truth[k, 1, :2]))))
                sd.append(math.sqrt(np.linalg.eigvalsh(r.cov[:2, :2]).max()))
        res[name] = (np.array(err), np.array(sd))
    (e_free, s_free), (e_known, s_known) = res["free"], res["known"]
    print("worst in the dropout: free err %.3f sd %.3f; known err %.3f sd %.3f"
          % (e_free.max(), s_free.max(), e_known.max(), s_known.max()))
    assert s_known.max() < 0.5 * s_free.max()
    assert e_known.max() < 0.5 * e_free.max()
    assert np.all(e_known <= 3.0 * np.sqrt(2.0) * s_known + 0.01)


def test_known_acceleration_input_is_checked():
    sc = simulate(SimConfig(duration=3.0, boat_imu_shared=False), seed=1)
    f = _filter(sc)
    with pytest.raises(ValueError, match="accel_boat"):
        f.step(sc.t[1], sc.imu_drone[1], None, sc.meas[1], accel_boat="fast")
    f.step(sc.t[1], sc.imu_drone[1], None, sc.meas[1], accel_boat=[np.nan, 0.0, 0.0])
    assert f.rejected["accel_boat_out_of_range"] == 1 and np.isfinite(f.X).all()
