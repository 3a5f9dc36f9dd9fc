"""Stage-structured interior-point solver for the MPC QP of control/qp/problem.py.

Why our own: OSQP (ADMM) solves the landing QPs in ~20 iterations on most
samples but needs 500-3700 on the few where the attitude plan rides its limit
while the command sits at the identical limit (a degenerate active set), which
no OSQP setting removed (benchmarks/mpc.py). An interior-point method takes
8-16 Newton steps whatever the active set; the general sparse IPMs available
(piqp, clarabel) spend ~0.3 ms per step on the N = 100 horizontal QP as a
generic sparse factorization, while the stage structure allows a Riccati
recursion of O(N (nx^3 + nu^3)) (control/qp/ipm_kernels.py). Same problem, same
solution (tests compare with OSQP and clarabel); infeasibility verdicts are
left to OSQP, which returns a certificate (LinearMPC falls back to it whenever
this solver does not converge).

Everything is solved in the diagonally scaled variables of OSQPSolver (states
and inputs in units of their typical size, each state row in units of its own
scale), so the tolerance is per unit of each quantity.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from control.qp.ipm_kernels import ipm_solve
from control.qp.problem import StageQP, _stage_view

# Entries below this fraction of their matrix's largest entry do not couple
# subsystems (round-off of the ZOH discretization and of the Riccati terminal cost).
COUPLING_TOL = 1e-12
# Warm start from the previous sample's solution shifted one stage (inputs, row and
# dynamics multipliers): rows start at their value on the rollout but at least
# WARM_T_FLOOR, multipliers at least WARM_LAM_FLOOR x the largest cost gradient, so no
# complementarity pair starts at zero (then Mehrotra's shift, control/qp/ipm_kernels.py).
# Measured on the quad-boat closed loop (N = 50): 8.2 -> 5.2 iterations on the horizontal
# QPs and 9.2 -> 3.8 on the vertical ones, first inputs within 1e-5 of the cold solves;
# floors 10x larger or smaller cost 0.5-1 iteration.
# A warm start that does not converge is repeated cold (capping the warm try at half the
# iteration budget raised both the mean and, on samples near the cap, the worst case).
WARM_T_FLOOR = 1e-2
WARM_LAM_FLOOR = 1e-3


def subsystems(As, Bs, Qs, R, QN, G) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Independent parts of the stage QP as (state indices, input indices, G rows).

    Two states/inputs belong together if any stage's A, B, Q, QN, R or a
    constraint row couples them. The quadcopter/boat horizontal problem splits
    into the along- and cross-course axes (pitch/boat speed and roll/boat course),
    each solved on its own: the Riccati cost grows with nx^3."""
    nx, nu = As.shape[-1], Bs.shape[-1]

    def nz(M):
        M = np.abs(M)
        return M > COUPLING_TOL * max(float(M.max(initial=0.0)), 1e-300)

    n = nx + nu
    C = np.zeros((n, n), bool)
    C[:nx, :nx] = np.any(nz(As), axis=0) | np.any(nz(Qs), axis=0) | nz(QN)
    C[:nx, nx:] = np.any(nz(Bs), axis=0)
    C[nx:, nx:] = nz(R)
    for row in nz(G) if G.size else []:
        idx = np.flatnonzero(row)
        C[np.ix_(idx, idx)] = True
    _, lab = connected_components(csr_matrix(C | C.T | np.eye(n, dtype=bool)), directed=False)
    out = []
    for c in np.unique(lab):
        xi = np.flatnonzero(lab[:nx] == c)
        ui = np.flatnonzero(lab[nx:] == c)
        gi = np.array([j for j in range(G.shape[0]) if np.any(nz(G)[j, xi])], int) if G.size else np.zeros(0, int)
        out.append((xi, ui, gi))
    return out


def _compile():
    """Compile (or load from numba's cache) the kernel on a 1-state problem, so that the
    first solve of a controller is not timed with the compilation in it."""
    one = np.ones((1, 1, 1))
    rows = (np.zeros(2, np.int64), np.full(2, -1, np.int64), np.zeros(2), np.full(2, -1, np.int64),
            np.zeros(2, np.int64), np.array([1.0, -1.0]), np.array([-1.0, -1.0]))
    ipm_solve(one, one, np.zeros((1, 1)), np.ones((2, 1, 1)), np.zeros((2, 1)), np.eye(1), np.zeros((1, 1)),
              np.zeros(0), np.zeros(0), np.zeros((0, 1)), *rows, np.zeros(1), np.zeros((1, 1)), 1e-9, 5,
              1.0, 0.1, 0.995, *_COLD)


_COLD = (np.zeros(0), np.zeros((0, 0)), 0.0, 0.0)  # ipm_solve's warm-start arguments for a cold start


def _shift_map(rows) -> np.ndarray:
    """Index of each one-sided row's counterpart one stage later (itself at the last stage):
    the warm start shifts the multipliers like the inputs."""
    stage = rows[0].tolist()
    kinds = list(zip(*(r.tolist() for r in rows[1:6])))  # (G row, sign, slack, input, sign)
    where = {(kind, k): i for i, (kind, k) in enumerate(zip(kinds, stage))}
    return np.array([where.get((kind, k + 1), i) for i, (kind, k) in enumerate(zip(kinds, stage))], np.int64)


def _shift(a: np.ndarray) -> np.ndarray:
    """Per-stage rows moved one stage earlier, the last one repeated."""
    return np.ascontiguousarray(np.concatenate([a[1:], a[-1:]]))


def _same(key, arrays) -> bool:
    """Whether arrays equal the stored key (_keep). A read-only array that owns its data, kept
    as itself, is compared by identity (LinearMPC hands over the same read-only model while it
    is unchanged)."""
    return key is not None and all((a is b and _frozen(a))
                                   or (a.shape == b.shape and np.array_equal(a, b)) for a, b in zip(key, arrays))


def _frozen(a: np.ndarray) -> bool:
    return not a.flags.writeable and a.base is None


def _keep(arrays) -> tuple:
    """Key of arrays for _same: frozen ones as themselves, the others copied."""
    return tuple(a if _frozen(a) else np.array(a, copy=True) for a in arrays)


@dataclass
class IPMResult:
    X: np.ndarray  # (N+1, nx) user units
    U: np.ndarray  # (N, nu)
    S: np.ndarray  # (N+1, ns)
    converged: bool
    iterations: int
    status: str


class StageIPM:
    """Interior-point solver for one StageQP structure.

    x_scale (nx,), u_scale (nu,): typical magnitudes (None: 1); ``eps``: primal
    tolerance in scaled units, dual tolerance eps x the largest cost gradient.
    """

    def __init__(self, sq: StageQP, x_scale=None, u_scale=None, eps: float = 1e-7, max_iter: int = 60):
        L = sq.lay
        self.sq, self.lay = sq, L
        self.xs = np.ones(L.nx) if x_scale is None else np.asarray(x_scale, float)
        self.us = np.ones(L.nu) if u_scale is None else np.asarray(u_scale, float)
        if self.xs.shape != (L.nx,) or self.us.shape != (L.nu,) or np.any(self.xs <= 0) or np.any(self.us <= 0):
            raise ValueError("StageIPM: x_scale/u_scale must be positive with nx/nu entries")
        G = sq.G
        self.row_scale = np.max(np.abs(G) * self.xs, axis=1, initial=0.0) if G.size else np.zeros(0)
        if np.any(self.row_scale <= 0):
            raise ValueError("StageIPM: a state-constraint row of G is all zeros")
        self.G = G * self.xs / self.row_scale[:, None] if G.size else np.zeros((0, L.nx))
        # slack j belongs to G row soft_idx[j]
        self.slack_of_row = np.full(G.shape[0], -1, np.int64)
        self.slack_of_row[sq.soft_idx] = np.arange(sq.soft_idx.size)
        self.eps, self.max_iter = float(eps), int(max_iter)
        self._partition = None
        self.init = (1.0, 0.1, 0.995)
        self._mask = None
        self._model_val = {}
        self._dyn_key = self._cost_key = self._slack_key = None
        self._bounds_val = None
        _compile()

    def _rows(self, cache: dict, glb, gub, slack_of_row, ns, ulb, uub):
        """One-sided rows (stage, G row, sign, slack, input, sign, rhs), all scaled:
        glb/gub (N, ng) for stages 1..N, ulb/uub (N, nu) for stages 0..N-1. The index part
        depends only on which bounds are finite and is kept in ``cache`` (unchanged bounds
        do not get here: _bounds keeps the result)."""
        fin = (np.isfinite(glb), np.isfinite(gub), np.isfinite(ulb), np.isfinite(uub))
        key = b"".join(np.packbits(f).tobytes() for f in fin)
        if cache.get("key") != key:
            N = ulb.shape[0]
            parts = []

            def add(k, g, gs, j, v, vs):
                n = k.size
                parts.append([k] + [np.broadcast_to(x, n) for x in (g, gs, j, v, vs)])

            gl, gu, ul, uu = (np.nonzero(f) for f in fin)
            add(gl[0] + 1, gl[1], 1.0, slack_of_row[gl[1]], -1, 0.0)
            add(gu[0] + 1, gu[1], -1.0, slack_of_row[gu[1]], -1, 0.0)
            sk, sj = np.nonzero(np.ones((N, ns), bool))
            add(sk + 1, -1, 0.0, sj, -1, 0.0)
            add(ul[0], -1, 0.0, -1, ul[1], 1.0)
            add(uu[0], -1, 0.0, -1, uu[1], -1.0)
            cols = [np.concatenate([p[i] for p in parts]) for i in range(6)]
            cache["rows"] = tuple(np.ascontiguousarray(cols[i], np.int64 if i in (0, 1, 3, 4) else float)
                                  for i in range(6))
            cache["gather"] = (gl, gu, sk.size, ul, uu)
            cache["key"] = key
        gl, gu, n_s, ul, uu = cache["gather"]
        d = np.concatenate([glb[gl], -gub[gu], np.zeros(n_s), ulb[ul], -uub[uu]])
        return cache["rows"] + (d,)

    def solve(self, x0, As, Bs, c, Qs, R, QN, x_ref, u_ref, u_lb, u_ub, g_lb, g_ub, slack_l1, slack_l2,
              U_start=None, warm: bool = True) -> IPMResult:
        """Same arguments as StageQP's builders (per-stage arrays, user units); g bounds for stages 1..N.
        warm: start from the previous solve's solution shifted one stage (WARM_T_FLOOR), when
        there is one for the same row structure; U_start (N, nu) otherwise seeds the inputs."""
        L, sq = self.lay, self.sq
        N, nx, nu, ns, ng = L.N, L.nx, L.nu, L.ns, sq.G.shape[0]
        xs, us = self.xs, self.us
        As, Bs = _stage_view(As, N, (nx, nx), "A"), _stage_view(Bs, N, (nx, nu), "B")
        Qs = _stage_view(Qs, N, (nx, nx), "Q")
        R, QN = np.asarray(R, float), np.asarray(QN, float)
        model = self._model(As, Bs, Qs, R, QN, slack_l1, slack_l2)
        c = np.zeros((N, nx)) if c is None else _stage_view(c, N, (nx,), "c")
        xr = _stage_view(x_ref, N + 1, (nx,), "x_ref")
        ur = _stage_view(u_ref, N, (nu,), "u_ref")
        ulb, uub, rows_of = self._bounds(model, u_lb, u_ub, g_lb, g_ub)
        # linear cost terms of the scaled problem (x = xs x~, u = us u~)
        qx = np.empty((N + 1, nx))
        qx[:N] = -2 * np.einsum("kij,kj->ki", Qs, xr[:N])
        qx[N] = -2 * QN @ xr[N]
        qx *= xs
        qu = (-2 * ur @ R.T) * us
        ct = c / xs
        U0 = np.zeros((N, nu)) if U_start is None else np.clip(U_start / us, ulb, uub)
        x0t = np.asarray(x0, float) / xs
        X, U, S = np.empty((N + 1, nx)), np.empty((N, nu)), np.zeros((N + 1, ns))
        converged, iters, status = True, 0, 0
        C = np.ascontiguousarray
        if len(model["index"]) == 1:  # one subsystem with everything: no slicing
            part = model["parts"][0]
            X, U, S, st, it = self._kernel(part, rows_of[0], C(ct), qx, C(qu), x0t, C(U0), warm)
            names = {0: "solved", 1: "iteration limit", 2: "Newton matrix not positive definite"}
            return IPMResult(X * xs, U * us, S * self.row_scale[sq.soft_idx], st == 0, int(it), names[int(st)])
        for part, (xi, ui, gi, si, sor), rows in zip(model["parts"], model["index"], rows_of):
            Xc, Uc, Sc, st, it = self._kernel(part, rows, C(ct[:, xi]), C(qx[:, xi]), C(qu[:, ui]),
                                              C(x0t[xi]), C(U0[:, ui]), warm)
            X[:, xi], U[:, ui], S[:, si] = Xc, Uc, Sc
            converged &= st == 0
            iters = max(iters, int(it))
            status = max(status, int(st))
        names = {0: "solved", 1: "iteration limit", 2: "Newton matrix not positive definite"}
        return IPMResult(X * xs, U * us, S * self.row_scale[sq.soft_idx], bool(converged), iters, names[status])

    def _bounds(self, model, u_lb, u_ub, g_lb, g_ub):
        """Scaled input bounds (N, nu) and each subsystem's rows (_rows); kept while the bounds
        as given are unchanged (the horizontal MPC's are the same every sample)."""
        key = tuple(None if b is None else (np.shape(b), np.asarray(b, float).tobytes())
                    for b in (u_lb, u_ub, g_lb, g_ub))
        hit = self._bounds_val
        if hit is not None and hit[0] == key and hit[1] is model["index"]:
            return hit[2:]
        N, nu, ng, us = self.lay.N, self.lay.nu, self.sq.G.shape[0], self.us
        ulb = _stage_view(u_lb, N, (nu,), "u_lb") / us
        uub = _stage_view(u_ub, N, (nu,), "u_ub") / us
        e = self.row_scale
        glb = (np.full((N, ng), -np.inf) if g_lb is None else _stage_view(g_lb, N, (ng,), "g_lb")) / e
        gub = (np.full((N, ng), np.inf) if g_ub is None else _stage_view(g_ub, N, (ng,), "g_ub")) / e
        if len(model["index"]) == 1:
            (_, _, _, si, sor), = model["index"]
            rows_of = [self._rows(model["parts"][0]["rows"], glb, gub, sor, si.size, ulb, uub)]
        else:
            rows_of = [self._rows(part["rows"], glb[:, gi], gub[:, gi], sor, si.size, ulb[:, ui], uub[:, ui])
                       for part, (xi, ui, gi, si, sor) in zip(model["parts"], model["index"])]
        self._bounds_val = (key, model["index"], ulb, uub, rows_of)
        return ulb, uub, rows_of

    def reset_warm_start(self):
        for part in self._model_val.get("parts", []):
            part.pop("warm", None)

    def _kernel(self, part, rows, ct, qx, qu, x0t, U0, warm: bool):
        """One subsystem's solve, warm from its previous solution when that had the same rows;
        (X, U, S, status, iterations) with the iterations of a failed warm try included."""
        prev = part.pop("warm", None) if warm else None
        args = (part["A"], part["B"], ct, part["Hx"], qx, part["Hu"], qu, part["hs"], part["qs"], part["G"],
                *rows, x0t)
        tried = 0
        if prev is not None and prev[0] is rows[0]:
            _, U_prev, lam, nu = prev
            shift = part["rows"]["shift"]
            X, U, S, st, it, _, lam, nu = ipm_solve(*args, _shift(U_prev), self.eps, self.max_iter, *self.init,
                                                    np.ascontiguousarray(lam[shift]), _shift(nu), WARM_T_FLOOR,
                                                    WARM_LAM_FLOOR)
            if st == 0:
                part["warm"] = (rows[0], U, lam, nu)
                return X, U, S, st, it
            tried = it
        X, U, S, st, it, _, lam, nu = ipm_solve(*args, U0, self.eps, self.max_iter, *self.init, *_COLD)
        if st == 0 and warm:
            if part["rows"].get("shift_of") is not rows[0]:  # once per row structure
                part["rows"]["shift"], part["rows"]["shift_of"] = _shift_map(rows), rows[0]
            part["warm"] = (rows[0], U, lam, nu)
        return X, U, S, st, it + tried

    def _slack_weights(self, slack_l1, slack_l2) -> tuple[np.ndarray, np.ndarray]:
        """(ns,) frozen l1 and l2 slack weights, the same objects while the values are unchanged."""
        a1, a2 = np.asarray(slack_l1, float), np.asarray(slack_l2, float)
        key = (a1.shape, a1.tobytes(), a2.shape, a2.tobytes())
        if self._slack_key != key:
            ns = self.lay.ns
            w = tuple(np.array(np.broadcast_to(a, (ns,))) for a in (a1, a2))
            for a in w:
                a.flags.writeable = False
            self._slack_key, self._slack = key, w
        return self._slack

    def _model(self, As, Bs, Qs, R, QN, slack_l1, slack_l2) -> dict:
        """Scaled model and quadratic cost per subsystem. The dynamics and the cost are kept
        apart while unchanged: an LTI controller scales its model once, the vertical MPC
        (stage weights b1 changing every sample) only re-scales its cost."""
        l1, l2 = self._slack_weights(slack_l1, slack_l2)
        dyn_same = _same(self._dyn_key, (As, Bs))
        cost_same = _same(self._cost_key, (Qs, R, QN, l1, l2))
        if dyn_same and cost_same:
            return self._model_val
        index = self._parts(As, Bs, Qs, R, QN)
        if index is not self._model_val.get("index"):
            self._model_val = {"index": index, "parts": [{"rows": {}} for _ in index]}
            dyn_same = cost_same = False
        parts = self._model_val["parts"]
        L, sq, xs, us = self.lay, self.sq, self.xs, self.us
        N, nx = L.N, L.nx
        C = np.ascontiguousarray
        whole = len(index) == 1  # one subsystem with every state and input: no slicing
        if not dyn_same:
            At = As * (xs[None, None, :] / xs[None, :, None])
            Bt = Bs * (us[None, None, :] / xs[None, :, None])
            for part, (xi, ui, gi, si, sor) in zip(parts, index):
                part["A"] = C(At) if whole else C(At[:, xi][:, :, xi])
                part["B"] = C(Bt) if whole else C(Bt[:, xi][:, :, ui])
                part["G"] = C(self.G[np.ix_(gi, xi)])
            self._dyn_key = _keep((As, Bs))
        if not cost_same:
            Hx = np.empty((N + 1, nx, nx))
            Hx[:N] = 2 * Qs
            Hx[N] = 2 * QN
            Hx *= xs[None, :, None] * xs[None, None, :]
            Hu = 2 * R * np.outer(us, us)
            e_s = self.row_scale[sq.soft_idx]
            hs, qs = 2 * l2 * e_s ** 2, l1 * e_s
            for part, (xi, ui, gi, si, sor) in zip(parts, index):
                part["Hx"] = Hx if whole else C(Hx[:, xi][:, :, xi])
                part["Hu"] = C(Hu[np.ix_(ui, ui)])
                part["hs"], part["qs"] = C(hs[si]), C(qs[si])
            self._cost_key = _keep((Qs, R, QN, l1, l2))
        return self._model_val

    def _parts(self, As, Bs, Qs, R, QN):
        """Subsystems (x idx, u idx, G rows, slack idx, local slack of each G row) for these
        matrices; recomputed only when an entry outside the cached partition becomes significant."""
        if self._partition is not None and self._partition_holds(As, Bs, Qs, R, QN):
            return self._partition
        sq = self.sq
        parts = []
        for xi, ui, gi in subsystems(As, Bs, Qs, R, QN, sq.G):
            si = np.array(sorted(int(self.slack_of_row[g]) for g in gi if self.slack_of_row[g] >= 0), int)
            parts.append((xi, ui, gi, si))
        if len(parts) > 1 and any(p[0].size == 0 or p[1].size == 0 for p in parts):
            # an uncontrolled or state-less part: solve the problem as one
            nx, nu = self.lay.nx, self.lay.nu
            parts = [(np.arange(nx), np.arange(nu), np.arange(sq.G.shape[0]), np.arange(self.lay.ns))]
        index = []
        for xi, ui, gi, si in parts:
            local = {int(j): n for n, j in enumerate(si)}
            sor = np.array([local.get(int(self.slack_of_row[g]), -1) for g in gi], np.int64)
            index.append((xi, ui, gi, si, sor))
        self._partition = index
        self._mask = self._partition_mask(index)
        return index

    def _partition_mask(self, parts):
        nx, nu = self.lay.nx, self.lay.nu
        mx, mu, mxu = np.zeros((nx, nx), bool), np.zeros((nu, nu), bool), np.zeros((nx, nu), bool)
        for xi, ui, *_ in parts:
            mx[np.ix_(xi, xi)] = True
            mu[np.ix_(ui, ui)] = True
            mxu[np.ix_(xi, ui)] = True
        return ~mx, ~mu, ~mxu

    def _partition_holds(self, As, Bs, Qs, R, QN) -> bool:
        ox, ou, oxu = self._mask

        def small(M, out):
            M = np.abs(M)
            return float(M[..., out].max(initial=0.0)) <= COUPLING_TOL * max(float(M.max(initial=0.0)), 1e-300)

        return small(As, ox) and small(Qs, ox) and small(QN, ox) and small(Bs, oxu) and small(R, ou)
