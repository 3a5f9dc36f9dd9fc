"""The whole OSQP solve loop of StageOSQP in compiled code: iterations, the
unscaled residuals and termination test, the infeasibility certificates, the
time limit and the adaptive-rho decision, all in the transposed (entry, stage)
layout of ``sweeps``.

Why: with the loop in Python every check interval cost five numba dispatches
with ~40 arguments each and a stage-by-stage residual pass (~50 us at N = 100,
two iterations' worth), so checks had to be rare (OSQP's 25) and every solve
ran up to 24 iterations past convergence. Here a check costs a few
stage-vectorized products, so the solver can check every few iterations.
Python is re-entered only when the adaptive rule asks for a new rho (the
factorization is redone there) and at the end.

Semantics are OSQP 1.1.3's, as ``StageOSQP`` documents (same order of tests:
convergence, primal then dual infeasibility, time limit, adaptive rho).
"""
from __future__ import annotations

import time

import numpy as np
from numba import njit, objmode

from control.vhmpc.kernels import INF_BOUND, _LA
from control.vhmpc.sweeps import _a_t, _at_t, _spmv, _tr, steps_t

# return codes of ``run``
SOLVED, PRIMAL_INF, DUAL_INF, TIME_LIMIT, MAX_ITER, NEW_RHO = 0, 1, 2, 3, 4, 5


@njit(cache=True)
def _now():
    with objmode(t="float64"):
        t = time.perf_counter()
    return t


@njit(cache=True)
def bound_parts(loT, upT, n, loF, upF, hasL, hasU):
    """Finite parts of [lo, up] (0 where infinite) and 0/1 masks of the finite sides, so that
    OSQP's polar projection and support function are branch-free:
    polar(v) = hasU max(v, 0) + hasL min(v, 0), support(v) = upF max(v, 0) + loF min(v, 0)."""
    for i in range(loT.shape[0]):
        for k in range(n):
            fl, fu = loT[i, k] > -INF_BOUND, upT[i, k] < INF_BOUND
            hasL[i, k], hasU[i, k] = 1.0 if fl else 0.0, 1.0 if fu else 0.0
            loF[i, k], upF[i, k] = loT[i, k] if fl else 0.0, upT[i, k] if fu else 0.0


@njit(cache=True, fastmath=_LA, inline="always")
def _rows_res(ax, z, y, loF, upF, Ei, n, acc, scaled):
    """Row part of the residuals: acc = [pr, |Ax|, |z|, support, spr, s|Ax|, s|z|] (maxima; sum),
    the scaled (s...) maxima only if ``scaled``."""
    pr, nax, nz, sup = acc[0], acc[1], acc[2], acc[3]
    for i in range(ax.shape[0]):
        for k in range(n):
            e = Ei[i, k]
            pr = max(pr, abs(e * (ax[i, k] - z[i, k])))
            nax = max(nax, abs(e * ax[i, k]))
            nz = max(nz, abs(e * z[i, k]))
            v = y[i, k]
            sup += upF[i, k] * max(v, 0.0) + loF[i, k] * min(v, 0.0)
    acc[0], acc[1], acc[2], acc[3] = pr, nax, nz, sup
    if scaled:
        spr, sax, sz = acc[4], acc[5], acc[6]
        for i in range(ax.shape[0]):
            for k in range(n):
                spr = max(spr, abs(ax[i, k] - z[i, k]))
                sax = max(sax, abs(ax[i, k]))
                sz = max(sz, abs(z[i, k]))
        acc[4], acc[5], acc[6] = spr, sax, sz


@njit(cache=True, fastmath=_LA)
def residuals_t(N, cscale, PT, Ppi, Ppj, qT, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj,
                loF, upF, lcF, ucF, DiT, EliT, EciT, xT, zlT, zcT, ylT, ycT, axl, axc, px, aty, out,
                prim_tol, scaled):
    """kernels.residuals in the transposed layout (same 12 entries of ``out``); bounds as
    ``bound_parts``, DiT = 1 / (D c), EliT/EciT = 1 / E (reciprocal scalings).

    Shortcut for the termination test: if the primal residual exceeds
    prim_tol(max|Ax|, max|z|) = prim_tol[0] + prim_tol[1] max(...) (a 2-vector) the dual
    part is skipped (out[3] = inf); the scaled ratios out[9:11] (adaptive rho) are only
    computed if ``scaled``. Returns False if the dual part was skipped."""
    n = N + 1
    _a_t(N, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj, xT, axl, axc)
    acc = np.zeros(7)
    _rows_res(axl, zlT, ylT, loF, upF, EliT, n, acc, scaled)
    _rows_res(axc, zcT, ycT, lcF, ucF, EciT, n, acc, scaled)
    out[0], out[1], out[2] = acc[0], acc[1], acc[2]
    if not scaled and acc[0] > prim_tol[0] + prim_tol[1] * max(acc[1], acc[2]):
        out[3] = np.inf
        return False
    px[:, :n] = 0.0
    _spmv(px, PT, Ppi, Ppj, xT, n, 1.0)
    _at_t(N, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj, ylT, ycT, aty)
    dr = npx = naty = nq = 0.0
    sdr = spx = saty = sq = 0.0
    xpx = qx = 0.0
    for a in range(xT.shape[0]):
        for k in range(n):
            di = DiT[a, k]
            g = px[a, k] + qT[a, k] + aty[a, k]
            dr = max(dr, abs(di * g))
            npx = max(npx, abs(di * px[a, k]))
            naty = max(naty, abs(di * aty[a, k]))
            nq = max(nq, abs(di * qT[a, k]))
            xpx += xT[a, k] * px[a, k]
            qx += qT[a, k] * xT[a, k]
    if scaled:
        for a in range(xT.shape[0]):
            for k in range(n):
                sdr = max(sdr, abs(px[a, k] + qT[a, k] + aty[a, k]))
                spx = max(spx, abs(px[a, k]))
                saty = max(saty, abs(aty[a, k]))
                sq = max(sq, abs(qT[a, k]))
    ic = 1.0 / cscale
    out[3], out[4], out[5], out[6] = dr, npx, naty, nq
    # duality gap of OSQP 1.x: x'Px + q'x + support of [l, u] at y (unscaled)
    out[7] = (xpx + qx + acc[3]) * ic
    out[8] = max(abs(xpx), max(abs(qx), abs(acc[3]))) * ic
    out[9] = acc[4] / (max(acc[5], acc[6]) + 1e-30)
    out[10] = sdr / (max(spx, max(saty, sq)) + 1e-30)
    out[11] = (0.5 * xpx + qx) * ic
    return True


@njit(cache=True)
def converged(info, eps_abs, eps_rel, check_gap):
    ok = info[0] <= eps_abs + eps_rel * max(info[1], info[2]) and \
        info[3] <= eps_abs + eps_rel * max(info[4], max(info[5], info[6]))
    if ok and check_gap:
        ok = abs(info[7]) <= eps_abs + eps_rel * info[8]
    return ok


@njit(cache=True, fastmath=_LA, inline="always")
def _polar_rows(y, yp, Es, loF, upF, hasL, hasU, dy, n):
    """dy = polar(y - yp); returns (max |E (y - yp)|, support(dy))."""
    nd = lhs = 0.0
    for i in range(y.shape[0]):
        for k in range(n):
            v = y[i, k] - yp[i, k]
            nd = max(nd, abs(Es[i, k] * v))
            vp, vm = max(v, 0.0), min(v, 0.0)
            dy[i, k] = hasU[i, k] * vp + hasL[i, k] * vm
            lhs += upF[i, k] * vp + loF[i, k] * vm
    return nd, lhs


@njit(cache=True, fastmath=_LA)
def _primal_inf(N, eps, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj, bl, bc, DiT, ElT, EcT,
                ylT, ycT, ylpT, ycpT, dyl, dyc, atdy):
    """OSQP's certificate: ||E dy|| > 0, u'dy+ + l'dy- < eps ||dy||, ||D^-1 A'dy|| < eps ||dy||
    (bl, bc: ``bound_parts`` of the local and coupling rows; DiT = 1 / D)."""
    n = N + 1
    nd1, lhs1 = _polar_rows(ylT, ylpT, ElT, bl[0], bl[1], bl[2], bl[3], dyl, n)
    nd2, lhs2 = _polar_rows(ycT, ycpT, EcT, bc[0], bc[1], bc[2], bc[3], dyc, n)
    nd = max(nd1, nd2)
    if nd <= 1e-20 or not lhs1 + lhs2 < eps * nd:
        return False
    _at_t(N, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj, dyl, dyc, atdy)
    na = 0.0
    for a in range(atdy.shape[0]):
        for k in range(n):
            na = max(na, abs(atdy[a, k] * DiT[a, k]))
    return na < eps * nd


@njit(cache=True, fastmath=_LA)
def _dual_inf(N, eps, cscale, PT, Ppi, Ppj, qT, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj,
              bl, bc, DT, DiT, EliT, EciT, xT, xpT, dx, pdx, adxl, adxc):
    """OSQP's certificate: q'dx < -eps ||dx||, ||P dx|| < eps ||dx||, A dx in the recession cone."""
    n = N + 1
    nd = qdx = 0.0
    for a in range(xT.shape[0]):
        for k in range(n):
            v = xT[a, k] - xpT[a, k]
            dx[a, k] = v
            nd = max(nd, abs(DT[a, k] * v))
            qdx += qT[a, k] * v
    if nd <= 1e-20 or not qdx / cscale < -eps * nd:
        return False
    pdx[:, :n] = 0.0
    _spmv(pdx, PT, Ppi, Ppj, dx, n, 1.0)
    for a in range(xT.shape[0]):
        for k in range(n):
            if abs(pdx[a, k] * DiT[a, k]) >= eps * nd:
                return False
    _a_t(N, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj, dx, adxl, adxc)
    for ad, Ei, hasL, hasU in ((adxl, EliT, bl[2], bl[3]), (adxc, EciT, bc[2], bc[3])):
        for i in range(ad.shape[0]):
            for k in range(n):
                v = ad[i, k] * Ei[i, k]
                if (hasU[i, k] > 0.0 and v > eps * nd) or (hasL[i, k] > 0.0 and v < -eps * nd):
                    return False
    return True


@njit(cache=True)
def _tr_in(a, aT, n):
    for k in range(n):
        for i in range(a.shape[1]):
            aT[i, k] = a[k, i]


@njit(cache=True)
def _tr_out(aT, a, n):
    for k in range(n):
        for i in range(a.shape[1]):
            a[k, i] = aT[i, k]


@njit(cache=True)
def run(N, it0, max_iter, check, sigma, alpha, cscale, eps_abs, eps_rel, eps_pinf, eps_dinf, check_gap,
        adaptive, rho_interval, rho_tol, rho, t_start, limit,
        Pv, Ppi, Ppj, qc, Cv, Cpi, Cpj, Ev, Epi, Epj, Fv, Fpi, Fpj, lo, up, rl, lc, uc, rc, Dv, El, Ec,
        Lv, Lr, Lc, Yv, Yr, Yc, Dv_, Dr, Dc, Hp, HpT, Zv, Zr, Zc, LiN, LiNT, ecols,
        x, zl, zc, yl, yc, info):
    """OSQP iterations on the scaled problem from iteration it0 until a verdict: returns
    (code, iterations done in total). Problem data in the stage layout (K, ...) as
    StageOSQP holds them for the current horizon (values on the union patterns, the
    terminal versions at N; El the local-row scaling incl. the terminal one), the
    packed factors of ``StageOSQP._gather_factors``. The iterate (stage layout) is
    updated in place, ``info`` holds the residuals of the last check (kernels.residuals'
    entries) and, for NEW_RHO, the proposed rho in info[12]. t_start: perf_counter at
    the solve's start; limit (s) 0 = no time limit."""
    n = N + 1
    nv, m, nc, ne = x.shape[1], zl.shape[1], zc.shape[1], ecols.shape[0]
    e2 = lambda r: np.empty((r, n))
    qT, CT, ET, FT, PT = _tr(qc, n), _tr(Cv, n), _tr(Ev, n), _tr(Fv, n), _tr(Pv, n)
    loT, upT, rlT, lcT, ucT, rcT = _tr(lo, n), _tr(up, n), _tr(rl, n), _tr(lc, n), _tr(uc, n), _tr(rc, n)
    rliT, rciT = 1.0 / rlT, 1.0 / rcT
    DT, ElT, EcT = _tr(Dv, n), _tr(El, n), _tr(Ec, n)
    xT, zlT, zcT, ylT, ycT = e2(nv), e2(m), e2(nc), e2(m), e2(nc)
    _tr_in(x, xT, n)
    _tr_in(zl, zlT, n)
    _tr_in(zc, zcT, n)
    _tr_in(yl, ylT, n)
    _tr_in(yc, ycT, n)
    xpT, ylpT, ycpT = e2(nv), e2(m), e2(nc)
    tl, tc, b, xt, ztl, ztc = e2(m), e2(nc), e2(nv), e2(nv), e2(m), e2(nc)
    c, e, d = e2(nv), e2(nv), e2(ne)
    sT, uT = np.empty((ne, n + 1)), np.empty((ne, n + 1))
    sv, tv, wv = np.empty(ne), np.empty(ne), np.empty(nv)
    w1, w2, w3, w4 = e2(nv), e2(nv), e2(m), e2(nc)
    bl, bc = (e2(m), e2(m), e2(m), e2(m)), (e2(nc), e2(nc), e2(nc), e2(nc))
    bound_parts(loT, upT, n, *bl)
    bound_parts(lcT, ucT, n, *bc)
    DinvT = 1.0 / DT
    DiT, EliT, EciT = DinvT / cscale, 1.0 / ElT, 1.0 / EcT
    ptol = np.array([eps_abs, eps_rel])
    it = it0
    code = MAX_ITER
    while it < max_iter:
        k = min(check, max_iter - it)
        steps_t(N, k, sigma, alpha, qT, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj,
                 loT, upT, rlT, rliT, lcT, ucT, rcT, rciT,
                 Lv, Lr, Lc, Yv, Yr, Yc, Dv_, Dr, Dc, Hp, HpT, Zv, Zr, Zc, LiN, LiNT, ecols,
                 xT, zlT, zcT, ylT, ycT, xpT, ylpT, ycpT,
                 tl, tc, b, xt, ztl, ztc, c, e, d, sT, uT, sv, tv, wv)
        it += k
        rho_due = adaptive and it % rho_interval < k
        full = residuals_t(N, cscale, PT, Ppi, Ppj, qT, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj,
                           bl[0], bl[1], bc[0], bc[1], DiT, EliT, EciT, xT, zlT, zcT, ylT, ycT, w3, w4, w1, w2,
                           info, ptol, rho_due)
        if full and converged(info, eps_abs, eps_rel, check_gap):
            code = SOLVED
            break
        if _primal_inf(N, eps_pinf, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj, bl, bc, DinvT, ElT, EcT,
                       ylT, ycT, ylpT, ycpT, w3, w4, w1):
            code = PRIMAL_INF
            break
        if _dual_inf(N, eps_dinf, cscale, PT, Ppi, Ppj, qT, CT, Cpi, Cpj, ET, Epi, Epj, FT, Fpi, Fpj,
                     bl, bc, DT, DiT, EliT, EciT, xT, xpT, w1, w2, w3, w4):
            code = DUAL_INF
            break
        if limit > 0 and _now() - t_start > limit:
            code = TIME_LIMIT
            break
        if rho_due:
            new = rho * np.sqrt(info[9] / (info[10] + 1e-30))
            if new > rho * rho_tol or new < rho / rho_tol:
                info[12] = new
                code = NEW_RHO
                break
    _tr_out(xT, x, n)
    _tr_out(zlT, zl, n)
    _tr_out(zcT, zc, n)
    _tr_out(ylT, yl, n)
    _tr_out(ycT, yc, n)
    return code, it
