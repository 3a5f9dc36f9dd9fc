"""Integer ambiguity resolution of the RTK filter's double-differenced ambiguities.

The SD ambiguity states are turned into DD ambiguities per group (reference = the highest
eligible satellite), resolved by :func:`gnss.ambiguity.resolve` (LAMBDA, ratio test,
success-rate gate, partial fixing), and the fixed integer constraints C x = z (C = Z_fixed^T T)
are imposed on the whole state by conditioning: x_a = x + P C^T (C P C^T)^-1 (z - C x).
The same C, z serve fix-and-hold as pseudo-measurements.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gnss.ambiguity import resolve


@dataclass
class ArOutcome:
    """``fixed``: a validated fix; ``x``/``P`` the fixed state and covariance (float ones when
    not fixed); ``C``/``z`` the fixed constraints (C x = z) over the full state; ``n_amb``
    DD ambiguities tried, ``n_fixed`` constraints fixed; ``ratio`` (a lower bound when
    ``ratio_is_lower_bound``: the rival was not searched exactly); ``reason`` if not fixed."""

    fixed: bool
    x: np.ndarray
    P: np.ndarray
    C: np.ndarray
    z: np.ndarray
    n_amb: int
    n_fixed: int
    ratio: float
    success_rate: float
    reason: str
    ratio_is_lower_bound: bool = False


def dd_ambiguity_map(cols: np.ndarray, group: np.ndarray, el: np.ndarray, nx: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    """T (m, nx) mapping the state to DD ambiguities of eligible SD ambiguities at state
    columns ``cols`` with group ids ``group`` and elevations ``el``; also the elevation of
    each DD's non-reference satellite (for partial-fixing priority)."""
    ii, rr = [], []
    for g in np.unique(group):
        idx = np.flatnonzero(group == g)
        if len(idx) < 2:
            continue
        r = idx[np.argmax(el[idx])]
        idx = idx[idx != r]
        ii.append(idx)
        rr.append(np.full(len(idx), r))
    if not ii:
        return np.zeros((0, nx)), np.zeros(0)
    ii, rr = np.concatenate(ii), np.concatenate(rr)
    T = np.zeros((len(ii), nx))
    k = np.arange(len(ii))
    T[k, cols[ii]] = 1.0
    T[k, cols[rr]] = -1.0
    return T, el[ii]


def resolve_state(x: np.ndarray, P: np.ndarray, T: np.ndarray, priority: np.ndarray,
                  ratio: float, adaptive: bool, min_fixed: int, min_success: float,
                  partial: bool, offset: np.ndarray | None = None) -> ArOutcome:
    """Resolve the DD ambiguities T x of the state (x, P) and condition the state on them.
    ``offset`` [cycles] (one per row of T): known non-integer parts, T x - offset is integer
    (GLONASS inter-channel biases); the constraints then hold T x at integer + offset."""
    m = T.shape[0]
    empty = ArOutcome(False, x, P, np.zeros((0, x.size)), np.zeros(0), m, 0, 0.0, 0.0, "")
    if m < min_fixed:
        empty.reason = f"{m} DD ambiguities eligible, fewer than {min_fixed}"
        return empty
    off = np.zeros(m) if offset is None else np.asarray(offset, float)
    b = T @ x - off
    Qb = T @ P @ T.T
    Qb = 0.5 * (Qb + Qb.T)
    try:
        fr = resolve(b, Qb, ratio=ratio, adaptive=adaptive,
                     min_fixed=min_fixed if partial else m, min_success=min_success,
                     priority=priority if partial else None)
    except ValueError as e:
        empty.reason = f"LAMBDA: {e}"
        return empty
    if not fr.fixed:
        empty.ratio = float(fr.ratio) if np.isfinite(fr.ratio) else 0.0
        empty.success_rate = float(fr.success_rate) if np.isfinite(fr.success_rate) else 0.0
        empty.reason = fr.reason
        return empty
    C = fr.Z_fixed.T.astype(float) @ T
    z = fr.z_fixed.astype(float) + fr.Z_fixed.T.astype(float) @ off
    PC = P @ C.T
    S = C @ PC
    K = np.linalg.solve(S, PC.T).T
    xa = x + K @ (z - C @ x)
    Pa = P - K @ PC.T
    return ArOutcome(True, xa, 0.5 * (Pa + Pa.T), C, z, m, fr.n_fixed, float(fr.ratio),
                     float(fr.success_rate), "", bool(getattr(fr, "ratio_is_lower_bound", False)))
