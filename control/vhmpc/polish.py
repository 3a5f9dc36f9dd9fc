"""OSQP's solution polishing for StageOSQP (osqp/src/polish.c, 1.x).

After ADMM has converged, guess the active set from the scaled iterate
(lower-active: z - l < -y or l = u; upper-active: u - z < y), solve the
equality-constrained QP on those rows through the reduced KKT system
[[P + delta I, A_r'], [A_r, -delta I]] with iterative refinement against the
unregularized matrix, and keep the polished point only if its residuals are
smaller (OSQP's acceptance rule). The ADMM iterate is then replaced by the
polished one, so a warm start from it starts at the polished point (as OSQP).

Why a sparse direct solve (scipy's SuperLU) and not the stage factorization:
the reduced system has a different row set at every solve and its -delta I
block makes it quasi-definite, not the positive definite block-tridiagonal
matrix the stage recursion factors; polishing is an optional accuracy step
(a few ms at N = 100), not part of the per-iteration cost.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from control.vhmpc.stage import to_sparse

POLISH_SUCCESS, POLISH_FAILED, POLISH_NO_ACTIVE_SET = "polished", "polish failed", "no active set"


def active_set(solver):
    """(-1 lower/equality, +1 upper, 0 inactive) per flat row of the current horizon,
    guessed from the scaled iterate as OSQP does, and the flat maps."""
    N = solver.N
    n = N + 1
    zl, zc, yl, yc = solver.zl[:n], solver.zc[:n], solver.yl[:n], solver.yc[:n]
    lo, up, lc, uc = solver.lo[:n], solver.up[:n], solver.lcs[:n], solver.ucs[:n]
    flags_l = np.where((zl - lo < -yl) | (lo == up), -1.0, np.where(up - zl < yl, 1.0, 0.0))
    flags_c = np.where((zc - lc < -yc) | (lc == uc), -1.0, np.where(uc - zc < yc, 1.0, 0.0))
    P, q, A, l, u, maps = to_sparse(solver.data, N)
    flags = maps.stage_to_y(flags_l, flags_c).astype(int)
    return flags, (P, q, A, l, u, maps)


def polish(solver, sol, delta: float = 1e-6, refine_iter: int = 3):
    """Polished copy of the StageSolution ``sol`` of ``solver`` (its last solve), with
    ``polish_status`` set; unchanged (but for the status) if polishing does not help."""
    if not sol.ok:
        return sol
    flags, (P, q, A, l, u, maps) = active_set(solver)
    act = np.flatnonzero(flags != 0)
    if act.size == 0:
        return replace(sol, polish_status=POLISH_NO_ACTIVE_SET)
    nvar = P.shape[0]
    Ar = A[act]
    b = np.where(flags[act] < 0, l[act], u[act])
    K0 = sp.bmat([[P, Ar.T], [Ar, None]], format="csc")
    reg = sp.diags(np.concatenate([np.full(nvar, delta), np.full(act.size, -delta)]))
    try:
        lu = splu((K0 + reg).tocsc())
    except RuntimeError:  # singular even with the regularization
        return replace(sol, polish_status=POLISH_FAILED)
    rhs = np.concatenate([-q, b])
    w = lu.solve(rhs)
    for _ in range(refine_iter):  # undo the regularization's error
        w += lu.solve(rhs - K0 @ w)
    x = w[:nvar]
    z = A @ x
    y = np.zeros(A.shape[0])
    y[act] = w[nvar:]
    # z in [l, u] and y in its normal cone: y <- y + z; z <- proj(y); y <- y - z
    y += z
    z = np.clip(y, l, u)
    y -= z
    prim = float(np.abs(A @ x - z).max(initial=0.0))
    dual = float(np.abs(P @ x + q + A.T @ y).max(initial=0.0))
    p0, d0 = sol.prim_res, sol.dual_res
    better = (prim < p0 and dual < d0) or (prim < p0 and d0 < 1e-10) or (dual < d0 and p0 < 1e-10)
    if not (np.all(np.isfinite(w)) and better):
        return replace(sol, polish_status=POLISH_FAILED)
    xs = maps.x_to_stage(x)
    yl, yc = maps.y_to_stage(y)
    solver.warm_start(x=xs, y=(yl, yc))  # the ADMM iterate follows, for the next warm start
    obj = float(0.5 * x @ (P @ x) + q @ x)
    return replace(sol, x=xs, yl=yl, yc=yc, obj=obj, prim_res=prim, dual_res=dual, polish_status=POLISH_SUCCESS)
