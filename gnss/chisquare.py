"""Chi-square quantiles for the RAIM and residual tests.

Written here rather than taken from scipy: ``scipy.stats`` costs about 1.2 s of CPU to import
(0.5 s for ``scipy.special`` alone) in every process that solves a position, more than RTKLIB
takes for a whole short post-processing run (issue 22), and the tests need only the upper
quantile of one distribution. The regularized incomplete gamma function is evaluated by its
series or its continued fraction (Numerical Recipes 6.2), and the quantile found by Newton
steps on log Q safeguarded by bisection, to double precision (agrees with
``scipy.stats.chi2.isf`` to < 1e-13 relative: tests/test_chisquare.py).
"""

from __future__ import annotations

import math
from functools import lru_cache

_EPS = 1e-16
_TINY = 1e-300
_MAX_TERMS = 10_000


def _log_prefix(a: float, x: float) -> float:
    """log(x^a e^-x / Gamma(a))."""
    return a * math.log(x) - x - math.lgamma(a)


def _upper_regularized(a: float, x: float) -> float:
    """Q(a, x) = Gamma(a, x) / Gamma(a), a > 0, x >= 0."""
    if x <= 0.0:
        return 1.0
    if x < a + 1.0:  # series for P converges fast here; Q = 1 - P loses nothing below ~0.5
        term = total = 1.0 / a
        n = a
        for _ in range(_MAX_TERMS):
            n += 1.0
            term *= x / n
            total += term
            if abs(term) < abs(total) * _EPS:
                break
        return 1.0 - total * math.exp(_log_prefix(a, x))
    # Continued fraction for Q (modified Lentz).
    b = x + 1.0 - a
    c = 1.0 / _TINY
    d = 1.0 / b
    h = d
    for i in range(1, _MAX_TERMS):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = _TINY if abs(d) < _TINY else d
        c = b + an / c
        c = _TINY if abs(c) < _TINY else c
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < _EPS:
            break
    return math.exp(_log_prefix(a, x)) * h


def chi2_sf(x: float, dof: float) -> float:
    """P(X > x) for X chi-square with ``dof`` degrees of freedom."""
    if dof <= 0:
        raise ValueError(f"chi-square degrees of freedom must be positive, got {dof}")
    return _upper_regularized(0.5 * dof, 0.5 * x)


@lru_cache(maxsize=512)
def chi2_isf(alpha: float, dof: float) -> float:
    """The x with P(X > x) = ``alpha`` (0 < alpha < 1) for X chi-square with ``dof`` degrees of
    freedom: the test threshold at false-alarm rate alpha (``scipy.stats.chi2.isf``)."""
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"chi-square false-alarm rate must be in (0, 1), got {alpha}")
    if dof <= 0:
        raise ValueError(f"chi-square degrees of freedom must be positive, got {dof}")
    a = 0.5 * dof
    # Wilson-Hilferty start, then bracket the root of log Q(a, t) = log alpha in t = x / 2.
    z = _normal_isf(alpha)
    k = 2.0 / (9.0 * dof)
    t = max(0.5 * dof * (1.0 - k + z * math.sqrt(k)) ** 3, 1e-3)
    lo, hi = 0.0, math.inf
    target = math.log(alpha)
    for _ in range(200):
        q = _upper_regularized(a, t)
        f = math.log(q) - target if q > 0.0 else -math.inf
        if f > 0.0:
            lo = t
        else:
            hi = t
        # d log Q / dt = -t^(a-1) e^-t / (Gamma(a) Q)
        slope = -math.exp(_log_prefix(a, t)) / (t * q) if q > 0.0 else -math.inf
        step = f / slope if math.isfinite(slope) and slope != 0.0 else math.nan
        nxt = t - step
        if not (lo < nxt < hi) or not math.isfinite(nxt):
            nxt = 0.5 * (lo + hi) if math.isfinite(hi) else 2.0 * t
        if abs(nxt - t) <= 4.0 * _EPS * t:
            t = nxt
            break
        t = nxt
    return 2.0 * t


def _normal_isf(p: float) -> float:
    """Approximate upper quantile of the standard normal (a starting point only)."""
    q = min(p, 1.0 - p)
    w = math.sqrt(-2.0 * math.log(q))
    z = w - (2.515517 + 0.802853 * w + 0.010328 * w * w) / \
        (1.0 + 1.432788 * w + 0.189269 * w * w + 0.001308 * w ** 3)
    return z if p < 0.5 else -z
