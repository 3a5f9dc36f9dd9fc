"""Ratio-test thresholds, ratio values and bootstrapped success rate on constructed cases."""

import math

import numpy as np
import pytest

from ambiguity_helpers import random_problem
from gnss.ambiguity import decorrelate, lambda_search, ratio_threshold, ratio_value, success_rate


def test_fixed_threshold_independent_of_n():
    assert ratio_threshold(3) == 3.0
    assert ratio_threshold(40, ratio=2.5) == 2.5


def test_adaptive_threshold_values_and_shape():
    # Direct evaluation of demo5's formula at nominal 3.0 and n = 10: c0/121 + c1/11 + c2.
    c0 = np.polyval([-1.94058448e-01, -7.79023476e+00, 1.24231120e+02, -4.03126050e+02,
                     3.50413202e+02], 3.0)
    c1 = np.polyval([6.42237302e-01, -8.39813962e+00, 2.92107285e+01, -2.37577308e+01,
                     -1.14307128e+00], 3.0)
    c2 = np.polyval([-2.22600390e-02, 3.23169103e-01, -1.39837429e+00, 2.19282996e+00,
                     -5.34583971e-02], 3.0)
    assert ratio_threshold(10, 3.0, adaptive=True) == pytest.approx(c0 / 121 + c1 / 11 + c2)
    thr = [ratio_threshold(n, 3.0, adaptive=True, min_ratio=1.0, max_ratio=100.0)
           for n in range(2, 51)]
    # Stricter than nominal for few ambiguities, looser for many, monotone in between.
    assert thr[0] > 3.0 > thr[-1] > 1.0
    assert np.all(np.diff(thr) < 0)
    # Crosses the nominal value around 8 ambiguities.
    assert ratio_threshold(8, 3.0, True) == pytest.approx(3.0, abs=0.05)
    # Capped at 50 ambiguities and clamped to [min, max].
    assert ratio_threshold(80, 3.0, True) == ratio_threshold(50, 3.0, True)
    assert ratio_threshold(1, 3.0, True) == 10.0  # formula gives 17.0
    assert ratio_threshold(60, 3.0, True, min_ratio=1.5) == 1.5


def test_threshold_bad_input():
    with pytest.raises(ValueError, match="ratio"):
        ratio_threshold(5, ratio=0.5)
    with pytest.raises(ValueError, match=">= 1"):
        ratio_threshold(0)
    with pytest.raises(ValueError, match="min_ratio"):
        ratio_threshold(5, 3.0, True, min_ratio=4.0, max_ratio=2.0)


def test_ratio_of_constructed_diagonal_case():
    # 20 ambiguities, 19 exactly integer, one at f: best rounds it down, second up.
    f, v = 0.4142, 0.01
    a = np.zeros(20)
    a[7] = f
    r = lambda_search(a, v * np.eye(20))
    np.testing.assert_allclose(r.sq_norms, [f * f / v, (1 - f) ** 2 / v])
    assert ratio_value(r.sq_norms) == pytest.approx(((1 - f) / f) ** 2)
    assert ratio_value([0.0, 1.0]) == math.inf
    with pytest.raises(ValueError, match="2 candidates"):
        ratio_value([1.0])


def test_success_rate_known_values():
    # 2 Phi(1) - 1 and 2 Phi(3) - 1: the 1- and 3-sigma probabilities.
    assert success_rate([0.25]) == pytest.approx(0.6826894921, rel=1e-9)
    assert success_rate([1 / 36]) == pytest.approx(0.9973002039, rel=1e-9)
    assert success_rate([0.25, 1 / 36]) == pytest.approx(0.6826894921 * 0.9973002039)
    with pytest.raises(ValueError, match="positive"):
        success_rate([0.1, -1.0])


def test_success_rate_matches_monte_carlo_bootstrapping():
    # Simulate float z around integer truth; bootstrap in the search order n-1 .. 0 by
    # plain Gaussian conditioning on Qz (independent of the L/D the code computes).
    rng = np.random.default_rng(11)
    _, Q = random_problem(rng, 4, corr=0.9, scale=0.5)
    dec = decorrelate(Q)
    Qz = dec.Z.T @ Q @ dec.Z
    p = success_rate(dec.D)
    assert 0.5 < p < 0.95
    n, trials = 4, 20000
    samples = rng.multivariate_normal(np.zeros(n), Qz, size=trials)
    ok = 0
    for x in samples:
        x = x.copy()
        C = Qz.copy()
        good = True
        for i in range(n - 1, -1, -1):
            zi = np.rint(x[i])
            if zi != 0:
                good = False
                break
            g = C[:, i] / C[i, i]
            x = x - g * (x[i] - zi)
            C = C - np.outer(g, C[i, :])
        ok += good
    sigma = math.sqrt(p * (1 - p) / trials)
    assert ok / trials == pytest.approx(p, abs=4 * sigma)
