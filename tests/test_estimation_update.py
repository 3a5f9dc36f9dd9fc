"""Joseph-form stacked update and compiled kernels against independent references."""

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from estimation.ekf import CooperativeEKF, EkfConfig
from estimation.kernels import MODE_ACCEL, MODE_FREE, MODE_IMU, predict_joint
from estimation.sim import SimConfig, simulate
from estimation.update import joseph_update
from estimation.vehicle_model import ProcessNoise, propagate_free, propagate_strapdown


def _random_spd(rng, n):
    A = rng.normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


@pytest.mark.parametrize("m", [1, 3, 7, 18])
def test_joseph_update_matches_filterpy(m):
    rng = np.random.default_rng(m)
    n = 30
    P, R = _random_spd(rng, n), _random_spd(rng, m) * 0.1
    H = rng.normal(size=(m, n))
    y = rng.normal(size=m)
    dx, Pn = joseph_update(P, H, R, y)
    kf = KalmanFilter(dim_x=n, dim_z=m)
    kf.x = np.zeros((n, 1))
    kf.P = P.copy()
    kf.update(y.reshape(-1, 1), R=R, H=H)  # filterpy's update is also Joseph form
    np.testing.assert_allclose(dx, kf.x.ravel(), rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(Pn, kf.P, rtol=1e-8, atol=1e-10)


def test_stacked_update_equals_sequential_updates():
    # for measurements with independent noise, one stacked update equals applying them in turn
    rng = np.random.default_rng(7)
    n = 30
    P = _random_spd(rng, n)
    H1, H2 = rng.normal(size=(3, n)), rng.normal(size=(1, n))
    R1, R2 = np.diag([0.5, 0.4, 0.9]), np.array([[0.2]])
    y1, y2 = rng.normal(size=3), rng.normal(size=1)
    dx, Pn = joseph_update(P, np.vstack([H1, H2]), np.block([[R1, np.zeros((3, 1))], [np.zeros((1, 3)), R2]]),
                           np.concatenate([y1, y2]))
    d1, P1 = joseph_update(P, H1, R1, y1)
    d2, P2 = joseph_update(P1, H2, R2, y2 - H2 @ d1)
    np.testing.assert_allclose(dx, d1 + d2, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(Pn, P2, rtol=1e-8, atol=1e-11)


def test_joseph_keeps_covariance_spd_with_suboptimal_gain_inputs():
    rng = np.random.default_rng(3)
    P = np.diag(10.0 ** rng.uniform(-8, 4, 30))  # badly scaled, as at filter start
    H = np.zeros((6, 30))
    H[np.arange(6), np.arange(6)] = 1.0
    _, Pn = joseph_update(P, H, np.eye(6) * 1e-6, rng.normal(size=6))
    assert np.all(np.linalg.eigvalsh(Pn) > 0)
    np.testing.assert_array_equal(Pn, Pn.T)


def test_predict_kernel_matches_numpy_model():
    rng = np.random.default_rng(11)
    X = rng.normal(size=(2, 16))
    for i in (0, 1):
        X[i, 6:10] /= np.linalg.norm(X[i, 6:10]) * np.sign(X[i, 6])
    P = _random_spd(rng, 30) * 0.01
    f, w = rng.normal(size=(2, 3)) + [0, 0, 9.8], rng.normal(size=(2, 3)) * 0.3
    nd = ProcessNoise(0.03, 0.004, 1e-4, 1e-5, 0.7, 0.02, 0.2)
    noise = np.array([[nd.accel_nd, nd.gyro_nd, nd.accel_bias_rw, nd.gyro_bias_rw, nd.free_accel_nd,
                       nd.free_rot_nd, nd.known_accel_nd]] * 2)
    I, A, FR = MODE_IMU, MODE_ACCEL, MODE_FREE
    for mode in ([I, I], [I, FR], [FR, FR], [I, A], [A, FR]):
        Xk, Pk = X.copy(), P.copy()
        predict_joint(Xk, Pk, np.zeros((30, 30)), np.zeros((30, 30)), f, w, np.array(mode, np.int8), 0.02, noise)
        Xr = X.copy()
        F, Q = np.zeros((30, 30)), np.zeros((30, 30))
        for i in (0, 1):
            s = slice(15 * i, 15 * i + 15)
            if mode[i] == I:
                propagate_strapdown(Xr[i], f[i], w[i], 0.02, nd, F[s, s], Q[s, s])
            else:
                propagate_free(Xr[i], 0.02, nd, F[s, s], Q[s, s], accel=f[i] if mode[i] == A else None)
        np.testing.assert_allclose(Xk, Xr, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(Pk, F @ P @ F.T + Q, rtol=1e-10, atol=1e-14)


def test_compiled_and_numpy_filters_agree_on_a_scenario():
    sc = simulate(SimConfig(duration=12.0), seed=5)
    out = []
    for use_numba in (True, False):
        cfg = EkfConfig(noise_drone=sc.noise, noise_boat=sc.noise, use_numba=use_numba)
        f = CooperativeEKF(sc.t[0], sc.init_drone, sc.init_boat, cfg)
        for k in range(1, len(sc.t)):
            f.step(sc.t[k], sc.imu_drone[k], sc.imu_boat[k], sc.meas[k])
        out.append((f.X.copy(), f.P.copy(), f.n_measurements, dict(f.rejected)))
    np.testing.assert_allclose(out[0][0], out[1][0], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(out[0][1], out[1][1], rtol=1e-7, atol=1e-12)
    assert out[0][2] == out[1][2] > 100
    assert out[0][3] == out[1][3]
