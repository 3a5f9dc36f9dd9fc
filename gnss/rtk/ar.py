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
    not fixed; a fix's ``P`` is a :class:`FixedCovariance`, ``np.asarray(P)`` the matrix);
    ``C``/``z`` the fixed constraints (C x = z) over the full state; ``n_amb`` DD ambiguities
    tried, ``n_fixed`` constraints fixed; ``ratio`` (a lower bound when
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
    pm: tuple[np.ndarray, np.ndarray] | None = None   # C's rows as (+1 column, -1 column)


class FixedCovariance:
    """The fixed state's covariance P - PC S^-1 PC^T (the conditioning on C x = z), formed
    only as far as it is read: an epoch's solution and validation read its position and
    velocity block, and only GLONASS AR's calibration the whole (n, n) matrix, whose gain
    solve and product were a sixth of the fixing's time. Indexing the leading ``head`` rows
    and columns (``P[:3, :3]``, ``P[3:6, 3:6]``) forms that block alone; anything else, or
    ``np.asarray``, the whole matrix (then kept)."""

    def __init__(self, P: np.ndarray, PC: np.ndarray, S: np.ndarray, head: int = 6) -> None:
        self._P, self._PC, self._S = P, PC, S
        self.shape = P.shape
        self._head_n = min(head, P.shape[0])
        self._head: np.ndarray | None = None
        self._full: np.ndarray | None = None

    def full(self) -> np.ndarray:
        if self._full is None:
            K = np.linalg.solve(self._S, self._PC.T).T
            Pa = self._P - K @ self._PC.T
            self._full = 0.5 * (Pa + Pa.T)
        return self._full

    def __array__(self, dtype=None, copy=None):
        a = self.full()
        return a if dtype is None else a.astype(dtype)

    def _in_head(self, k) -> bool:
        return isinstance(k, slice) and k.step is None and k.stop is not None and \
            0 <= (k.start or 0) and 0 <= k.stop <= self._head_n

    def __getitem__(self, key):
        # The head block, once formed, answers every read of it (the solution's covariance
        # and the validation's then agree to the bit even after the whole was formed).
        if isinstance(key, tuple) and len(key) == 2 and all(map(self._in_head, key)):
            if self._head is None:
                h = self._head_n
                PCh = self._PC[:h]
                B = self._P[:h, :h] - PCh @ np.linalg.solve(self._S, PCh.T)
                self._head = 0.5 * (B + B.T)
            return self._head[key]
        return self.full()[key]


def dd_ambiguity_map(cols: np.ndarray, group: np.ndarray, el: np.ndarray, nx: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    """T (m, nx) mapping the state to DD ambiguities of eligible SD ambiguities at state
    columns ``cols`` with group ids ``group`` and elevations ``el``; also the elevation of
    each DD's non-reference satellite (for partial-fixing priority)."""
    plus, minus, e = dd_ambiguity_pairs(cols, group, el)
    T = np.zeros((len(plus), nx))
    k = np.arange(len(plus))
    T[k, plus] = 1.0
    T[k, minus] = -1.0
    return T, e


def dd_ambiguity_pairs(cols: np.ndarray, group: np.ndarray, el: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rows of :func:`dd_ambiguity_map`'s T as (state column of the +1, of the -1,
    elevation of the non-reference satellite), what :func:`resolve_state` takes as ``pm``."""
    n = len(group)
    if n == 0:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    group = np.asarray(group)
    pos = np.arange(n)
    # Reference of each group: its highest elevation, the first of equal ones (argmax).
    by_el = np.lexsort((pos, -np.asarray(el, float), group))
    head = np.ones(n, bool)
    head[1:] = group[by_el[1:]] != group[by_el[:-1]]
    ref_of = np.full(int(group.max()) + 1, -1)
    ref_of[group[by_el[head]]] = by_el[head]
    # DD rows: groups ascending, satellites in row order, references and lone rows left out.
    counts = np.bincount(group)
    keep = (counts[group] >= 2) & (ref_of[group] != pos)
    ii = pos[np.lexsort((pos, group))]
    ii = ii[keep[ii]]
    if len(ii) == 0:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    return np.asarray(cols)[ii], np.asarray(cols)[ref_of[group[ii]]], el[ii]


def _plus_minus(A: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(column of the +1, column of the -1) of each row when every row of ``A`` is one +1,
    one -1 and zeros (a DD of two SD ambiguities), else None. Products with such rows are
    then differences of two entries, bit for bit what the matrix products give (each sum has
    two non-zero terms, both exact), at a fraction of their cost."""
    if A.size == 0:
        return None
    ip, im = A.argmax(axis=1), A.argmin(axis=1)
    rows = np.arange(A.shape[0])
    if not (np.all(A[rows, ip] == 1.0) and np.all(A[rows, im] == -1.0)
            and np.count_nonzero(A) == 2 * A.shape[0]):
        return None
    return ip, im


def _selection(Z: np.ndarray) -> np.ndarray | None:
    """Row of the single 1 in each column of the integer matrix ``Z`` when every column is a
    column of the identity (the fix is a subset of the DDs), else None."""
    p = Z.shape[1]
    if p == 0 or np.count_nonzero(Z) != p:
        return None
    r = Z.argmax(axis=0)
    return r if np.all(Z[r, np.arange(p)] == 1) else None


def resolve_state(x: np.ndarray, P: np.ndarray, T: np.ndarray, priority: np.ndarray,
                  ratio: float, adaptive: bool, min_fixed: int, min_success: float,
                  partial: bool, offset: np.ndarray | None = None,
                  pm: tuple[np.ndarray, np.ndarray] | None = None) -> ArOutcome:
    """Resolve the DD ambiguities T x of the state (x, P) and condition the state on them.
    ``offset`` [cycles] (one per row of T): known non-integer parts, T x - offset is integer
    (GLONASS inter-channel biases); the constraints then hold T x at integer + offset.
    ``pm``: the columns of each row's +1 and -1 when T is known to be DD rows
    (:func:`dd_ambiguity_pairs`); else they are looked for in T."""
    m = T.shape[0]
    empty = ArOutcome(False, x, P, np.zeros((0, x.size)), np.zeros(0), m, 0, 0.0, 0.0, "")
    if m < min_fixed:
        empty.reason = f"{m} DD ambiguities eligible, fewer than {min_fixed}"
        return empty
    off = np.zeros(m) if offset is None else np.asarray(offset, float)
    pm_t = pm if pm is not None else _plus_minus(T)
    if pm_t is not None:
        ip, im = pm_t
        TP = P[ip] - P[im]
        b = (x[ip] - x[im]) - off
        Qb = TP[:, ip] - TP[:, im]
    else:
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
    sel = _selection(fr.Z_fixed) if pm_t is not None else None
    if sel is not None:
        # A subset of the DDs: C's rows are T's (the products with the one 1 per column are
        # exact), and so are their +1/-1 columns.
        C = T[sel]
        z = fr.z_fixed.astype(float) + off[sel]
        pm = (pm_t[0][sel], pm_t[1][sel])
    else:
        C = fr.Z_fixed.T.astype(float) @ T
        z = fr.z_fixed.astype(float) + fr.Z_fixed.T.astype(float) @ off
        pm = _plus_minus(C)
    if pm is not None:
        ip, im = pm
        # C order, as P @ C.T gives it: OpenBLAS's gemv sums in another order for a
        # column-major PC on some CPUs (AVX-512 kernels), so the fixed state would differ from
        # the matrix form's by an ulp on those machines only.
        PC = np.subtract(P[:, ip], P[:, im], order="C")
        S = PC[ip] - PC[im]
        Cx = x[ip] - x[im]
    else:
        PC = P @ C.T
        S = C @ PC
        Cx = C @ x
    xa = x + PC @ np.linalg.solve(S, z - Cx)
    return ArOutcome(True, xa, FixedCovariance(P, PC, S), C, z, m, fr.n_fixed, float(fr.ratio),
                     float(fr.success_rate), "", bool(getattr(fr, "ratio_is_lower_bound", False)),
                     pm)
