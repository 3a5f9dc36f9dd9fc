"""Bad input to the EKF: clear ValueErrors at the boundary, counted rejections inside, never NaN."""

import math

import numpy as np
import pytest

from estimation.ekf import CooperativeEKF, EkfConfig, VehicleInit
from estimation.measurements import (GnssFix, HeadingFix, HeightFix, ImuSample, RelativeBaseline,
                                     SharedState)
from estimation.quaternion import euler_to_quat


def _filter(**kw):
    cov = np.array([4, 4, 9, 1, 1, 1, 1e-3, 1e-3, 1e-2, 1e-3, 1e-3, 1e-3, 1e-6, 1e-6, 1e-6], float)
    d = VehicleInit([0.0, 0.0, 10.0], np.zeros(3), euler_to_quat(0, 0, 0.3), cov)
    b = VehicleInit(np.zeros(3), [2.0, 0.0, 0.0], euler_to_quat(0, 0, 0.0), cov)
    return CooperativeEKF(0.0, d, b, EkfConfig(**kw))


@pytest.mark.parametrize("make, match", [
    (lambda: ImuSample(0.0, [0, 0, np.nan], [0, 0, 0]), "ImuSample.accel has non-finite"),
    (lambda: ImuSample(0.0, [0, 0, 9.8], [0, 0]), r"ImuSample.gyro must have shape \(3,\)"),
    (lambda: ImuSample(np.inf, [0, 0, 9.8], [0, 0, 0]), "ImuSample.t must be finite"),
    (lambda: ImuSample("x", [0, 0, 9.8], [0, 0, 0]), "ImuSample.t must be a number"),
    (lambda: GnssFix(0.0, "drone", [0, 0, 0], -np.eye(3)), "pos_cov is not positive definite"),
    (lambda: GnssFix(0.0, "drone", [0, 0, 0], np.ones((2, 2))), "pos_cov must have shape"),
    (lambda: GnssFix(0.0, "drone", [0, 0, 0], np.eye(3), vel=[0, 0, 0]), "given together"),
    (lambda: GnssFix(0.0, "car", [0, 0, 0], np.eye(3)), "vehicle must be one of"),
    (lambda: RelativeBaseline(0.0, [0, 0, np.inf], np.eye(3)), "baseline has non-finite"),
    (lambda: RelativeBaseline(0.0, [0, 0, 0], [[1, 2, 0], [0, 1, 0], [0, 0, 1]]), "not symmetric"),
    (lambda: HeightFix(0.0, "drone", 1.0, 0.0), "var must be finite and > 0"),
    (lambda: HeadingFix(0.0, "boat", np.nan, 0.1), "yaw has non-finite"),
    (lambda: SharedState(0.0, "boat", [0, 0, 0], [0, 0, 0], np.eye(3)), r"cov must have shape \(6,6\)"),
    (lambda: VehicleInit([0, 0, 0], [0, 0, 0], [0, 0, 0, 0], np.ones(15)), "quaternion"),
    (lambda: VehicleInit([0, 0, 0], [0, 0, 0], [1, 0, 0, 0], np.ones(14)), "cov must be finite 15x15"),
    (lambda: EkfConfig(other_timeout_s=-1.0), "other_timeout_s"),
    (lambda: EkfConfig(own="car"), "vehicle must be one of"),
])
def test_constructors_refuse_bad_fields(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_step_time_and_types():
    f = _filter()
    f.step(0.02)
    with pytest.raises(ValueError, match="not after the filter time"):
        f.step(0.02)
    with pytest.raises(ValueError, match="not after the filter time"):
        f.step(0.01)
    with pytest.raises(ValueError, match="finite"):
        f.step(math.nan)
    with pytest.raises(ValueError, match="unsupported measurement type"):
        f.step(0.04, measurements=[np.zeros(3)])
    with pytest.raises(ValueError, match="imu_drone must be an ImuSample"):
        f.step(0.06, imu_drone=np.zeros(6))
    assert np.all(np.isfinite(f.X)) and np.all(np.isfinite(f.P))


def test_implausible_or_mistimed_imu_is_counted_and_skipped():
    f = _filter()
    f.step(0.02, imu_drone=ImuSample(0.02, [0, 0, 1e6], [0, 0, 0]))
    f.step(0.04, imu_drone=ImuSample(5.0, [0, 0, 9.8], [0, 0, 0]))
    f.step(0.06, imu_boat=ImuSample(0.06, [0, 0, 9.8], [100.0, 0, 0]))
    assert f.rejected == {"imu_drone_out_of_range": 1, "imu_drone_time": 1, "imu_boat_out_of_range": 1}
    assert np.all(np.isfinite(f.X)) and np.all(np.isfinite(f.P))


def test_random_garbage_never_makes_the_state_nan():
    rng = np.random.default_rng(0)
    f = _filter()
    refused = 0
    t = 0.0
    for k in range(400):
        t += 0.02
        scale = 10.0 ** rng.uniform(-3, 9)
        zs = []
        for _ in range(rng.integers(0, 5)):
            kind = rng.integers(0, 5)
            tm = t - rng.uniform(-0.2, 1.5)
            v = rng.normal(0, scale, 6)
            if rng.random() < 0.1:
                v[rng.integers(0, 6)] = rng.choice([np.nan, np.inf, -np.inf])
            c = 10.0 ** rng.uniform(-12, 6)
            try:
                zs.append([GnssFix(tm, "drone", v[:3], np.eye(3) * c, v[3:], np.eye(3) * c),
                           RelativeBaseline(tm, v[:3], np.eye(3) * c),
                           HeightFix(tm, "boat", v[0], c),
                           HeadingFix(tm, "drone", v[1], c),
                           SharedState(tm, "boat", v[:3], v[3:], np.eye(6) * c)][kind])
            except ValueError:
                refused += 1
        try:
            imu = ImuSample(t, rng.normal(0, scale, 3), rng.normal(0, scale / 100, 3))
        except ValueError:
            imu = None
            refused += 1
        f.step(t, imu_drone=imu, measurements=zs)
        assert np.all(np.isfinite(f.X)) and np.all(np.isfinite(f.P)), f"step {k}"
        assert abs(np.linalg.norm(f.X[0, 6:10]) - 1.0) < 1e-9
    assert refused > 0 and sum(f.rejected.values()) > 0
    out = f.output()
    assert np.all(np.isfinite(out.relative.cov))


def test_overflowing_covariance_never_publishes_nan():
    # 1e308 m^2 is absurd but finite and PD: the prediction overflows and must be contained
    huge = np.array([1.7e308] * 6 + [1e-3] * 9)
    d = VehicleInit([0.0, 0.0, 10.0], np.zeros(3), euler_to_quat(0, 0, 0), huge)
    b = VehicleInit(np.zeros(3), np.zeros(3), euler_to_quat(0, 0, 0), huge)
    for use_numba in (True, False):
        f = CooperativeEKF(0.0, d, b, EkfConfig(use_numba=use_numba))
        f.step(1.0, imu_drone=ImuSample(1.0, [0, 0, 9.8], [0, 0, 0]))
        assert f.rejected["nonfinite_predict"] == 1
        assert np.all(np.isfinite(f.X)) and np.all(np.isfinite(f.P)) and f.t == 1.0
