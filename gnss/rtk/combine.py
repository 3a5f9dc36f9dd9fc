"""Forward and backward RTK solutions of the same epochs combined, as RTKLIB's combined
solution type (postpos.c combres/valcomb, rtkcmn.c smoother).

Per epoch: a direction without a solution gives way to the other; of two of different
quality the better is taken as it is (a fix over a float: the backward run has fixed the
first minutes of a log, which the forward run spends converging, and the forward one the
minutes after an outage near its end); two of the same quality are combined by the
two-filter smoother, x = Q (Qf^-1 xf + Qb^-1 xb), Q = (Qf^-1 + Qb^-1)^-1. Two fixes that
differ by more than 4 sigma on an ECEF axis (RTKLIB's test) and more than VALID_MIN_M are
not both right: the combination is float, with the reason. Single-point solutions (the rover's code position
when no differential solution was possible) are the same computation both ways, not two
estimates, so the forward one is kept rather than averaged with itself.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from gnss.solution.model import Q_FIX, Q_FLOAT, Solution

VALID_SIGMA = 4.0   # RTKLIB valcomb: |xf - xb| <= 4 sqrt(var_f + var_b) per ECEF axis
# ... and, unlike RTKLIB, a floor [m]: a held fix's formal sigma is a fraction of a millimetre
# (the hold constraints), and a static run's forward and backward fixes of geofis-ppk, both
# right, differ by 1-2 cm: beyond 4 sigma on 553 of 964 epochs. RTKLIB leaves the test out
# in static mode for that; a floor keeps it in every mode. Wrong integers move a fix by a
# combination of wavelengths, decimetres on these baselines.
VALID_MIN_M = 0.05


def _rank(status: int) -> int:
    """Lower is better (RTKLIB's Q codes, 1 fix .. 5 single), no solution last."""
    return status if status else 99


def smoothed(xf: np.ndarray, Qf: np.ndarray, xb: np.ndarray, Qb: np.ndarray):
    """(x, Q) of two independent estimates (n,) with covariances (n, n), or None when a
    covariance is not positive definite (or not finite)."""
    try:
        if not (np.all(np.isfinite(Qf)) and np.all(np.isfinite(Qb))):
            return None
        iF, iB = np.linalg.inv(Qf), np.linalg.inv(Qb)
        Q = np.linalg.inv(iF + iB)
        np.linalg.cholesky(Q)
    except np.linalg.LinAlgError:
        return None
    return Q @ (iF @ xf + iB @ xb), Q


def fixes_agree(f: Solution, b: Solution) -> str:
    """'' when two fixed positions agree within VALID_SIGMA sigma on each ECEF axis or within
    VALID_MIN_M, else why not."""
    d = f.pos - b.pos
    var = np.diag(f.cov) + np.diag(b.cov)
    dist = float(np.linalg.norm(d))
    if dist <= VALID_MIN_M or not (d * d > VALID_SIGMA ** 2 * var).any():
        return ""
    return (f"combined: the forward and backward fixes differ by {dist:.3f} m, beyond "
            f"{VALID_SIGMA:g} sigma (one of them fixed wrong integers): float")


def combine_one(f: Solution, b: Solution) -> Solution:
    """One epoch's combined solution of its forward ``f`` and backward ``b`` solutions."""
    if not b.ok:
        return f
    if not f.ok:
        return b
    if f.status != b.status:
        return f if _rank(f.status) < _rank(b.status) else b
    if f.status not in (Q_FIX, Q_FLOAT):
        return f
    r = smoothed(f.pos, f.cov, b.pos, b.cov)
    if r is None:
        return f
    x, Q = r
    out = replace(f, pos=x, cov=Q, time=f.time + 0.5 * (b.time - f.time),
                  ratio=min(f.ratio, b.ratio))
    if f.status == Q_FIX:
        why = fixes_agree(f, b)
        if why:
            out = replace(out, status=Q_FLOAT, reason=why)
    if f.vel is not None and b.vel is not None and f.vel_cov is not None and \
            b.vel_cov is not None:
        v = smoothed(f.vel, f.vel_cov, b.vel, b.vel_cov)
        if v is not None:
            out = replace(out, vel=v[0], vel_cov=v[1])
    return out


def combine(forward: list[Solution], backward: list[Solution]) -> list[Solution]:
    """The combined solutions of two runs over the same rover epochs (same order)."""
    if len(forward) != len(backward):
        raise ValueError(f"combine: {len(forward)} forward and {len(backward)} backward "
                         "solutions (expected one of each per epoch)")
    return [combine_one(f, b) for f, b in zip(forward, backward)]
