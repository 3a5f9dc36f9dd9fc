"""Full and partial integer ambiguity resolution with validation (what the RTK filter calls).

Partial ambiguity resolution (PAR) drops ambiguities, weakest first, until the remaining set
passes the bootstrapped success-rate gate and the ratio test, or fewer than ``min_fixed``
remain. Two orders:

* ``priority=None``: drop in the decorrelated space (Teunissen/Verhagen PAR, as in cssrlib's
  ``parsearch`` and the LAMBDA 3.0 toolbox). After the Z-reduction the conditional variances
  D are roughly decreasing with index, so z_0, z_1, ... are the weakest; dropping a leading
  block keeps the factorization exact (the LtDL of Qz[k:, k:] is L[k:, k:], D[k:]), so no
  re-decorrelation is needed. The fix is then a set of integer combinations Z_fixed^T a.
* ``priority`` given (e.g. satellite elevation per ambiguity): drop original ambiguities in
  increasing priority (lowest elevation first, as RTKLIB demo5 does) and re-run LAMBDA on the
  rest; the fixed set is then a subset of the original ambiguities.

In both cases the result carries the ambiguities conditioned on the fix (integers where fully
determined) and their conditional covariance, for feeding back into the filter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gnss.ambiguity.lambda_ import (Decorrelation, check_inputs, decorrelate,
                                    search_decorrelated, start_radius)
from gnss.ambiguity.validate import ratio_threshold, success_rate


# Node budget for the exact second-best search after a pass (~1-2 ms here).
_EXACT_RATIO_LOOPS = 100_000


@dataclass(frozen=True)
class FixResult:
    """Outcome of :func:`resolve`. Ambiguities in cycles, covariances in cycles^2.

    fixed: validation passed for some subset of >= min_fixed ambiguities.
    a_fixed: (n,) ambiguities conditioned on the fix; integers where ``mask``; equals the float
        input if not fixed.
    Q_fixed: (n, n) covariance of ``a_fixed`` (zero rows/columns where ``mask``); Q if not fixed.
    mask: (n,) bool, original ambiguities fully determined (integer) by the fix.
    Z_fixed: (n, p) int64 and z_fixed: (p,) int64, the p fixed integer constraints
        Z_fixed^T a = z_fixed (columns of the identity when a subset of the original is fixed).
    n_fixed: p. ratio, threshold: s2/s1 and the threshold it was tested against, for the
        accepted subset (for the full set if nothing passed). success_rate: bootstrapped P_s
        of the same set. reason: "" if fixed, else why not. n_tried: subsets searched.
    ratio_is_lower_bound: validation searches the second-best candidate only inside
        threshold * s1 (all the test needs, and far cheaper than the exact second best when
        the fix is strong). After a pass the exact ratio is computed on a small node budget;
        if that runs out, ``ratio`` is the threshold, a lower bound, and this flag is set.
    """

    fixed: bool
    a_fixed: np.ndarray
    Q_fixed: np.ndarray
    mask: np.ndarray
    Z_fixed: np.ndarray
    z_fixed: np.ndarray
    n_fixed: int
    ratio: float
    threshold: float
    success_rate: float
    reason: str
    n_tried: int
    ratio_is_lower_bound: bool = False


@dataclass(frozen=True)
class _Attempt:
    """One candidate set: constraints Zs^T a = back(c) for the integer solution c of the
    decorrelated sub-problem (dec, zf)."""

    Zs: np.ndarray
    dec: Decorrelation
    zf: np.ndarray
    back: object


def _condition(a, Q, Zs, zfix):
    """Float ambiguities and covariance conditioned on Zs^T a = zfix (least squares)."""
    QZ = Q @ Zs
    Qzz = Zs.T @ QZ
    K = np.linalg.solve(Qzz, QZ.T).T  # Q Zs Qzz^-1
    a_c = a - K @ (Zs.T @ a - zfix)
    Q_c = Q - K @ QZ.T
    Q_c = 0.5 * (Q_c + Q_c.T)
    # Fully determined ambiguities: conditional variance at rounding level of the float one.
    mask = np.diag(Q_c) <= 1e-6 * np.diag(Q)
    a_c[mask] = np.rint(a_c[mask])
    Q_c[mask, :] = 0.0
    Q_c[:, mask] = 0.0
    return a_c, Q_c, mask


def _validate(att, ratio, adaptive, min_success, maxloop):
    """(passed, c, ratio, threshold, P_s, ratio_is_bound, reason) for one attempt."""
    p = att.Zs.shape[1]
    ps = success_rate(att.dec.D)
    thr = ratio_threshold(p, ratio, adaptive)
    if ps < min_success:
        return (False, None, np.nan, thr, ps, False,
                f"success rate {ps:.6f} < {min_success} with {p} ambiguities")
    c1, s1, st = search_decorrelated(att.dec, att.zf, 1, maxloop)
    r2 = None   # the start radius of the two 2-best searches below (one evaluation)
    if st == "ok":
        # Any rival inside thr * s1 makes the test fail; none inside means ratio >= thr.
        cap = thr * s1[0] * (1.0 + 1e-9) + 1e-12
        r2 = start_radius(att.dec, att.zf, 2)
        c2, s2, st = search_decorrelated(att.dec, att.zf, 2, maxloop, radius=cap, start=r2)
    if st != "ok":
        return False, None, np.nan, thr, ps, False, f"{st} with {p} ambiguities"
    if s1[0] == 0.0:
        r, bound = np.inf, False
    elif np.isfinite(s2[1]):
        r, bound = float(s2[1] / s2[0]), False
    else:
        # Passed. The exact ratio is wanted for logs; it is cheap unless the fix is very
        # strong (second best far away), so try it on a small budget and else keep the bound.
        c2, s2, st = search_decorrelated(att.dec, att.zf, 2, min(maxloop, _EXACT_RATIO_LOOPS),
                                         start=r2)
        if st == "ok":
            r, bound = float(s2[1] / s2[0]), False
        else:
            r, bound = float(thr), True
    if not bound and r < thr:
        return False, None, r, thr, ps, False, f"ratio {r:.3f} < {thr:.3f} with {p} ambiguities"
    return True, c1[0], r, thr, ps, bound, ""


def resolve(a_float, Q, ratio: float = 3.0, adaptive: bool = False, min_fixed: int = 4,
            min_success: float = 0.999, priority=None,
            maxloop: int = 10_000_000) -> FixResult:
    """Resolve, validate and if needed partially resolve float ambiguities.

    a_float: (n,) float ambiguities (cycles); Q: (n, n) covariance (cycles^2).
    ratio: ratio-test threshold (nominal one if ``adaptive``; see :func:`ratio_threshold`).
    min_fixed: smallest number of ambiguities (or z-combinations) worth fixing.
    min_success: minimum bootstrapped success rate of the fixed set (0 disables the gate).
    priority: optional (n,) weights, e.g. elevation (deg); lowest dropped first.
    maxloop: search node budget per subset; a subset whose search exceeds it is not fixed.
    Raises ValueError on bad input (see :func:`gnss.ambiguity.lambda_search`).
    """
    a, Qs = check_inputs(a_float, Q)
    n = a.size
    if int(min_fixed) != min_fixed or min_fixed < 1:
        raise ValueError(f"min_fixed must be a positive integer, got {min_fixed!r}")
    if not 0.0 <= min_success <= 1.0:
        raise ValueError(f"min_success must be in [0, 1], got {min_success!r}")
    ratio_threshold(1, ratio, adaptive)  # validates ratio
    if priority is not None:
        pr = np.asarray(priority, dtype=float)
        if pr.shape != (n,) or not np.all(np.isfinite(pr)):
            raise ValueError(f"priority must be a finite array of shape ({n},), got {pr.shape}")
        attempts = _attempts_priority(a, Qs, pr, min_fixed)
    else:
        attempts = _attempts_decorrelated(a, Qs, min_fixed)

    first = None
    last_reason = f"only {n} ambiguities, fewer than min_fixed = {min_fixed}"
    tried = 0
    for att in attempts:
        tried += 1
        ok, c, r, thr, ps, bound, why = _validate(att, ratio, adaptive, min_success, maxloop)
        if first is None:
            first = (r, thr, ps, why)
        if ok:
            p = att.Zs.shape[1]
            zfix = att.back(c)
            if p == n and np.array_equal(att.Zs, np.eye(n, dtype=np.int64)):
                a_c, Q_c, mask = zfix.astype(float), np.zeros((n, n)), np.ones(n, bool)
            else:
                a_c, Q_c, mask = _condition(a, Qs, att.Zs.astype(float), zfix.astype(float))
            return FixResult(True, a_c, Q_c, mask, att.Zs, zfix, p, r, thr, ps, "", tried, bound)
        last_reason = why
    r, thr, ps, why = first if first is not None else (np.nan, np.nan, np.nan, last_reason)
    reason = why if tried <= 1 else (
        f"no subset of {min_fixed}..{n} passed; full set: {why}; smallest: {last_reason}")
    return FixResult(False, a.copy(), Qs.copy(), np.zeros(n, bool), np.zeros((n, 0), np.int64),
                     np.zeros(0, np.int64), 0, r, thr, ps, reason, tried)


def _attempts_decorrelated(a, Q, min_fixed):
    """Attempts dropping leading decorrelated ambiguities (largest conditional variance)."""
    n = a.size
    if n < min_fixed:
        return
    dec = decorrelate(Q)
    a0 = np.floor(a + 0.5).astype(np.int64)
    zf = dec.Z.T.astype(float) @ (a - a0)
    z0 = dec.Z.T @ a0
    Zinv_T = dec.Zinv.T
    # Full set: reported in the original space, exact integers, no conditioning needed.
    yield _Attempt(np.eye(n, dtype=np.int64), dec, zf, lambda c: Zinv_T @ c + a0)
    for k in range(1, n - min_fixed + 1):
        sub = Decorrelation(dec.Z[:, k:], np.ascontiguousarray(dec.L[k:, k:]), dec.D[k:].copy())
        yield _Attempt(dec.Z[:, k:], sub, zf[k:], lambda c, k=k: c + z0[k:])


def _attempts_priority(a, Q, priority, min_fixed):
    """Attempts on subsets of the original ambiguities, lowest priority dropped first."""
    n = a.size
    order = np.argsort(priority, kind="stable")
    eye = np.eye(n, dtype=np.int64)
    for k in range(0, n - min_fixed + 1):
        keep = np.sort(order[k:])
        dec = decorrelate(Q[np.ix_(keep, keep)])
        a0 = np.floor(a[keep] + 0.5).astype(np.int64)
        zf = dec.Z.T.astype(float) @ (a[keep] - a0)
        Zinv_T = dec.Zinv.T
        yield _Attempt(eye[:, keep], dec, zf, lambda c, Zi=Zinv_T, a0=a0: Zi @ c + a0)
