"""Compiled core of the stage-structured interior-point QP solver (control/qp/ipm.py).

The problem is the stage QP of control/qp/problem.py in one-sided row form:

    min  sum_k 1/2 x_k' Hx_k x_k + qx_k' x_k + 1/2 u_k' Hu u_k + qu_k' u_k
                + 1/2 hs s_k^2 + qs' s_k
    s.t. x_{k+1} = A_k x_k + B_k u_k + c_k,  x_0 fixed,
         r_i(z) = gsign_i G[g_i] x_k + s_k[j_i] + usign_i u_k[v_i] - d_i >= 0   (rows i)

Each row touches one stage; g_i, j_i, v_i are -1 when the row has no state,
slack or input part, and a row has either a state/slack part or an input part
(the input box), never both (the Newton matrix has no x-u coupling terms).
Mehrotra predictor-corrector; the Newton system of every
iteration is the equality-constrained stage QP with Hessian H + C' W C, solved
by a Riccati recursion after eliminating the (diagonal) slacks stage by stage:
O(N (nx^3 + nu^3)) per iteration, and the iteration count does not depend on
how degenerate the active set is (the ADMM tail this solver exists to avoid,
benchmarks/mpc.py).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from control.qp.ipm_riccati import INNER, _factor, _newton_solve, assign


@njit(cache=True, fastmath=True, error_model="numpy", **INNER)
def _rows_value(X, U, S, gnz, gidx, gval, rk, rg, rgs, rj, rv, rvs, rd, out):  # pragma: no cover - compiled
    for i in range(rk.size):
        k = rk[i]
        a = -rd[i]
        g = rg[i]
        if g >= 0:
            acc = 0.0
            for q in range(gnz[g]):
                acc += gval[g, q] * X[k, gidx[g, q]]
            a += rgs[i] * acc
        if rj[i] >= 0:
            a += S[k, rj[i]]
        if rv[i] >= 0:
            a += rvs[i] * U[k, rv[i]]
        out[i] = a


@njit(cache=True, fastmath=True, error_model="numpy", **INNER)
def _rows_transpose(v, gnz, gidx, gval, rk, rg, rgs, rj, rv, rvs, gx, gs, gu):  # pragma: no cover - compiled
    """gx, gs, gu += C' v (per stage)."""
    for i in range(rk.size):
        k = rk[i]
        g = rg[i]
        if g >= 0:
            for q in range(gnz[g]):
                gx[k, gidx[g, q]] += rgs[i] * gval[g, q] * v[i]
        if rj[i] >= 0:
            gs[k, rj[i]] += v[i]
        if rv[i] >= 0:
            gu[k, rv[i]] += rvs[i] * v[i]


@njit(cache=True, fastmath=True, error_model="numpy", **INNER)
def _max_abs(M, floor):  # pragma: no cover - compiled
    """max(floor, max |M_ij|) of a 2-D array."""
    out = floor
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            out = max(out, abs(M[i, j]))
    return out


@njit(cache=True, fastmath=True, error_model="numpy", **INNER)
def _column_rows(Ms):  # pragma: no cover - compiled
    """(count (m,), rows (m, n)): the rows of the nonzeros in each column of the per-stage
    matrices Ms (N, n, m), union over the stages."""
    N, n, m = Ms.shape
    cnt = np.zeros(m, np.int64)
    rows = np.zeros((m, n), np.int64)
    for b in range(m):
        for r in range(n):
            for k in range(N):
                if Ms[k, r, b] != 0.0:
                    rows[b, cnt[b]] = r
                    cnt[b] += 1
                    break
    return cnt, rows


@njit(cache=True, fastmath=True, error_model="numpy", **INNER)
def _max_step(t, dt, lam, dlam):  # pragma: no cover - compiled
    a = 1.0
    for i in range(t.size):
        if dt[i] < 0.0:
            a = min(a, -t[i] / dt[i])
        if dlam[i] < 0.0:
            a = min(a, -lam[i] / dlam[i])
    return a


@njit(cache=True, fastmath=True, error_model="numpy", no_cfunc_wrapper=True)
def ipm_solve(As, Bs, c, Hx, qx, Hu, qu, hs, qs, G, rk, rg, rgs, rj, rv, rvs, rd, x0, U0,
              eps, max_iter, t0, lam0, step, lam_w, nu_w, t_floor, lam_floor):  # pragma: no cover - compiled
    """Mehrotra predictor-corrector on the stage QP (module docstring).

    As (N, nx, nx), Bs (N, nx, nu), c (N, nx); Hx (N+1, nx, nx), qx (N+1, nx);
    Hu (nu, nu), qu (N, nu); hs (ns,), qs (ns,); G (ng, nx); rows rk..rd (m,);
    x0 (nx,); U0 (N, nu) the starting inputs (the states start from their rollout);
    t0, lam0: starting row slacks (lower bound) and multipliers (x the largest cost gradient);
    step: fraction of the step to the boundary.
    Warm start (lam_w of size m): the row multipliers start from lam_w (floored at lam_floor x
    the largest cost gradient), the row slacks from the rows' values at the U0 rollout (floored
    at t_floor), both then shifted by half their mean complementarity, and the dynamics
    multipliers from nu_w (N+1, nx); otherwise (lam_w empty) the cold start above.
    Stops when the primal residual and every row's complementarity t_i lam_i / max(1, lam_i)
    are <= eps, and the stationarity residuals are <= eps x the largest cost gradient of
    their block (states and inputs; slacks, whose exact-penalty weights may be 1e4-1e7
    times larger and must not loosen the test on the inputs).
    Returns (X, U, S, status, iterations, mu, lam, nu): status 0 solved, 1 iteration limit,
    2 numerical failure (Newton matrix not positive definite); lam (m,) and nu (N+1, nx) the
    final multipliers (a warm start of the next, shifted problem)."""
    N, nx, nu = Bs.shape[0], Bs.shape[1], Bs.shape[2]
    ns = hs.size
    m = rk.size
    X = np.zeros((N + 1, nx))
    U = U0.copy()
    S = np.zeros((N + 1, ns))
    assign(X[0], x0)
    # G rows as (count, columns, values) of their nonzeros: most rows are one state
    ng = G.shape[0]
    gnz = np.zeros(ng, np.int64)
    gidx = np.zeros((ng, nx), np.int64)
    gval = np.zeros((ng, nx))
    for g in range(ng):
        for a in range(nx):
            if G[g, a] != 0.0:
                gidx[g, gnz[g]] = a
                gval[g, gnz[g]] = G[g, a]
                gnz[g] += 1
    # rows of the nonzeros of each column of A and B over all stages
    acnt, aidx = _column_rows(As)
    bcnt, bidx = _column_rows(Bs)
    for k in range(N):
        assign(X[k + 1], As[k] @ X[k] + Bs[k] @ U[k] + c[k])
    nu_ = np.zeros((N + 1, nx))  # dynamics multipliers (nu_[k] of the row defining x_k)
    r = np.empty(m)
    _rows_value(X, U, S, gnz, gidx, gval, rk, rg, rgs, rj, rv, rvs, rd, r)
    # slacks start inside: t = max(r, t0) shifts a violated row into the interior; the
    # starting multipliers are lam0 x the largest cost gradient (in the scaled problem the
    # exact-penalty weights set it, and multipliers of active soft rows end near it: with
    # lam0 = 0.1 the landing QPs take 8-10 iterations against 17 from lam = 1)
    xscale = max(_max_abs(qx, 1.0), _max_abs(qu, 1.0))  # size of the state/input cost gradient
    sscale = 1.0  # size of the exact-penalty weights
    for j in range(ns):
        sscale = max(sscale, abs(qs[j]))
    gscale = max(xscale, sscale)
    t = np.empty(m)
    lam = np.empty(m)
    warm = lam_w.size == m and m > 0
    for i in range(m):
        if warm:
            t[i] = max(r[i], t_floor)
            lam[i] = max(lam_w[i], lam_floor * gscale)
        else:
            t[i] = max(r[i], t0)
            lam[i] = lam0 * gscale
    if warm:
        assign(nu_, nu_w)
        # Mehrotra's starting-point shift: both sides of every pair move by the mean
        # complementarity, so pairs the changed problem left near zero (a row the old
        # multipliers call active that the new x0 moved away from) do not start the
        # iteration off-centre (a warm start without it took up to 80 % more iterations
        # than a cold one when x0 jumped between samples; with it ~15 %)
        tl, ts, ls = 0.0, 0.0, 0.0
        for i in range(m):
            tl += t[i] * lam[i]
            ts += t[i]
            ls += lam[i]
        for i in range(m):
            t[i] += 0.5 * tl / ls
            lam[i] += 0.5 * tl / ts
    rdx = np.empty((N + 1, nx))
    rds = np.empty((N + 1, ns))
    rdu = np.empty((N, nu))
    f = np.empty((N, nx))
    rc = np.empty(m)
    W = np.empty(m)
    v = np.empty(m)
    gx = np.empty((N + 1, nx))
    gs = np.empty((N + 1, ns))
    gu = np.empty((N, nu))
    dX = np.empty((N + 1, nx))
    dU = np.empty((N, nu))
    dS = np.empty((N + 1, ns))
    Ls = np.empty((N, nu, nu))
    Ks = np.empty((N, nu, nx))
    kf = np.empty((N, nu))
    Ps = np.empty((N + 1, nx, nx))
    ps = np.empty((N + 1, nx))
    Ys = np.empty((N, nu, nx))
    Hk = np.empty((N + 1, nx, nx))
    Hd_u = np.empty((N, nu))
    PA = np.empty((nx, nx))
    PB = np.empty((nx, nu))
    col = np.empty(nu)
    gk = np.empty((N + 1, nx))
    Pf = np.empty(nx)
    Hd_s = np.empty((N + 1, ns))
    Hxs = np.empty((N + 1, nx, ns))
    dt = np.empty(m)
    Cdx = np.empty(m)
    zero_m = np.zeros(m)
    neg_rc = np.empty(m)
    dlam = np.empty(m)
    dXa = np.empty((N + 1, nx))
    dUa = np.empty((N, nu))
    dSa = np.empty((N + 1, ns))
    dta = np.empty(m)
    dlama = np.empty(m)
    status = 1
    it = 0
    mu = 0.0
    for it in range(max_iter + 1):
        # residuals: stationarity (x_1..x_N, u, s), dynamics, rows
        for k in range(N + 1):
            for a in range(nx):
                acc = qx[k, a] + nu_[k, a]
                for b in range(nx):
                    acc += Hx[k, a, b] * X[k, b]
                if k < N:
                    for b in range(nx):
                        acc -= As[k, b, a] * nu_[k + 1, b]
                rdx[k, a] = acc
            for j in range(ns):
                rds[k, j] = hs[j] * S[k, j] + qs[j]
        for k in range(N):
            for a in range(nu):
                acc = qu[k, a]
                for b in range(nu):
                    acc += Hu[a, b] * U[k, b]
                for b in range(nx):
                    acc -= Bs[k, b, a] * nu_[k + 1, b]
                rdu[k, a] = acc
        for a in range(nx):
            rdx[0, a] = 0.0  # x_0 is fixed
        for j in range(ns):
            rds[0, j] = 0.0
        # (rdx, rdu, rds: the stationarity residual without the rows' -C' lam term)
        pres = 0.0
        for k in range(N):
            for a in range(nx):
                acc = X[k + 1, a] - c[k, a]
                for b in range(nx):
                    acc -= As[k, a, b] * X[k, b]
                for b in range(nu):
                    acc -= Bs[k, a, b] * U[k, b]
                f[k, a] = -acc
                pres = max(pres, abs(acc))
        # r = C z - d: evaluated at the start, then updated with each step (rows are affine)
        mu = 0.0
        cmax = 0.0
        for i in range(m):
            rc[i] = r[i] - t[i]
            neg_rc[i] = -rc[i]
            pres = max(pres, abs(rc[i]))
            mu += t[i] * lam[i]
            # complementarity per row: an active row (large lam) within eps of its bound,
            # an inactive one (t ~ 1) with a multiplier below eps
            cmax = max(cmax, t[i] * lam[i] / max(1.0, lam[i]))
        mu = mu / max(m, 1)
        if pres <= eps and cmax <= eps:
            # only now the full stationarity residual (one more C' pass)
            assign(gx, rdx)
            assign(gs, rds)
            assign(gu, rdu)
            for i in range(m):
                v[i] = -lam[i]
            _rows_transpose(v, gnz, gidx, gval, rk, rg, rgs, rj, rv, rvs, gx, gs, gu)
            dres = max(_max_abs(gx, 0.0), _max_abs(gu, 0.0))
            sres = _max_abs(gs, 0.0)
            if dres <= eps * xscale and sres <= eps * sscale:
                status = 0
                break
        if it == max_iter:
            break
        # predictor (r_s = t lam): gradient r_d + C'(W r_c + lam) = base + C'(W r_c)
        for i in range(m):
            W[i] = lam[i] / t[i]
            v[i] = W[i] * rc[i]
        assign(gx, rdx)
        assign(gs, rds)
        assign(gu, rdu)
        _rows_transpose(v, gnz, gidx, gval, rk, rg, rgs, rj, rv, rvs, gx, gs, gu)
        if not _factor(As, Bs, acnt, aidx, bcnt, bidx, Hx, Hu, hs, gnz, gidx, gval, rk, rg, rgs, rj, rv, W,
                       Hd_s, Hxs, Ls, Ys, Ks, Ps, Hk, Hd_u, PA, PB, col):
            status = 2
            break
        _newton_solve(As, Bs, gx, gs, gu, f, Hd_s, Hxs, Ls, Ys, Ks, Ps, ps, kf, dXa, dUa, dSa, gk, Pf)
        # dt = C dz + r_c (rows_value with d = -r_c), then dlam and the step to the boundary in one pass
        _rows_value(dXa, dUa, dSa, gnz, gidx, gval, rk, rg, rgs, rj, rv, rvs, neg_rc, dta)
        a_aff = 1.0
        for i in range(m):
            dl = -W[i] * dta[i] - lam[i]
            dlama[i] = dl
            if dta[i] < 0.0:
                a_aff = min(a_aff, -t[i] / dta[i])
            if dl < 0.0:
                a_aff = min(a_aff, -lam[i] / dl)
        mu_aff = 0.0
        for i in range(m):
            mu_aff += (t[i] + a_aff * dta[i]) * (lam[i] + a_aff * dlama[i])
        mu_aff /= max(m, 1)
        sigma = (mu_aff / mu) ** 3 if mu > 0 else 0.0
        # corrector: r_s = t lam + dt_aff dlam_aff - sigma mu
        for i in range(m):
            rs = t[i] * lam[i] + dta[i] * dlama[i] - sigma * mu
            v[i] = W[i] * rc[i] + rs / t[i] - lam[i]
        assign(gx, rdx)
        assign(gs, rds)
        assign(gu, rdu)
        _rows_transpose(v, gnz, gidx, gval, rk, rg, rgs, rj, rv, rvs, gx, gs, gu)
        _newton_solve(As, Bs, gx, gs, gu, f, Hd_s, Hxs, Ls, Ys, Ks, Ps, ps, kf, dX, dU, dS, gk, Pf)
        _rows_value(dX, dU, dS, gnz, gidx, gval, rk, rg, rgs, rj, rv, rvs, zero_m, Cdx)
        a_max = 1.0
        for i in range(m):
            dti = Cdx[i] + rc[i]
            dt[i] = dti
            rs = t[i] * lam[i] + dta[i] * dlama[i] - sigma * mu
            dl = -W[i] * dti - rs / t[i]
            dlam[i] = dl
            if dti < 0.0:
                a_max = min(a_max, -t[i] / dti)
            if dl < 0.0:
                a_max = min(a_max, -lam[i] / dl)
        alpha = min(1.0, step * a_max)
        # the dynamics multipliers' step: dnu_k = -(P_k dx_k + p_k), the costate of the Newton system
        for k in range(1, N + 1):
            for a in range(nx):
                acc = ps[k, a]
                for b in range(nx):
                    acc += Ps[k, a, b] * dX[k, b]
                nu_[k, a] -= alpha * acc
        for k in range(N + 1):
            for a in range(nx):
                X[k, a] += alpha * dX[k, a]
            for j in range(ns):
                S[k, j] += alpha * dS[k, j]
        for k in range(N):
            for a in range(nu):
                U[k, a] += alpha * dU[k, a]
        for i in range(m):
            t[i] += alpha * dt[i]
            lam[i] += alpha * dlam[i]
            r[i] += alpha * Cdx[i]
    return X, U, S, status, it, mu, lam, nu_
