"""Validation of an integer ambiguity fix: ratio test thresholds and bootstrapped success rate."""

from __future__ import annotations

import math

import numpy as np

# RTKLIB demo5 (rtkpos.c, ``ar_poly_coeffs``): the threshold for n ambiguities is
# c0/(n+1)^2 + c1/(n+1) + c2, each c_i a quartic in the nominal ratio. demo5 fitted these to
# the fixed-failure-rate ratio-test tables of the TU Delft LAMBDA toolbox (Verhagen &
# Teunissen 2013, "The ratio test for future GNSS ambiguity resolution", GPS Solut. 17),
# so the adaptive threshold approximates the fixed-failure-rate ratio test without the tables.
_AR_POLY_COEFFS = np.array([
    [-1.94058448e-01, -7.79023476e+00, 1.24231120e+02, -4.03126050e+02, 3.50413202e+02],
    [6.42237302e-01, -8.39813962e+00, 2.92107285e+01, -2.37577308e+01, -1.14307128e+00],
    [-2.22600390e-02, 3.23169103e-01, -1.39837429e+00, 2.19282996e+00, -5.34583971e-02],
])
_POLY_MAX_N = 50  # demo5: "poly only fitted for up to 50 sat pairs"


def ratio_threshold(n: int, ratio: float = 3.0, adaptive: bool = False,
                    min_ratio: float = 1.5, max_ratio: float = 10.0) -> float:
    """Ratio-test threshold for n ambiguities (dimensionless, applied to s2/s1).

    adaptive=False: the fixed threshold ``ratio`` (RTKLIB's classic 3.0).
    adaptive=True: RTKLIB demo5's threshold adjusted to the number of ambiguities (see
    ``_AR_POLY_COEFFS``), with ``ratio`` as the nominal value: stricter than nominal for few
    ambiguities (3.0 -> 6.9 at n = 3, 5.3 at n = 4), looser for many (1.69 at n = 20, 1.27 at
    n = 40), clamped to [min_ratio, max_ratio] as demo5's arthresmin/arthresmax do. n is capped
    at 50 as in demo5. The fit is meant for nominal ratios of about 1.5-3.
    """
    if n < 1:
        raise ValueError(f"number of ambiguities must be >= 1, got {n}")
    if not ratio >= 1.0:
        raise ValueError(f"ratio threshold must be >= 1, got {ratio!r}")
    if not adaptive:
        return float(ratio)
    if not 1.0 <= min_ratio <= max_ratio:
        raise ValueError(f"need 1 <= min_ratio <= max_ratio, got {min_ratio!r}, {max_ratio!r}")
    x = 1.0 / (min(n, _POLY_MAX_N) + 1.0)
    c = [np.polyval(_AR_POLY_COEFFS[i], ratio) for i in range(3)]
    thr = (c[0] * x + c[1]) * x + c[2]
    return float(min(max(thr, min_ratio), max_ratio))


def ratio_value(sq_norms: np.ndarray) -> float:
    """s2/s1 of the two best candidates' squared norms; inf if the best fits exactly."""
    s = np.asarray(sq_norms, dtype=float)
    if s.size < 2:
        raise ValueError("the ratio test needs at least 2 candidates (m >= 2)")
    return float(s[1] / s[0]) if s[0] > 0.0 else float("inf")


def success_rate(D: np.ndarray) -> float:
    """Bootstrapped success rate prod(2 Phi(1 / (2 sqrt(d_i))) - 1) (Teunissen 1998).

    D: conditional variances (cycles^2) of the decorrelated ambiguities, e.g.
    ``LambdaResult.D``. It is a lower bound of the integer least-squares success rate.
    """
    d = np.asarray(D, dtype=float)
    if d.ndim != 1 or not np.all(d > 0):
        raise ValueError("D must be a 1-D array of positive conditional variances")
    # 2 Phi(x) - 1 = erf(x / sqrt(2)). math.erf, not scipy.special's: importing scipy.special
    # costs ~0.5 s of CPU per process (issue 22); the two agree to 3 ulp.
    return float(np.prod([math.erf(v) for v in (1.0 / (2.0 * np.sqrt(2.0 * d))).tolist()]))
