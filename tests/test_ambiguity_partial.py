"""resolve(): full fixing, partial ambiguity resolution, priority order, validation gates."""

import math

import numpy as np
import pytest

from gnss.ambiguity import lambda_search, ratio_value, resolve, success_rate


def _strong_weak(seed=1):
    """8 ambiguities: 6 well determined (sigma ~ 4 cm of a cycle), 2 weak (~0.7 cycle) whose
    float values sit near half a cycle, so the full set cannot be validated."""
    rng = np.random.default_rng(seed)
    n = 8
    A = rng.normal(size=(n, n))
    Q = 0.002 * (A @ A.T / n + 0.2 * np.eye(n))
    s = np.ones(n)
    s[6:] = math.sqrt(0.6 / 0.002)
    Q = Q * np.outer(s, s)
    N = rng.integers(-20, 20, n)
    a = N + np.r_[rng.multivariate_normal(np.zeros(6), Q[:6, :6]), 0.45, -0.52]
    return a, Q, N


def test_full_fix_when_all_strong():
    a, Q, N = _strong_weak()
    a, Q, N = a[:6], Q[:6, :6], N[:6]
    f = resolve(a, Q)
    assert f.fixed and f.reason == ""
    assert f.n_fixed == 6 and f.mask.all()
    np.testing.assert_array_equal(f.a_fixed, N)
    np.testing.assert_array_equal(f.Q_fixed, 0.0)
    r = lambda_search(a, Q)
    assert not f.ratio_is_lower_bound and f.threshold == 3.0
    assert f.ratio == pytest.approx(ratio_value(r.sq_norms)) and f.ratio > 3.0
    assert f.success_rate == pytest.approx(success_rate(r.D))
    assert f.success_rate >= 0.999


def test_partial_fix_in_decorrelated_space_when_full_set_fails():
    a, Q, N = _strong_weak()
    full = lambda_search(a, Q)
    assert ratio_value(full.sq_norms) < 3.0 and success_rate(full.D) < 0.999
    f = resolve(a, Q)
    assert f.fixed and f.n_fixed == 6 and f.n_tried > 1
    np.testing.assert_array_equal(f.mask, [True] * 6 + [False] * 2)
    np.testing.assert_array_equal(f.a_fixed[:6], N[:6])
    # Fixed combinations hold for the true integers.
    np.testing.assert_array_equal(f.Z_fixed.T @ N, f.z_fixed)
    # Weak ones conditioned on the fixed strong ones: a_w - Q_ws Q_ss^-1 (a_s - N_s).
    s, w = slice(0, 6), slice(6, 8)
    G = Q[w, s] @ np.linalg.inv(Q[s, s])
    np.testing.assert_allclose(f.a_fixed[w], a[w] - G @ (a[s] - N[s]), atol=1e-8)
    np.testing.assert_allclose(f.Q_fixed[w, w], Q[w, w] - G @ Q[s, w], atol=1e-8)
    np.testing.assert_array_equal(f.Q_fixed[s, :], 0.0)


def test_partial_fix_by_priority_drops_lowest_elevation_first():
    a, Q, N = _strong_weak()
    elev = np.array([45, 50, 60, 35, 70, 40, 10, 12.0])
    f = resolve(a, Q, priority=elev)
    assert f.fixed and f.n_fixed == 6 and f.n_tried == 3
    np.testing.assert_array_equal(f.mask, elev > 20)
    np.testing.assert_array_equal(f.Z_fixed, np.eye(8, dtype=int)[:, :6])
    np.testing.assert_array_equal(f.z_fixed, N[:6])


def test_not_fixed_when_weak_ones_have_high_priority():
    a, Q, N = _strong_weak()
    f = resolve(a, Q, priority=np.array([45, 50, 60, 35, 70, 40, 80, 82.0]))
    assert not f.fixed and f.n_fixed == 0 and not f.mask.any()
    assert f.n_tried == 5  # 8, 7, 6, 5, 4 ambiguities
    assert "success rate" in f.reason and "4 ambiguities" in f.reason
    np.testing.assert_array_equal(f.a_fixed, a)
    np.testing.assert_array_equal(f.Q_fixed, Q)
    # Without the success-rate gate the failure is the ratio test.
    g = resolve(a, Q, min_success=0.0, priority=np.array([45, 50, 60, 35, 70, 40, 80, 82.0]))
    assert not g.fixed and "ratio" in g.reason


def test_adaptive_ratio_fixes_what_the_fixed_threshold_rejects():
    f_, v, n = 0.4142, 0.01, 20
    a = np.zeros(n)
    a[n - 1] = f_
    Q = v * np.eye(n)
    expected_ratio = ((1 - f_) / f_) ** 2  # ~2.0
    strict = resolve(a, Q, ratio=3.0)
    assert not strict.fixed and "ratio 2.000 < 3.000 with 20" in strict.reason
    assert strict.ratio == pytest.approx(expected_ratio) and not strict.ratio_is_lower_bound
    adaptive = resolve(a, Q, ratio=3.0, adaptive=True)
    assert adaptive.fixed and adaptive.n_fixed == n
    assert adaptive.threshold == pytest.approx(1.687, abs=1e-3)
    assert adaptive.ratio == pytest.approx(expected_ratio) and not adaptive.ratio_is_lower_bound
    # Just below the true ratio passes (the rival lies outside 1.99 * s1), just above fails.
    assert resolve(a, Q, ratio=1.999).fixed
    assert not resolve(a, Q, ratio=2.001).fixed
    assert adaptive.success_rate == pytest.approx(math.erf(1 / (2 * math.sqrt(2 * v))) ** n)
    np.testing.assert_array_equal(adaptive.a_fixed, 0.0)


def test_strong_fix_far_rival_reports_ratio_lower_bound():
    # 60 ambiguities decorrelated to tiny conditional variances: the exact second best is
    # far away and expensive to enumerate, the validation (no rival inside 3 s1) is not.
    rng = np.random.default_rng(1060)
    n = 60
    U, _ = np.linalg.qr(rng.normal(size=(n, n)))
    ev = np.r_[rng.uniform(10, 100, 4), np.exp(rng.uniform(np.log(1e-5), np.log(1e-3), n - 4))]
    Q = (U * ev) @ U.T
    Q = 0.5 * (Q + Q.T)
    N = rng.integers(-500, 500, n)
    a = N + np.linalg.cholesky(Q) @ rng.normal(size=n)
    f = resolve(a, Q)
    assert f.fixed and f.n_fixed == n
    np.testing.assert_array_equal(f.a_fixed, N)
    assert f.ratio_is_lower_bound and f.ratio == f.threshold == 3.0
    assert not lambda_search(a, Q, maxloop=100_000).ok


def test_search_budget_exhausted_is_not_fixed():
    a, Q, _ = _strong_weak()
    f = resolve(a[:6], Q[:6, :6], maxloop=3)
    assert not f.fixed and "loop limit" in f.reason
    r = lambda_search(a, Q, maxloop=3)
    assert not r.ok and r.status == "search loop limit reached"


def test_too_few_ambiguities():
    f = resolve(np.array([0.1, 0.05]), 0.001 * np.eye(2), min_fixed=4)
    assert not f.fixed and "fewer than min_fixed" in f.reason and f.n_tried == 0


def test_shifted_input_fixes_to_shifted_integers():
    a, Q, N = _strong_weak()
    shift = np.arange(8) * 1000 - 3000
    f0, f1 = resolve(a, Q), resolve(a + shift, Q)
    np.testing.assert_array_equal(f1.a_fixed[:6], f0.a_fixed[:6] + shift[:6])
    np.testing.assert_allclose(f1.a_fixed[6:], f0.a_fixed[6:] + shift[6:], atol=1e-6)


@pytest.mark.parametrize("kw,msg", [
    (dict(priority=np.ones(3)), "priority"),
    (dict(priority=np.array([1.0, np.nan, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])), "priority"),
    (dict(min_fixed=0), "min_fixed"),
    (dict(min_success=1.5), "min_success"),
    (dict(ratio=0.9), "ratio"),
])
def test_bad_input(kw, msg):
    a, Q, _ = _strong_weak()
    with pytest.raises(ValueError, match=msg):
        resolve(a, Q, **kw)


def test_bad_covariance():
    with pytest.raises(ValueError, match="positive definite"):
        resolve(np.zeros(4), -np.eye(4))
