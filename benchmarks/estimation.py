"""Benchmark of the estimation package: EKF step time and consistency, heave accuracy and time.

Prints human-readable lines, then ONE JSON object as the last line. Figures:
  ekf_step_ms            predict + stacked update, full measurement set every 50 Hz step
                         (drone+boat IMU, drone GNSS pos/vel, boat shared state, baseline,
                         baro, two headings = 18 rows), compiled path; the inputs' dataclass
                         validation is done at their construction and not included
  ekf_step_numpy_ms      same with the plain numpy reference path
  input_validation_ms_full_set  constructing (validating) the 8 input objects of one full step
  ekf_step_realistic_ms  mean step in the landing scenario (5-10 Hz sensors, link latency ->
                         history re-predicts)
  update_vs_filterpy     time of our compiled gated Joseph update / filterpy's (also Joseph form)
                         KalmanFilter.update for the same 30-state, 18-row update (< 1: faster)
  nees_in_bounds_pct     % of steps whose NEES averaged over the Monte-Carlo runs lies in its
                         two-sided 95 % chi-square interval
  rel_pos_rms_m          relative position (drone - boat) RMS E, N, U after 10 s
  heave_*                M = 1000 samples at 20 Hz, A = 0.8 m, accel noise 0.05 m/s^2; errors
                         are maxima over sliding windows, prediction RMS is 2 s ahead
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from filterpy.kalman import KalmanFilter  # noqa: E402

from estimation.consistency import error_state, nees, nees_bounds  # noqa: E402
from estimation.ekf import CooperativeEKF, EkfConfig  # noqa: E402
from estimation.heave import HeaveEstimator, estimate_heave  # noqa: E402
from estimation.kernels import assemble_rows, update_joint  # noqa: E402
from estimation.sim import SimConfig, simulate  # noqa: E402


def _per_call(fn, n, reps=5):
    """Best-of-`reps` mean time (s) of fn() over n calls: the minimum is the least disturbed by
    other processes on a shared machine."""
    best = math.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best


def _filter(sc, **kw):
    return CooperativeEKF(sc.t[0], sc.init_drone, sc.init_boat,
                          EkfConfig(noise_drone=sc.noise, noise_boat=sc.noise, **kw))


def _time_run(sc, **kw):
    f = _filter(sc, **kw)
    t0 = time.perf_counter()
    for k in range(1, len(sc.t)):
        f.step(sc.t[k], sc.imu_drone[k], sc.imu_boat[k], sc.meas[k])
    return (time.perf_counter() - t0) / (len(sc.t) - 1) * 1e3, f


def bench_ekf_speed():
    full = SimConfig(duration=30.0, gnss_rate=50, rel_rate=50, baro_rate=50, heading_rate=50,
                     rel_latency=0.0, link_latency=0.0)
    sc = simulate(full, seed=1)
    _time_run(simulate(SimConfig(duration=3.0), seed=0))  # load compiled kernels
    best = min(_time_run(sc)[0] for _ in range(5))
    numpy_ms = _time_run(sc, use_numba=False)[0]
    real_sc = simulate(SimConfig(duration=30.0), seed=2)
    real_ms = min(_time_run(real_sc)[0] for _ in range(5))
    # peer: the real stacked update of the last full-set step, ours vs filterpy's KalmanFilter
    f = _time_run(sc)[1]
    X0, P0 = f.X.copy(), f.P.copy()
    meas = sc.meas[-1]
    for j, z in enumerate(meas):
        f._pk[j] = z._packed
    starts = np.zeros(len(meas) + 1, dtype=np.int64)
    m = assemble_rows(X0, f._pk, len(meas), sc.t[-1], f._H, f._y, f._R, starts)
    H, R, y = f._H.copy(), f._R.copy(), f._y.copy()
    acc = np.zeros(len(meas), dtype=np.bool_)
    status = update_joint(X0.copy(), P0.copy(), H, R, y, m, starts, f._gate_arr, acc)
    assert status == 0 and acc.all(), "benchmark update was not fully applied"
    ours = _per_call(lambda: update_joint(X0.copy(), P0.copy(), H, R, y, m, starts, f._gate_arr, acc), 400)
    kf = KalmanFilter(dim_x=30, dim_z=m)

    def peer_update():
        kf.x = np.zeros((30, 1))
        kf.P = P0.copy()
        kf.update(y[:m].reshape(-1, 1), R=R[:m, :m], H=H[:m, :30])
    peer = _per_call(peer_update, 400)
    rows = m
    # the per-input validation (shapes, finiteness, covariance Cholesky) paid at construction
    from estimation.measurements import GnssFix, HeadingFix, HeightFix, ImuSample, RelativeBaseline, SharedState
    c3, c6 = np.eye(3), np.eye(6)
    v = np.array([1.0, 2.0, 3.0])

    def build():
        return (ImuSample(1.0, v, v), ImuSample(1.0, v, v),
                GnssFix(1.0, "drone", v, c3, v, c3), SharedState(1.0, "boat", v, v, c6),
                RelativeBaseline(1.0, v, c3), HeightFix(1.0, "drone", 1.0, 1.0),
                HeadingFix(1.0, "drone", 1.0, 1.0), HeadingFix(1.0, "boat", 1.0, 1.0))
    validation_ms = _per_call(build, 200) * 1e3
    return {"ekf_step_ms": round(best, 4), "ekf_step_numpy_ms": round(numpy_ms, 4),
            "ekf_step_realistic_ms": round(real_ms, 4), "ekf_rows_full_set": rows,
            "input_validation_ms_full_set": round(validation_ms, 4),
            "update_us": round(ours * 1e6, 1), "filterpy_update_us": round(peer * 1e6, 1),
            "update_vs_filterpy": round(ours / peer, 3)}


def bench_ekf_consistency(runs=10, duration=60.0):
    all_nees, rel = [], []
    for seed in range(runs):
        sc = simulate(SimConfig(duration=duration), seed=1000 + seed)
        f = _filter(sc)
        nk = np.empty(len(sc.t) - 1)
        for k in range(1, len(sc.t)):
            f.step(sc.t[k], sc.imu_drone[k], sc.imu_boat[k], sc.meas[k])
            nk[k - 1] = nees(error_state(sc.truth[k], f.X), f.P)
            if sc.t[k] > 10.0:
                rel.append(f.relative().pos - (sc.truth[k, 0, :3] - sc.truth[k, 1, :3]))
        all_nees.append(nk)
    avg = np.mean(all_nees, axis=0)
    lo, hi = nees_bounds(30, runs)
    inside = float(np.mean((avg >= lo) & (avg <= hi)))
    rms = np.sqrt(np.mean(np.square(rel), axis=0))
    # dropout of 2.5 s: when is the other vehicle flagged and cleared
    sc = simulate(SimConfig(duration=40.0, dropout=(20.0, 22.5)), seed=77)
    f = _filter(sc, other_timeout_s=1.0)
    raised = cleared = None
    for k in range(1, len(sc.t)):
        f.step(sc.t[k], sc.imu_drone[k], sc.imu_boat[k], sc.meas[k])
        r = f.relative()
        if raised is None and not r.reliable and sc.t[k] > 20.0:
            raised = sc.t[k] - 20.0
        if raised is not None and cleared is None and r.reliable:
            cleared = sc.t[k] - 22.5
    return {"nees_in_bounds_pct": round(100 * inside, 2), "nees_mean": round(float(avg.mean()), 2),
            "nees_dof": 30, "nees_runs": runs, "rel_pos_rms_m": [round(float(v), 4) for v in rms],
            "dropout_flag_raised_after_s": round(raised, 3), "dropout_flag_cleared_after_s": round(cleared, 3)}


def _heave_case(period, seed, A=0.8, fs=20.0, M=1000):
    rng = np.random.default_rng(seed)
    w = 2 * math.pi / period
    t = np.arange(3 * M) / fs
    acc = -w * w * A * np.sin(w * t + 0.4) + rng.normal(0.0, 0.05, t.size)
    est = HeaveEstimator(window=M)
    fe, ae, pe = [], [], []
    for k in range(t.size):
        est.add(t[k], acc[k])
        if k + 1 >= M and (k + 1) % 10 == 0:
            e = est.estimate()
            c = e.components[0]
            fe.append(abs(c.freq_hz * period - 1))
            ae.append(abs(c.amplitude_m / A - 1))
            tp = t[k] + 2.0
            pe.append(e.predict(tp) - A * math.sin(w * tp + 0.4))
    return 100 * max(fe), 100 * max(ae), math.sqrt(np.mean(np.square(pe))), (t[:M], acc[:M])


def bench_heave():
    f7, a7, p7, (t, a) = _heave_case(7.0, 1)
    f10, a10, p10, _ = _heave_case(10.0, 2)
    ms = _per_call(lambda: estimate_heave(t, a), 60) * 1e3
    rng = np.random.default_rng(3)
    acc2 = (-(2 * math.pi / 7) ** 2 * 0.8 * np.sin(2 * math.pi / 7 * t)
            - (2 * math.pi / 10) ** 2 * 0.5 * np.sin(2 * math.pi / 10 * t + 1.0) + rng.normal(0, 0.05, t.size))
    ms2 = _per_call(lambda: estimate_heave(t, acc2, n_components=2), 30) * 1e3
    e2 = estimate_heave(t, acc2, n_components=2)
    fs = sorted(c.freq_hz for c in e2.components)
    two_err = max(abs(fs[0] / 0.1 - 1), abs(fs[1] * 7 - 1)) * 100 if len(fs) == 2 else None
    return {"heave_ms": round(ms, 4), "heave_2comp_ms": round(ms2, 4),
            "heave_freq_err_pct": round(f7, 4), "heave_amp_err_pct": round(a7, 4), "heave_pred_rms_m": round(p7, 5),
            "heave_freq_err_pct_10s": round(f10, 4), "heave_amp_err_pct_10s": round(a10, 4),
            "heave_pred_rms_m_10s": round(p10, 5), "heave_two_sine_freq_err_pct": two_err and round(two_err, 4)}


def main():
    out = {}
    for name, fn in (("ekf speed", bench_ekf_speed), ("ekf consistency", bench_ekf_consistency), ("heave", bench_heave)):
        t0 = time.perf_counter()
        res = fn()
        print(f"{name}: {res}  ({time.perf_counter() - t0:.1f} s)")
        out.update(res)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
