"""Scaling and ordering of the stage QP for StageOSQP: OSQP's modified Ruiz
equilibration done stage-wise (with a separate terminal-role scaling), OSQP's
per-row rho rule, and the in-stage variable order that groups decoupled
subsystems."""
from __future__ import annotations

import numpy as np

from control.vhmpc import kernels as kn
from control.vhmpc.stage import StageData

RHO_MIN, RHO_MAX, RHO_EQ_OVER_RHO_INEQ, RHO_TOL = 1e-6, 1e6, 1e3, 1e-4
MIN_SCALING, MAX_SCALING = 1e-4, 1e4


def _limit(v):
    v = np.where(v < MIN_SCALING, 1.0, v)
    return np.minimum(v, MAX_SCALING)


def ruiz(d: StageData, iters: int):
    """OSQP's modified Ruiz equilibration of the N_max problem, stage-wise.

    Returns (D (K,nv) interior-role and Dt (K,nv) terminal-role variable
    scalings, El (K,m) interior and Elt (K,m) terminal local rows, Ec (K,nc)
    coupling rows, cost scaling c). The terminal role of every stage gets its
    own column scaling (its cost, e.g. a Riccati matrix, differs from the stage
    cost), computed alongside as extra columns. The scaling is fixed once for
    every horizon, so that a horizon change does not change the scaled stages
    already factored (any positive diagonal scaling is a valid preconditioner).
    """
    K, nv, m, nc = d.K, d.nv, d.m, d.nc
    Nm = K - 1
    D, Dt = np.ones((K, nv)), np.ones((K, nv))
    El, Elt, Ec, c = np.ones((K, m)), np.ones((K, m)), np.ones((K, nc)), 1.0
    real = np.ones((K, nv), bool)
    real[Nm] = d.tmask

    def norms(D, Dt, El, Elt, Ec, c):
        Dn = D.copy()
        Dn[Nm] = Dt[Nm]  # stage N_max plays the terminal role in the N_max problem
        Ps = c * np.abs(d.P) * Dn[:, :, None] * Dn[:, None, :]
        Ps[Nm] = c * np.abs(d.Pt[Nm]) * Dt[Nm][:, None] * Dt[Nm][None, :]
        Pts = c * np.abs(d.Pt) * Dt[:, :, None] * Dt[:, None, :]
        Cs = np.abs(d.C) * El[:, :, None] * Dn[:, None, :]
        Cts = np.abs(d.Ct) * Elt[:, :, None] * Dt[:, None, :]
        Es = np.abs(d.E) * Ec[:, :, None] * Dn[:, None, :]
        Ets = np.abs(d.E) * Ec[:, :, None] * Dt[:, None, :]
        Fs = np.zeros_like(Es)
        Fs[1:] = np.abs(d.F[1:]) * Ec[1:, :, None] * Dn[:-1, None, :]
        col = np.maximum(np.maximum(Ps.max(axis=1), Cs.max(axis=1)), Es.max(axis=1))
        col[:-1] = np.maximum(col[:-1], Fs[1:].max(axis=1))
        colt = np.maximum(np.maximum(Pts.max(axis=1), Cts.max(axis=1)), Ets.max(axis=1))
        col[Nm] = colt[Nm]
        rowl = Cs.max(axis=2)
        rowl[Nm] = 1.0  # the interior rows of stage N_max are not in the N_max problem
        rowt = Cts.max(axis=2)
        rowc = np.maximum(Es.max(axis=2), Fs.max(axis=2))
        return Ps, col, colt, rowl, rowt, rowc

    for _ in range(iters):
        _, col, colt, rowl, rowt, rowc = norms(D, Dt, El, Elt, Ec, c)
        D *= 1.0 / np.sqrt(_limit(col))
        Dt *= 1.0 / np.sqrt(_limit(colt))
        El *= 1.0 / np.sqrt(_limit(rowl))
        Elt *= 1.0 / np.sqrt(_limit(rowt))
        Ec *= 1.0 / np.sqrt(_limit(rowc))
        Ps = norms(D, Dt, El, Elt, Ec, c)[0]
        Dn = D.copy()
        Dn[Nm] = Dt[Nm]
        qn = d.q.copy()
        qn[Nm] = d.qt[Nm]
        cn = _limit(np.array([Ps.max(axis=1)[real].mean()]))[0]
        qi = _limit(np.array([np.abs(c * Dn * qn)[real].max(initial=0.0)]))[0]
        ct = _limit(np.array([max(cn, qi)]))[0]
        c *= 1.0 / ct
    D[Nm] = Dt[Nm]
    return D, Dt, El, Elt, Ec, c


def rho_vector(lo, up, rho):
    """OSQP's per-row step sizes: loose rows RHO_MIN, equalities 1e3 rho."""
    r = np.full(lo.shape, rho)
    r[(up - lo) < RHO_TOL] = RHO_EQ_OVER_RHO_INEQ * rho
    r[(lo <= -kn.INF_BOUND) & (up >= kn.INF_BOUND)] = RHO_MIN
    return r


def stage_ordering(d: StageData) -> np.ndarray:
    """In-stage variable order grouping the decoupled subsystems (connected components
    of the stage graph: cost, rows and the coupling to the next stage), so that the
    factors are block diagonal within a stage and their profile is tight."""
    from scipy.sparse.csgraph import connected_components

    nz = lambda a: (a != 0).any(axis=0)
    adj = nz(d.P)  # the terminal cost (e.g. a Riccati matrix) is left out: its factor is solved dense
    for M in (d.C, d.Ct, d.E, d.F):
        S = nz(M).astype(int)
        adj |= (S.T @ S) > 0
    O = (nz(d.F).astype(int).T @ nz(d.E).astype(int)) > 0  # stage k var a -- stage k+1 var b
    adj |= O | O.T
    _, lab = connected_components(adj, directed=False)
    first = {c: i for i, c in reversed(list(enumerate(lab)))}
    return np.array(sorted(range(d.nv), key=lambda i: (first[lab[i]], i)), dtype=np.int64)


def _permute(d: StageData, perm) -> StageData:
    """Reorder the in-stage variables: new variable i is old variable perm[i]."""
    p = perm
    out = d.copy()
    out.P, out.Pt = d.P[:, p][:, :, p], d.Pt[:, p][:, :, p]
    out.q, out.qt = d.q[:, p], d.qt[:, p]
    out.C, out.Ct, out.E, out.F = d.C[:, :, p], d.Ct[:, :, p], d.E[:, :, p], d.F[:, :, p]
    out.tmask = d.tmask[p]
    return out
