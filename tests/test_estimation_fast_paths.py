"""The trusted measurement constructors (the simulator's fast path) build the same objects as
the validating ones, still refuse non-finite values, and leave the user-facing validation as it
was; the compiled safe prediction matches the numpy path."""

import math

import numpy as np
import pytest

from estimation.ekf import CooperativeEKF, EkfConfig, VehicleInit
from estimation.measurements import GnssFix, ImuSample, RelativeBaseline
from estimation.quaternion import euler_to_quat


def _same(a, b, fields):
    for name in fields:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert np.array_equal(x, y), name
        else:
            assert x == y, name
    assert np.array_equal(a._packed, b._packed) and a._kind == b._kind


def _filter(use_numba=True):
    cov = np.array([4, 4, 9, 1, 1, 1, 1e-3, 1e-3, 1e-2, 1e-3, 1e-3, 1e-3, 1e-6, 1e-6, 1e-6], float)
    d = VehicleInit([0.0, 0.0, 10.0], [1.0, 0.0, 0.0], euler_to_quat(0.05, -0.02, 0.3), cov)
    b = VehicleInit([3.0, 1.0, 0.0], [2.0, 0.0, 0.0], euler_to_quat(0, 0, 0.1), cov)
    return CooperativeEKF(0.0, d, b, EkfConfig(use_numba=use_numba))


def test_trusted_constructors_build_the_validated_objects():
    rng = np.random.default_rng(3)
    p, v, bl = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    A = rng.normal(size=(3, 3))
    pc, vc = A @ A.T + np.eye(3), np.diag([0.1, 0.2, 0.3])
    ref = GnssFix(2.5, "boat", p, pc, v, vc)
    _same(GnssFix.trusted(2.5, "boat", p, ref.pos_cov, v, ref.vel_cov), ref,
          ("t", "vehicle", "pos", "pos_cov", "vel", "vel_cov"))
    ref = GnssFix(1.0, "drone", p, pc)
    fast = GnssFix.trusted(1.0, "drone", p, ref.pos_cov)
    _same(fast, ref, ("t", "vehicle", "pos", "pos_cov", "vel", "vel_cov"))
    assert fast.vel is None and fast._kind == 0
    ref = RelativeBaseline(0.7, bl, pc)
    _same(RelativeBaseline.trusted(0.7, bl, ref.cov), ref, ("t", "baseline", "cov"))
    f, w = np.array([0.1, -0.3, 9.7]), np.array([0.01, -0.5, 0.2])
    ref = ImuSample(0.02, f, w)
    fast = ImuSample.trusted(0.02, f, w)
    assert fast.t == ref.t and np.array_equal(fast.accel, ref.accel) and np.array_equal(fast.gyro, ref.gyro)
    assert fast._max_abs == ref._max_abs == (9.7, 0.5)


def test_filter_gives_identical_estimates_with_trusted_inputs():
    rng = np.random.default_rng(7)
    pc, vc, bc = np.eye(3) * 1.0, np.eye(3) * 0.05 ** 2, np.diag([0.015, 0.015, 0.025]) ** 2
    slow, fast = _filter(), _filter()
    for k in range(1, 60):
        t = 0.02 * k
        f, w = np.array([0.2, 0.0, 9.81]) + 0.05 * rng.normal(size=3), 0.01 * rng.normal(size=3)
        meas_s, meas_f = [], []
        if k % 5 == 0:
            # near the initial estimates, so that the gate accepts them
            p, v = np.array([0.0, 0, 10]) + 0.5 * rng.normal(size=3), np.array([1.0, 0, 0]) + 0.05 * rng.normal(size=3)
            b = np.array([-3.0, -1, 10]) + 0.1 * rng.normal(size=3)
            meas_s = [GnssFix(t, "drone", p, pc, v, vc), GnssFix(t - 0.01, "boat", p - [-3, -1, 10], pc),
                      RelativeBaseline(t - 0.08, b, bc)]  # late: a replay
            meas_f = [GnssFix.trusted(t, "drone", p, pc, v, vc), GnssFix.trusted(t - 0.01, "boat", p - [-3, -1, 10], pc),
                      RelativeBaseline.trusted(t - 0.08, b, bc)]
        slow.step(t, imu_drone=ImuSample(t, f, w), measurements=meas_s)
        fast.step(t, imu_drone=ImuSample.trusted(t, f, w), measurements=meas_f)
        assert np.array_equal(slow.X, fast.X) and np.array_equal(slow.P, fast.P), k
    assert slow.n_measurements == fast.n_measurements > 20
    assert slow.last_aiding == fast.last_aiding and slow.rejected == fast.rejected


@pytest.mark.parametrize("make, match", [
    (lambda: GnssFix.trusted(0.0, "drone", np.array([0, np.nan, 0.0]), np.eye(3)), "GnssFix: non-finite"),
    (lambda: GnssFix.trusted(np.inf, "drone", np.zeros(3), np.eye(3)), "GnssFix: non-finite"),
    (lambda: GnssFix.trusted(0.0, "drone", np.zeros(3), np.eye(3), np.array([np.inf, 0, 0]), np.eye(3)),
     "GnssFix: non-finite"),
    (lambda: GnssFix.trusted(0.0, "drone", np.zeros(3), np.eye(3), np.zeros(3)), "given together"),
    (lambda: GnssFix.trusted(0.0, "car", np.zeros(3), np.eye(3)), "vehicle must be one of"),
    (lambda: RelativeBaseline.trusted(0.0, np.array([0, 0, -np.inf]), np.eye(3)), "RelativeBaseline: non-finite"),
    (lambda: ImuSample.trusted(0.0, np.array([0, 0, np.nan]), np.zeros(3)), "ImuSample: non-finite"),
    (lambda: ImuSample.trusted(math.nan, np.zeros(3), np.zeros(3)), "ImuSample: non-finite"),
    (lambda: ImuSample.trusted(0.0, np.zeros(3), np.array([np.inf, 0, 0])), "ImuSample: non-finite"),
    # the validating constructors are unchanged: a bad covariance from a user is still refused
    (lambda: GnssFix(0.0, "drone", np.zeros(3), np.diag([1.0, -1.0, 1.0])), "pos_cov is not positive definite"),
    (lambda: RelativeBaseline(0.0, np.zeros(3), [[1, 2, 0], [0, 1, 0], [0, 0, 1]]), "not symmetric"),
])
def test_trusted_constructors_still_refuse_non_finite_values(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_compiled_safe_prediction_matches_the_numpy_path():
    rng = np.random.default_rng(11)
    a, b = _filter(True), _filter(False)
    t = 0.0
    for k in range(40):
        dt = 0.02 if k % 7 else 0.13  # a long gap: several substeps
        t += dt
        imu = ImuSample(t, np.array([0.1, 0.0, 9.8]) + 0.1 * rng.normal(size=3), 0.02 * rng.normal(size=3))
        a.step(t, imu_drone=imu)
        b.step(t, imu_drone=imu)
    assert np.allclose(a.X, b.X, rtol=1e-12, atol=1e-12)
    assert np.allclose(a.P, b.P, rtol=1e-9, atol=1e-15)


def test_heave_estimator_refit_equals_the_validating_function():
    from estimation.heave import HeaveEstimator, estimate_heave
    rng = np.random.default_rng(2)
    t = np.arange(0.0, 60.0, 0.04)
    az = (-0.8 * (2 * np.pi / 10) ** 2 * np.sin(2 * np.pi / 10 * t + 0.4)
          - 0.1 * (2 * np.pi / 4) ** 2 * np.sin(2 * np.pi / 4 * t) + 0.05 * rng.standard_normal(t.size))
    bulk, stream = HeaveEstimator(window=1250, n_components=2), HeaveEstimator(window=1250, n_components=2)
    bulk.add(t[:1000], az[:1000])
    bulk.add(t[1000:], az[1000:])
    for ti, ai in zip(t.tolist(), az.tolist()):  # the scalar fast path of add()
        stream.add(ti, ai)
    stream.add(float("nan"), 0.0)
    stream.add(1.0, 0.0)  # not after the newest sample
    assert stream.rejected == {"nonfinite": 1, "non_monotonic": 1}
    e = stream.estimate()
    assert e == bulk.estimate() == estimate_heave(t[-1250:], az[-1250:], n_components=2, full_samples=1250)
    assert e.trusted and abs(e.components[0].amplitude_m - 0.8) < 0.02 and abs(e.components[0].freq_hz - 0.1) < 1e-3
    with pytest.raises(ValueError, match="n_components >= 1"):
        HeaveEstimator(window=100, n_components=0)  # refused when built, not only at the first refit
    with pytest.raises(ValueError, match="not strictly increasing"):
        estimate_heave(t[::-1], az, n_components=1)


def _reference_slot(f, tz):
    """The slot search written as a left-sided searchsorted over the slot times, oldest first
    (the formulation the walk-back of CooperativeEKF._slot_age replaces); -1: refused."""
    slots = [(f._head - k) % f._nh for k in range(f._count - 1, -1, -1)]
    times = [f._ht[s] for s in slots]
    k = int(np.searchsorted(times, tz, side="left"))
    if k >= len(slots) or (k == 0 and tz <= times[0] - f._hdt[slots[0]]):
        return -1
    return slots[k]


def test_replay_slot_search_and_compiled_replay_match_the_reference():
    rng = np.random.default_rng(4)
    fast, ref = _filter(True), _filter(False)
    t, pc = 0.0, np.eye(3) * 0.5
    for k in range(120):
        t += 0.02 if k % 9 else 0.07  # uneven steps, some with several prediction substeps
        imu = ImuSample(t, np.array([0.2, 0.0, 9.81]) + 0.05 * rng.normal(size=3), 0.01 * rng.normal(size=3))
        meas = []
        if k % 4 == 0:
            meas.append(GnssFix(t - 0.005, "drone", np.array([0.0, 0, 10]) + 0.3 * rng.normal(size=3), pc))
        if k % 6 == 3:  # late by 1-60 steps: replays, and some older than the 1 s history
            age = float(rng.choice([0.03, 0.1, 0.35, 0.9, 1.5]))
            meas.append(GnssFix(t - age, "boat", np.array([3.0, 1, 0]) + 0.3 * rng.normal(size=3), pc))
        if k > 60:
            for tz in (t - 0.001, t - 0.02, t - 0.5, t - 0.99, t - 1.2, t + 0.01, fast._ht[fast._head]):
                a = fast._slot_age(tz)
                assert (-1 if a < 0 else (fast._head - a) % fast._nh) == _reference_slot(fast, tz)
        fast.step(t, imu_drone=imu, measurements=meas)
        ref.step(t, imu_drone=imu, measurements=meas)
    assert fast.rejected == ref.rejected and fast.rejected["too_old"] > 0
    assert fast.n_measurements == ref.n_measurements > 30
    assert np.allclose(fast.X, ref.X, rtol=1e-9, atol=1e-11) and np.allclose(fast.P, ref.P, rtol=1e-7, atol=1e-14)


@pytest.mark.parametrize("K", [1, 2, 3])
def test_compiled_heave_fit_matches_the_numpy_reference(K):
    from estimation.heave import _fit
    from estimation.heave_kernels import fit
    rng = np.random.default_rng(K)
    t = np.cumsum(0.04 + 1e-4 * rng.random(1250))
    tau = t - 0.5 * (t[0] + t[-1])
    w_true = np.array([0.63, 1.05, 1.57])[:K]
    a = sum(rng.uniform(0.2, 1.0) * np.sin(wi * tau + rng.uniform(0, 6)) for wi in w_true)
    a = a + 0.05 * rng.standard_normal(t.size) + 0.01
    w0 = w_true + 0.003 * rng.standard_normal(K)  # an FFT-peak-like start, within half a bin
    w_start = w0.copy()
    ref, got = _fit(tau, a, w0, 6), fit(tau, a, w0, 6)
    for x, y in zip(ref, got):
        assert np.allclose(x, y, rtol=1e-10, atol=1e-12)
    assert np.abs(got[0] - w_true).max() < 2e-3  # and it converges to the true frequencies
    assert np.array_equal(w0, w_start)  # the start is not modified in place


def test_compiled_output_publishes_what_the_numpy_path_does():
    rng = np.random.default_rng(8)
    f = _filter(True)
    for k in range(1, 30):
        t = 0.02 * k
        imu = ImuSample(t, np.array([0.3, -0.1, 9.81]) + 0.1 * rng.normal(size=3), 0.05 * rng.normal(size=3))
        meas = [GnssFix(t, "boat", np.array([3.0, 1, 0]) + 0.3 * rng.normal(size=3), np.eye(3) * 0.5)] if k % 3 else []
        f.step(t, imu_drone=imu, measurements=meas)
    fast = f.output()
    f.cfg = EkfConfig(use_numba=False)  # the same filter state through the numpy path
    ref = f.output()
    for a, b in ((fast.drone, ref.drone), (fast.boat, ref.boat)):
        for name in ("pos", "vel", "quat", "accel_bias", "gyro_bias", "cov"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
        assert np.allclose(a.euler, b.euler, rtol=0, atol=1e-15) and np.allclose(a.vel_body, b.vel_body, atol=1e-15)
        assert a.aiding_age_s == b.aiding_age_s and a.reliable == b.reliable
    assert np.array_equal(fast.relative.pos, ref.relative.pos) and np.array_equal(fast.relative.vel, ref.relative.vel)
    assert np.array_equal(fast.relative.cov, ref.relative.cov) and fast.relative.reliable == ref.relative.reliable
    assert fast.t == ref.t and fast.other_reliable == ref.other_reliable and fast.rejected == ref.rejected
    # published arrays are the caller's: changing them leaves the filter alone
    fast.drone.pos[:] = 1e9
    fast.relative.cov[:] = 0.0
    assert f.X[0, 0] != 1e9 and f.output().relative.cov[0, 0] > 0
    assert abs(fast.drone.euler[2]) > 0.25  # the yaw it was started with (0.3 rad), not a default
