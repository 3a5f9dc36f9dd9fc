"""Heave estimator against synthetic waves with known frequency, amplitude and phase."""

import math

import numpy as np
import pytest

from estimation.heave import HeaveEstimator, estimate_heave

FS = 20.0
M = 1000


def _wave(t, comps):
    """Heave z and vertical acceleration d2z/dt2 of a sum of (A, period, phase) sinusoids."""
    z = np.zeros_like(t)
    a = np.zeros_like(t)
    for A, T, ph in comps:
        w = 2 * math.pi / T
        z += A * np.sin(w * t + ph)
        a += -w * w * A * np.sin(w * t + ph)
    return z, a


@pytest.mark.parametrize("period", [7.0, 10.0])
def test_single_wave_frequency_amplitude_and_2s_prediction(period):
    rng = np.random.default_rng(int(period))
    A, ph = 0.8, 1.3
    t = 100.0 + np.arange(2 * M) / FS
    _, acc = _wave(t, [(A, period, ph)])
    acc = acc + rng.normal(0.0, 0.05, t.size)  # accelerometer noise 0.05 m/s^2
    est = HeaveEstimator(window=M)
    f_err, a_err, pred_err = [], [], []
    for k in range(t.size):
        est.add(t[k], acc[k])
        if k + 1 >= M and (k + 1) % 10 == 0:  # once M samples are in
            e = est.estimate()
            assert e.trusted and e.reason == "ok"
            c = e.components[0]
            f_err.append(abs(c.freq_hz * period - 1.0))
            a_err.append(abs(c.amplitude_m / A - 1.0))
            tp = t[k] + 2.0
            pred_err.append(e.predict(tp) - _wave(np.array([tp]), [(A, period, ph)])[0][0])
    rms = math.sqrt(np.mean(np.square(pred_err)))
    print(f"T={period}: max freq err {max(f_err):.3%}, max amp err {max(a_err):.2%}, 2 s RMS {rms * 100:.2f} cm")
    assert max(f_err) < 0.01
    assert max(a_err) < 0.05
    assert rms < 0.10


def test_two_sinusoids_are_resolved():
    rng = np.random.default_rng(2)
    comps = [(0.8, 7.0, 0.3), (0.5, 10.0, 2.0)]
    t = np.arange(M) / FS
    z, acc = _wave(t, comps)
    e = estimate_heave(t, acc + rng.normal(0, 0.05, M), n_components=3)
    assert len(e.components) == 2  # the third peak is noise and is not taken
    by_f = sorted(e.components, key=lambda c: c.freq_hz)
    assert by_f[0].freq_hz == pytest.approx(0.1, rel=0.01)
    assert by_f[1].freq_hz == pytest.approx(1 / 7, rel=0.01)
    assert by_f[0].amplitude_m == pytest.approx(0.5, rel=0.05)
    assert by_f[1].amplitude_m == pytest.approx(0.8, rel=0.05)
    # with one component only, the 10 s swell is left in the error: the sum model is better
    tp = t[-1] + np.arange(1, 41) / FS
    zt, _ = _wave(tp, comps)
    e1 = estimate_heave(t, acc, n_components=1)
    err2 = np.sqrt(np.mean((e.predict(tp) - zt) ** 2))
    err1 = np.sqrt(np.mean((e1.predict(tp) - zt) ** 2))
    assert err2 < 0.05 < err1


def test_amplitude_agrees_with_thesis_power_formula_and_tolerates_offset():
    t = np.arange(M) / FS
    z, acc = _wave(t, [(0.8, 7.0, 0.0)])
    e = estimate_heave(t, acc + 0.3)  # accelerometer offset (imperfect gravity removal)
    thesis_A = math.sqrt(2.0 / M * np.sum(z ** 2))  # thesis 3.5.2 amplitude from signal power
    assert e.components[0].amplitude_m == pytest.approx(thesis_A, rel=0.02)
    np.testing.assert_allclose(e.predict(t[-200:]), z[-200:], atol=0.01)


def test_confidence_too_few_samples_partial_window_and_flat_spectrum():
    rng = np.random.default_rng(5)
    t = np.arange(M) / FS
    _, acc = _wave(t, [(0.8, 7.0, 0.0)])
    few = estimate_heave(t[:100], acc[:100])
    assert few.reason == "too_few_samples" and few.confidence == 0.0 and not few.trusted
    assert np.all(few.predict_horizon(0.1, 20) == 0.0)
    half = estimate_heave(t[:500], acc[:500] + rng.normal(0, 0.05, 500))
    assert half.reason == "partial_window" and 0.4 < half.confidence < 0.55
    full = estimate_heave(t, acc + rng.normal(0, 0.05, M))
    assert full.reason == "ok" and full.confidence > 0.95 and full.trusted
    flat = estimate_heave(t, rng.normal(0, 0.05, M))  # white noise: no dominant wave
    assert flat.reason == "flat_spectrum" and not flat.trusted and flat.confidence < 0.1
    assert flat.peak_to_median < full.peak_to_median / 100


def test_predict_horizon_matches_predict():
    t = np.arange(M) / FS
    _, acc = _wave(t, [(0.8, 7.0, 0.0)])
    e = estimate_heave(t, acc)
    h = e.predict_horizon(0.1, 30)
    assert h.shape == (31,)
    np.testing.assert_allclose(h, e.predict(t[-1] + 0.1 * np.arange(31)))
    with pytest.raises(ValueError):
        e.predict_horizon(-0.1, 3)


def test_bad_input_errors_and_counted_rejections():
    t = np.arange(M) / FS
    _, acc = _wave(t, [(0.8, 7.0, 0.0)])
    bad = acc.copy()
    bad[10] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        estimate_heave(t, bad)
    with pytest.raises(ValueError, match="strictly increasing at index 5"):
        estimate_heave(np.r_[t[:5], t[3:]], np.r_[acc[:5], acc[3:]])
    with pytest.raises(ValueError, match="shape"):
        estimate_heave(t, acc[:-1])
    with pytest.raises(ValueError, match="shape"):
        estimate_heave(t.reshape(-1, 2), acc.reshape(-1, 2))
    est = HeaveEstimator(window=M)
    est.add(t[:500], acc[:500])
    est.add([t[600], t[100], t[601]], [np.inf, acc[100], np.nan])  # inf, backwards, nan
    est.add(t[501:], acc[501:])
    assert est.rejected == {"nonfinite": 2, "non_monotonic": 1}
    assert est.n_samples == M - 1
    e = est.estimate()
    assert e.trusted and e.components[0].freq_hz == pytest.approx(1 / 7, rel=0.01)
    est.add(t[-1] + 5.0, 0.0)  # long gap: window restarts
    assert est.rejected["gap_reset"] == 1 and est.n_samples == 1
    assert est.estimate().reason == "too_few_samples"


def test_heave_from_simulated_boat_imu_and_attitude():
    # the boat IMU of the landing simulation (rolling, pitching, turning, accelerating boat)
    # rotated to ENU with the true attitude gives the heave: period and amplitude recovered
    from estimation.heave import vertical_acceleration
    from estimation.sim import SimConfig, simulate
    sc = simulate(SimConfig(duration=52.0, heave_period=7.0, heave_amp=0.8), seed=3)
    k = np.arange(1, len(sc.t))
    f = np.array([sc.imu_boat[i].accel for i in k])
    q = sc.truth[k - 1, 1, 6:10]  # sample k is held over (t[k-1], t[k]]
    a_up = vertical_acceleration(f, q)
    e = estimate_heave(sc.t[k - 1], a_up, full_samples=len(k))
    c = e.components[0]
    assert c.freq_hz == pytest.approx(1 / 7, rel=0.01)
    assert c.amplitude_m == pytest.approx(0.8, rel=0.05)  # includes the sim's constant accel bias
    with pytest.raises(ValueError, match="quat"):
        vertical_acceleration(f, q[:-1])


def test_constant_data_is_a_flat_spectrum_not_an_exception():
    """Issue 19: constant data (a calm deck) raised numpy's LinAlgError; it is a flat spectrum."""
    import numpy as np

    from estimation.heave import HeaveEstimator, estimate_heave
    t = np.arange(0.0, 60.0, 0.05)
    for level in (0.0, 3.0, -9.80665):
        est = estimate_heave(t, np.full_like(t, level))
        assert not est.trusted and est.reason == "flat_spectrum" and est.components == ()
    h = HeaveEstimator(window=400)
    for ti in t:
        h.add(float(ti), 0.0)
    assert h.estimate().reason == "flat_spectrum"
