"""The simulator's fast paths give the numbers of the straightforward formulation: the GNSS
error model's batched draws and trusted measurements, the IMU's single draw, and the heave
estimator's cached work."""
import numpy as np

from estimation import GnssFix, ImuSample, RelativeBaseline
from tools.sim.gnss_model import FIX, FLOAT, NONE, ErrorModelGnss
from tools.sim.plant import Plant, Waves, Wind
from tools.sim.scenarios import GnssErrorModel


class _ReferenceGnss:
    """The error model written plainly: one draw of 3 per noise vector, validating constructors."""

    def __init__(self, m, rng):
        self.m, self.rng = m, rng
        self.state = FIX if m.start_fixed else FLOAT
        self.bias = rng.standard_normal(3) * m.float_bias * np.array([1, 1, 1.5])
        self.outage_until = -np.inf
        self.dt = 1.0 / m.rate_hz

    def epoch(self, t, dp, dv, bp, bv):
        m, r, dt = self.m, self.rng, self.dt
        if t >= self.outage_until:
            if m.outage_rate_per_s > 0 and r.random() < m.outage_rate_per_s * dt:
                self.outage_until, self.state = t + m.outage_s, FLOAT
            elif self.state == FIX and r.random() < dt / m.mtbf_fix_s:
                self.state = FLOAT
                self.bias = r.standard_normal(3) * m.float_bias * np.array([1, 1, 1.5])
            elif self.state == FLOAT and r.random() < dt / m.time_to_fix_s:
                self.state = FIX
        a = np.exp(-dt / m.tau_float)
        self.bias = a * self.bias + np.sqrt(1 - a * a) * m.float_bias * np.array([1, 1, 1.5]) * r.standard_normal(3)
        pc, vc = np.eye(3) * m.abs_sigma ** 2, np.eye(3) * m.vel_sigma ** 2
        dfix = GnssFix(t, "drone", dp + m.abs_sigma * r.standard_normal(3), pc, dv + m.vel_sigma * r.standard_normal(3), vc)
        bfix = GnssFix(t, "boat", bp + m.abs_sigma * r.standard_normal(3), pc, bv + m.vel_sigma * r.standard_normal(3), vc)
        if t < self.outage_until:
            return None, NONE, np.inf, dfix, bfix
        if self.state == FIX:
            s = np.array([m.sigma_fix_h, m.sigma_fix_h, m.sigma_fix_v])
            b, sig = dp - bp + s * r.standard_normal(3), m.sigma_fix_h
        else:
            s = np.array([m.sigma_float_h, m.sigma_float_h, m.sigma_float_v])
            b = dp - bp + self.bias + s * r.standard_normal(3)
            s = np.sqrt(s ** 2 + (m.float_bias * np.array([1, 1, 1.5])) ** 2)
            sig = float(s[0])
        return RelativeBaseline(t, b, np.diag(s ** 2)), self.state, sig, dfix, bfix


def test_error_model_epochs_equal_the_plain_formulation():
    # short fix/float times and outages so that every branch and its draws occur
    m = GnssErrorModel(mtbf_fix_s=3.0, time_to_fix_s=2.0, outage_rate_per_s=0.2, outage_s=0.7)
    fast, ref = ErrorModelGnss(m, np.random.default_rng(5)), _ReferenceGnss(m, np.random.default_rng(5))
    seen = set()
    for k in range(600):
        t = 0.1 * k
        dp, dv = np.array([3.0, -2.0, 8.0]) + 0.01 * k, np.array([2.0, 0.1, -0.3])
        bp, bv = np.array([0.1 * k, 0.0, 0.4]), np.array([2.0, 0.0, 0.1])
        e = fast.epoch(t, dp, dv, bp, bv)
        bl, q, sig, dfix, bfix = ref.epoch(t, dp, dv, bp, bv)
        seen.add(q)
        assert e.quality == q and e.sigma_h == sig
        for x, y in ((e.drone_fix, dfix), (e.boat_fix, bfix)):
            assert x.vehicle == y.vehicle and x.t == y.t
            for name in ("pos", "pos_cov", "vel", "vel_cov", "_packed"):
                assert np.array_equal(getattr(x, name), getattr(y, name)), (k, name)
        if bl is None:
            assert e.baseline is None
        else:
            assert np.array_equal(e.baseline.baseline, bl.baseline) and np.array_equal(e.baseline.cov, bl.cov)
            assert np.array_equal(e.baseline._packed, bl._packed)
    assert seen == {FIX, FLOAT, NONE}
    assert sum(fast.counts.values()) == 600


def test_error_model_shares_read_only_covariances():
    g = ErrorModelGnss(GnssErrorModel(), np.random.default_rng(0))
    e = g.epoch(0.0, np.zeros(3), np.zeros(3), np.ones(3), np.zeros(3))
    assert not e.drone_fix.pos_cov.flags.writeable and not e.baseline.cov.flags.writeable
    assert np.array_equal(e.drone_fix.pos_cov, np.eye(3))


def test_drone_imu_single_draw_equals_two_draws():
    waves = Waves(np.array([0.8]), np.array([0.6]), np.array([0.3]))
    x0 = np.zeros(12)
    x0[[2, 3, 6, 7, 9]] = [5.0, 1.0, 0.1, -0.05, 0.2]
    p = Plant(x0, np.array([0.0, 0.0, 2.0, 0.0]), waves, Wind(np.zeros(2), []))
    p.u_drone = np.array([0.05, 0.02, 0.1, -0.3])
    bias = np.array([0.01, -0.02, 0.03])
    imu = p.drone_imu(0.0, np.random.default_rng(9), 0.05, 0.005, bias)
    from tools.sim import plant_kernels as K
    f, w = K.drone_imu_ideal(p.drone, p.u_drone, p.t, p._qp, *p._wind, -9.80665)
    r = np.random.default_rng(9)
    f += bias + 0.05 * r.standard_normal(3)
    w += 0.005 * r.standard_normal(3)
    ref = ImuSample(0.0, f, w)
    assert np.array_equal(imu.accel, ref.accel) and np.array_equal(imu.gyro, ref.gyro)
    assert imu._max_abs == ref._max_abs


def test_fused_plant_step_equals_the_separate_kernels():
    from control.quadboat.model import BoatParams, QuadParams
    from tools.sim import plant_kernels as K
    waves = Waves(np.array([0.8, 0.1]), np.array([0.63, 1.57]), np.array([0.3, 2.0]))
    wind = Wind(np.array([0.1, -0.2]), [(0.01, 0.05, np.array([3.0, 1.0]))])
    x0 = np.zeros(12)
    x0[[0, 2, 3, 6, 7, 9]] = [1.0, 5.0, 1.0, 0.1, -0.05, 0.2]
    p = Plant(x0, np.array([0.0, 0.0, 2.0, 0.1]), waves, wind)
    p.u_drone, p.u_boat = np.array([0.05, 0.02, 0.1, -0.3]), np.array([2.5, 0.2])
    d, b, t = x0.copy(), np.array([0.0, 0.0, 2.0, 0.1]), 0.0
    qp, bp = K.quad_params(QuadParams()), K.boat_params(BoatParams())
    for _ in range(5):
        p.advance(0.02)
        d = K.drone_rk4(d, p.u_drone, t, 0.02, 2, qp, *wind.arrays())
        b = K.boat_rk4(b, p.u_boat, 0.02, bp)
        t += 0.02
        assert np.array_equal(p.drone, d) and np.array_equal(p.boat, b) and p.t == t
        assert abs(p.deck_z() - float(waves.z(t))) < 1e-14 and abs(p.deck_zdot() - float(waves.zdot(t))) < 1e-14
        assert abs(p.boat_vertical_accel(np.random.default_rng(0), 0.0) - float(waves.zddot(t))) < 1e-14
    p.cut_motors()
    p.advance(0.02)  # motors off: the drone rides on the deck
    assert p.drone[2] == p.deck_z() and np.array_equal(p.drone[3:6], p.boat_vel())


def test_heave_prediction_kernel_matches_the_model():
    from estimation import HeaveComponent, HeaveEstimate
    from tools.sim.engine import _heave_prediction
    m = HeaveEstimate(3.0, (HeaveComponent(0.1, 0.8, 0.3), HeaveComponent(0.25, 0.1, -2.0)), 0.9, True, "ok",
                      1250, 0.9, 100.0)
    tk = 4.2 + 0.1 * np.arange(51)
    z, zdot = _heave_prediction(m, tk)
    assert np.allclose(z, m.predict(tk), rtol=0, atol=1e-14)
    # the rate is the derivative of the height: central differences agree to O(h^2)
    h = 1e-5
    assert np.allclose(zdot, (m.predict(tk + h) - m.predict(tk - h)) / (2 * h), rtol=0, atol=1e-8)
    flat = HeaveEstimate(3.0, (), 0.0, False, "flat_spectrum", 10, 0.0, 0.0)
    z0, zd0 = _heave_prediction(flat, tk)
    assert z0.shape == zd0.shape == tk.shape and not z0.any() and not zd0.any()
