"""Interior-point candidate solver of the VH-MPC horizon search: the QP of
``MPCStages`` (same cost, state rows, input box and terminal set) for any horizon
N <= N_max, on the stage-structured Mehrotra kernel of control.qp
(control.qp.ipm_kernels.ipm_solve, a Riccati recursion per Newton step).

Why not the ADMM of ``StageOSQP`` for the candidates: with a horizon weight that
makes the plan near time-optimal, the candidates next to the optimal horizon ride the
attitude limits with the command at the same limit (a degenerate active set), where
ADMM took 150-500 iterations per candidate in the closed loop (~5-15 ms at N ~ 50);
Mehrotra's method takes 6-15 Newton steps whatever the active set, the same reason
the fixed-horizon MPC solves on it (control.qp.ipm).

A horizon change costs nothing here either: every array is held for N_max stages in
the kernel's layout, rows ordered by stage, so candidate N is a set of leading slices
(stage N's weights swapped for the terminal ones and the terminal rows appended), and
each Newton step's factorization runs over those N stages only.

Terminal set and hard rows as exact penalties: an interior-point method has no
infeasibility certificate (it stops converging), and the search meets horizons too short
to reach the terminal set every sample. Those rows get an l1 weight far above their
multipliers (HARD_L1); a candidate whose slack on them exceeds FEAS_TOL is infeasible
(the terminal set is not reached in N samples, or a hard row cannot be met). Wherever
the weight exceeds the multipliers the soft optimum is the hard one (exact penalty);
only horizons at the edge of feasibility, where the multipliers grow without bound and
J_N falls steeply with N (so the search does not stop there), are counted infeasible.

Units: the QP's; everything inside is solved in variables scaled by x_scale/u_scale
and rows by their own scale, as StageIPM does.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from control.qp.ipm import WARM_LAM_FLOOR, WARM_T_FLOOR, _compile, subsystems
from control.qp.ipm_kernels import ipm_solve

# l1 weight (cost per unit of the row, e.g. per m of terminal miss) of the terminal rows and
# of the hard state rows; the soft rows of the landing problems weigh 1e2-1e4
HARD_L1 = 1e4
HARD_L2 = 1.0
# largest slack (in units of its row's scale) on a terminal or hard row of a feasible candidate
FEAS_TOL = 1e-4
# slack beyond which a candidate whose solve did not converge is counted infeasible, not unsolved
FAR_MISS = 1e-2
_INIT = (1.0, 0.1, 0.995)  # StageIPM's starting slack, multiplier and step fraction
_COLD = (np.zeros(0), np.zeros((0, 0)), 0.0, 0.0)

SOLVED, INFEASIBLE, NOT_CONVERGED = "solved", "primal infeasible", "maximum iterations reached"


@dataclass
class IPMCandidate:
    """One candidate horizon: X (N+1, nx), U (N, nu), S (N+1, ns) the slacks of the soft
    state rows (user units); obj = J_N (cost incl. the reference constants and soft-row
    penalties, comparable across N); miss = largest terminal/hard-row slack (scaled)."""

    status: str
    N: int
    X: np.ndarray
    U: np.ndarray
    S: np.ndarray
    obj: float
    miss: float
    iterations: int
    duals: list | None = None  # per part (row multipliers, dynamics multipliers): a warm start
    row_miss: float = 0.0  # largest slack (scaled) on the hard state rows alone (the terminal rows aside)

    @property
    def flyable(self) -> bool:
        """A converged plan that keeps every hard state row, short of the terminal set only: the
        best a horizon too short for the set allows (flown while the horizon grows)."""
        return self.duals is not None and self.row_miss <= FEAS_TOL

    @property
    def ok(self) -> bool:
        return self.status == SOLVED


def _stage_rows(lo, hi, stage0):
    """One-sided rows (stage, index, sign, rhs) of the finite entries of per-stage bounds lo/hi (n, r)."""
    kl, il = np.nonzero(np.isfinite(lo))
    ku, iu = np.nonzero(np.isfinite(hi))
    k = np.concatenate([kl, ku]) + stage0
    i = np.concatenate([il, iu])
    sign = np.concatenate([np.ones(kl.size), -np.ones(ku.size)])
    rhs = np.concatenate([lo[kl, il], -hi[ku, iu]])
    return k, i, sign, rhs


def _rhs_index(lo, cols, n_cols, stage0, off_lo, off_hi, hi):
    """Flat index of each row of _stage_rows(lo[:, cols], hi[:, cols], stage0) into the vector
    concat(..., lo.ravel() at off_lo, -hi.ravel() at off_hi, ...)."""
    kl, il = np.nonzero(np.isfinite(lo[:, cols]))
    ku, iu = np.nonzero(np.isfinite(hi[:, cols]))
    return np.concatenate([off_lo + kl * n_cols + cols[il], off_hi + ku * n_cols + cols[iu]])


class HorizonIPM:
    """Candidate QPs of VHMPC for horizons 1..N_max on the interior-point kernel.

    A (N_max, nx, nx), B (N_max, nx, nu) per-stage model; Q (nx, nx) or (N_max+1, nx, nx),
    R, QN; G (ng, nx) state rows with ``soft`` mask (soft rows: slack_l1/slack_l2 as in
    MPCStages), T (nT, nx) terminal rows; x_scale (nx,), u_scale (nu,) typical magnitudes;
    hard_l1: the exact-penalty weight of the terminal and hard rows (module doc)."""

    def __init__(self, A, B, Q, R, QN, G, soft, T, slack_l1, slack_l2, x_scale=None, u_scale=None,
                 eps: float = 1e-6, max_iter: int = 40, hard_l1: float = HARD_L1):
        A, B = np.asarray(A, float), np.asarray(B, float)
        self.N_max, nx, nu = B.shape
        G = np.zeros((0, nx)) if G is None else np.atleast_2d(np.asarray(G, float))
        soft = np.zeros(G.shape[0], bool) if soft is None else np.asarray(soft, bool)
        T = np.zeros((0, nx)) if T is None else np.atleast_2d(np.asarray(T, float))
        self.nx, self.nu, self.ng, self.nT = nx, nu, G.shape[0], T.shape[0]
        self.soft = soft
        self.xs = np.ones(nx) if x_scale is None else np.asarray(x_scale, float)
        self.us = np.ones(nu) if u_scale is None else np.asarray(u_scale, float)
        Gx = np.vstack([G, T])  # every row gets a slack: soft rows, hard rows and terminal rows
        self.row_scale = np.max(np.abs(Gx) * self.xs, axis=1, initial=0.0)
        if np.any(self.row_scale <= 0):
            raise ValueError("HorizonIPM: a state or terminal row is all zeros")
        self.Gx = Gx * self.xs / self.row_scale[:, None]
        ns = int(soft.sum())
        l1 = np.full(Gx.shape[0], float(hard_l1))
        l2 = np.full(Gx.shape[0], HARD_L2)
        l1[np.flatnonzero(soft)] = np.broadcast_to(np.asarray(slack_l1, float), (ns,))
        l2[np.flatnonzero(soft)] = np.broadcast_to(np.asarray(slack_l2, float), (ns,))
        self.l1, self.l2 = l1, l2
        self.is_hard = np.concatenate([~soft, np.ones(self.nT, bool)])  # rows whose slack means infeasible
        self.eps, self.max_iter = float(eps), int(max_iter)
        K = self.N_max + 1
        self.Q = np.broadcast_to(np.asarray(Q, float), (K, nx, nx)).copy()
        self._Q_const = np.ndim(Q) == 2
        self.R, self.QN = np.asarray(R, float), np.asarray(QN, float)
        self._A, self._B = A.copy(), B.copy()
        self._c = np.zeros((self.N_max, nx))
        self.x_ref, self.u_ref = np.zeros((K, nx)), np.zeros((self.N_max, nu))
        self.parts = self._partition()
        self._scale_model(0)
        self._scale_cost()
        self.set_bounds(None, None, None, None, None, None)
        _compile()

    # ------------------------------------------------------------ data
    def _scale_model(self, j: int):
        xs, us = self.xs, self.us
        At = self._A[j:] * (xs[None, None, :] / xs[None, :, None])
        Bt = self._B[j:] * (us[None, None, :] / xs[None, :, None])
        ct = self._c[j:] / xs
        for p in self.parts:
            xi, ui = p["xi"], p["ui"]
            if j == 0:
                p["A"] = np.zeros((self.N_max, xi.size, xi.size))
                p["B"] = np.zeros((self.N_max, xi.size, ui.size))
                p["c"] = np.zeros((self.N_max, xi.size))
                p["G"] = np.ascontiguousarray(self.Gx[np.ix_(p["gi"], xi)])
            p["A"][j:] = At[:, xi][:, :, xi]
            p["B"][j:] = Bt[:, xi][:, :, ui]
            p["c"][j:] = ct[:, xi]

    def _scale_cost(self):
        xs, us, e = self.xs, self.us, self.row_scale
        K = self.N_max + 1
        H = 2 * self.Q * xs[None, :, None] * xs[None, None, :]
        HN = 2 * self.QN * np.outer(xs, xs)
        Hu = 2 * self.R * np.outer(us, us)
        qx = -2 * np.einsum("kij,kj->ki", self.Q, self.x_ref) * xs
        qxN = -2 * self.x_ref @ self.QN.T * xs
        qu = -2 * self.u_ref @ self.R.T * us
        hs, qs = 2 * self.l2 * e ** 2, self.l1 * e
        C = np.ascontiguousarray
        for p in self.parts:
            xi, ui, gi = p["xi"], p["ui"], p["gi"]
            p["H"] = C(H[:, xi][:, :, xi])  # stage k's weight; candidate N swaps in HN at k = N
            p["HN"] = C(HN[np.ix_(xi, xi)])
            p["Hu"] = C(Hu[np.ix_(ui, ui)])
            p["qx"], p["qxN"], p["qu"] = C(qx[:, xi]), C(qxN[:, xi]), C(qu[:, ui])
            p["hs"], p["qs"] = C(hs[gi]), C(qs[gi])
        self._K = K

    def set_model(self, from_stage: int, A_seq, B_seq, c_seq=None):
        """Model of stages j..N_max-1 (arrays (N_max - j, ...)); c_seq the affine term (None: unchanged)."""
        j = int(from_stage)
        self._A[j:], self._B[j:] = A_seq, B_seq
        if c_seq is not None:
            self._c[j:] = c_seq
        if not self._partition_holds():  # the new model couples the parts: partition again
            self.parts = self._partition()
            self._scale_cost()
            self._build_rows()
            j = 0
        self._scale_model(j)

    def _partition(self) -> list[dict]:
        """Independent parts of the problem (control.qp.ipm.subsystems), each solved on its own."""
        parts = subsystems(self._A, self._B, self.Q[: self.N_max], self.R, self.QN, self.Gx)
        return [dict(n=n, xi=xi, ui=ui, gi=gi) for n, (xi, ui, gi) in enumerate(parts)]

    def _partition_holds(self) -> bool:
        if len(self.parts) == 1:
            return True
        big = lambda M: np.abs(M) > 1e-12 * max(float(np.abs(M).max(initial=0.0)), 1e-300)
        Ab, Bb = np.any(big(self._A), axis=0), np.any(big(self._B), axis=0)
        for p in self.parts:
            ox = np.setdiff1d(np.arange(self.nx), p["xi"])
            ou = np.setdiff1d(np.arange(self.nu), p["ui"])
            if np.any(Ab[np.ix_(p["xi"], ox)]) or np.any(Ab[np.ix_(ox, p["xi"])]) or np.any(Bb[np.ix_(p["xi"], ou)]):
                return False
        return True

    def set_reference(self, x_ref, u_ref):
        """x_ref (nx,) or (N_max+1, nx); u_ref (nu,) or (N_max, nu)."""
        self.x_ref = np.broadcast_to(np.asarray(x_ref, float), (self.N_max + 1, self.nx)).copy()
        self.u_ref = np.broadcast_to(np.asarray(u_ref, float), (self.N_max, self.nu)).copy()
        self._scale_cost()

    def set_state_weights(self, Q):
        """Stage weights Q (nx, nx) or (N_max+1, nx, nx) of the states (e.g. a height weight that
        follows another controller's plan); the terminal weight QN stays."""
        self.Q = np.broadcast_to(np.asarray(Q, float), (self.N_max + 1, self.nx, self.nx)).copy()
        self._Q_const = np.ndim(Q) == 2
        self._scale_cost()

    def set_bounds(self, u_lb, u_ub, g_lb, g_ub, t_lb, t_ub):
        """u bounds (nu,) or (N_max, nu) for stages 0..N_max-1; g bounds (ng,) or (N_max, ng) for
        stages 1..N_max; t bounds (nT,) of the terminal rows (None: unbounded)."""
        Nm, nu, ng, nT = self.N_max, self.nu, self.ng, self.nT
        self._ulb = np.broadcast_to(np.full(nu, -np.inf) if u_lb is None else np.asarray(u_lb, float), (Nm, nu))
        self._uub = np.broadcast_to(np.full(nu, np.inf) if u_ub is None else np.asarray(u_ub, float), (Nm, nu))
        self._glb = np.broadcast_to(np.full(ng, -np.inf) if g_lb is None else np.asarray(g_lb, float), (Nm, ng))
        self._gub = np.broadcast_to(np.full(ng, np.inf) if g_ub is None else np.asarray(g_ub, float), (Nm, ng))
        self._tlb = np.full(nT, -np.inf) if t_lb is None else np.asarray(t_lb, float).reshape(nT)
        self._tub = np.full(nT, np.inf) if t_ub is None else np.asarray(t_ub, float).reshape(nT)
        # scaled input bounds (the starting inputs are clipped to them) and their rows' right-hand sides
        self._ulb_s, self._uub_s = self._ulb / self.us, self._uub / self.us
        self._u_rhs = np.concatenate([[0.0], self._ulb_s.ravel(), -self._uub_s.ravel()])
        key = b"".join(np.packbits(np.isfinite(a)).tobytes() for a in (self._glb, self._gub, self._ulb, self._uub))
        if key == getattr(self, "_rows_key", None):
            # the same rows (e.g. a floor that moves every sample): new right-hand sides only
            src = self._rhs_source()
            for p in self.parts:
                p["rows"] = p["rows"][:6] + (np.ascontiguousarray(src[p["didx"]]),)
            self._terminal_rows()
        else:
            self._build_rows()
            self._rows_key = key

    def _rhs_source(self) -> np.ndarray:
        """All scaled bound values in one vector: g lower, -g upper, a zero (s >= 0 rows), u lower, -u upper."""
        e = self.row_scale[: self.ng]
        return np.concatenate([(self._glb / e).ravel(), (-self._gub / e).ravel(), self._u_rhs])

    def _build_rows(self):
        """Per part: all one-sided rows of stages 0..N_max ordered by (stage, state rows before
        inputs), so that a horizon N takes the rows before stage N's inputs, then its terminal rows."""
        e, Nm = self.row_scale, self.N_max
        glb, gub = self._glb / e[: self.ng], self._gub / e[: self.ng]
        ulb, uub = self._ulb / self.us, self._uub / self.us
        for p in self.parts:
            gi, ui = p["gi"], p["ui"]
            own = gi[gi < self.ng]  # this part's state rows (global index)
            loc = {int(g): n for n, g in enumerate(gi)}  # global row -> local row = local slack
            # state rows at stages 1..N_max, their slacks' s >= 0 rows, and the input box at 0..N_max-1
            k1, i1, s1, d1 = _stage_rows(glb[:, own], gub[:, own], 1)
            g1 = np.array([loc[int(g)] for g in own], np.int64)[i1] if own.size else np.zeros(0, np.int64)
            ks = np.repeat(np.arange(1, Nm + 1), gi.size)
            js = np.tile(np.arange(gi.size), Nm)
            k2, i2, s2, d2 = _stage_rows(ulb[:, ui], uub[:, ui], 0)
            n1, ns_, n2 = k1.size, ks.size, k2.size
            stage = np.concatenate([k1, ks, k2])
            kind = np.concatenate([np.zeros(n1 + ns_, np.int64), np.ones(n2, np.int64)])
            g = np.concatenate([g1, np.full(ns_ + n2, -1, np.int64)])
            gs = np.concatenate([s1, np.zeros(ns_ + n2)])
            j = np.concatenate([g1, js, np.full(n2, -1, np.int64)])
            v = np.concatenate([np.full(n1 + ns_, -1, np.int64), i2.astype(np.int64)])
            vs = np.concatenate([np.zeros(n1 + ns_), s2])
            d = np.concatenate([d1, np.zeros(ns_), d2])
            ng, nu, o = self.ng, self.nu, 2 * Nm * self.ng
            didx = np.concatenate([_rhs_index(glb, own, ng, 1, 0, Nm * ng, gub), np.full(ns_, o, np.int64),
                                   _rhs_index(ulb, ui, nu, 0, o + 1, o + 1 + Nm * nu, uub)])
            order = np.lexsort((kind, stage))
            p["didx"] = didx[order]
            key = 2 * stage[order] + kind[order]
            C = np.ascontiguousarray
            p["rows"] = (C(stage[order], np.int64), C(g[order]), C(gs[order]), C(j[order]), C(v[order]),
                         C(vs[order]), C(d[order]))
            p["cut"] = np.searchsorted(key, 2 * np.arange(Nm + 1) + 1)  # first input row of stage N
            # for warm starts: where each stage starts, each row's place in its stage, and a code of
            # its kind (which row, sign, slack, input) that is the same at every stage
            st = p["rows"][0]
            p["start"] = np.searchsorted(st, np.arange(Nm + 2))
            p["pos"] = np.arange(st.size) - p["start"][st]
            kinds = np.column_stack([p["rows"][i] for i in (1, 2, 3, 4, 5)])
            p["code"] = np.unique(kinds, axis=0, return_inverse=True)[1].ravel()
            p["thard"] = np.flatnonzero(self.is_hard[gi])  # local slacks that must vanish
            p["rhard"] = np.flatnonzero(self.is_hard[gi] & (gi < self.ng))  # of them, the state rows
        self._terminal_rows()

    def set_terminal_bounds(self, t_lb, t_ub):
        """New bounds (nT,) of the terminal rows (only those rows are rebuilt)."""
        nT = self.nT
        self._tlb = np.full(nT, -np.inf) if t_lb is None else np.asarray(t_lb, float).reshape(nT)
        self._tub = np.full(nT, np.inf) if t_ub is None else np.asarray(t_ub, float).reshape(nT)
        self._terminal_rows()

    def _terminal_rows(self):
        """Per part: the one-sided terminal rows (local row, sign, rhs); their stage is set per candidate."""
        e = self.row_scale[self.ng:]
        tlb, tub = self._tlb / e, self._tub / e
        for p in self.parts:
            gi = p["gi"]
            tg = gi[gi >= self.ng]
            tl = np.flatnonzero(gi >= self.ng)
            _, it, st, dt = _stage_rows(tlb[None, tg - self.ng], tub[None, tg - self.ng], 0)
            p["trows"] = (np.ascontiguousarray(tl[it], np.int64), st, dt)

    # ------------------------------------------------------------ solve
    def _warm_duals(self, p, N, cut, ref: IPMCandidate, shift: int, n_term: int):
        """Multipliers of candidate N from those of ``ref`` (its part p), the same manoeuvre
        ``shift`` samples on and stretched to N stages: stage k of the new candidate takes the
        multipliers of stage shift + round(k (N_ref - shift) / N) of ref, row by row of the same
        kind; terminal rows from terminal rows. Rows without a counterpart start at the floor."""
        lam_ref, nu_ref = ref.duals[p["n"]]
        Nr = ref.N
        sig = shift + np.rint(np.arange(N + 1) * ((Nr - shift) / N)).astype(np.int64)
        st = p["rows"][0][:cut]
        o = p["start"][sig[st]] + p["pos"][:cut]
        cut_r = p["cut"][Nr]
        oc = np.minimum(o, cut_r - 1)
        ok = (o < cut_r) & (p["rows"][0][oc] == sig[st]) & (p["code"][oc] == p["code"][:cut])
        lam = np.zeros(cut + n_term)
        lam[:cut] = np.where(ok, lam_ref[oc], 0.0)
        if n_term and lam_ref.size == cut_r + n_term:
            lam[cut:] = lam_ref[cut_r:]
        return lam, np.ascontiguousarray(nu_ref[sig])

    def solve(self, N: int, x0, U0=None, warm=None) -> IPMCandidate:
        """Candidate horizon N from state x0 (user units); U0 (N, nu) starting inputs (the
        states start from their rollout; None: zeros); warm = (candidate, shift): start the
        multipliers from that candidate's, ``shift`` samples on (see _warm_duals)."""
        if not 1 <= N <= self.N_max:
            raise ValueError(f"horizon N={N} outside 1..{self.N_max}")
        xs, us = self.xs, self.us
        x0t = np.asarray(x0, float) / xs
        U0t = np.zeros((N, self.nu)) if U0 is None else np.clip(np.asarray(U0, float)[:N] / us,
                                                                self._ulb_s[:N], self._uub_s[:N])
        X = np.empty((N + 1, self.nx))
        U = np.empty((N, self.nu))
        S = np.empty((N + 1, self.Gx.shape[0]))
        status, iters, miss, row_miss = 0, 0, 0.0, 0.0
        duals = []
        C = np.ascontiguousarray
        for p in self.parts:
            xi, ui, gi = p["xi"], p["ui"], p["gi"]
            cut = p["cut"][N]
            rk, rg, rgs, rj, rv, rvs, rd = (a[:cut] for a in p["rows"])
            tl, ts, td = p["trows"]
            if tl.size:  # the terminal rows at stage N (their slacks' s >= 0 rows are in the prefix)
                n = tl.size
                rk = np.concatenate([rk, np.full(n, N, np.int64)])
                rg, rgs, rj = np.concatenate([rg, tl]), np.concatenate([rgs, ts]), np.concatenate([rj, tl])
                rv, rvs = np.concatenate([rv, np.full(n, -1, np.int64)]), np.concatenate([rvs, np.zeros(n)])
                rd = np.concatenate([rd, td])
            # stage N's weights swapped for the terminal ones in place (the kernel only reads them)
            H, qx = p["H"][: N + 1], p["qx"][: N + 1]
            keep = H[N].copy(), qx[N].copy()
            H[N], qx[N] = p["HN"], p["qxN"][N]
            w = _COLD
            if warm is not None and warm[0].duals is not None:
                w = self._warm_duals(p, N, cut, warm[0], warm[1], tl.size) + (WARM_T_FLOOR, WARM_LAM_FLOOR)
            args = (p["A"][:N], p["B"][:N], p["c"][:N], H, qx, p["Hu"], p["qu"][:N], p["hs"], p["qs"], p["G"],
                    C(rk), C(rg), C(rgs), C(rj), C(rv), C(rvs), C(rd), C(x0t[xi]), C(U0t[:, ui]),
                    self.eps, self.max_iter, *_INIT)
            try:
                Xp, Up, Sp, st, it, _, lam, nu = ipm_solve(*args, *w)
                if st != 0 and w is not _COLD:  # as StageIPM: a warm start that fails is repeated cold
                    tried = it
                    Xp, Up, Sp, st, it, _, lam, nu = ipm_solve(*args, *_COLD)
                    it += tried
            finally:
                H[N], qx[N] = keep
            duals.append((lam, nu))
            X[:, xi], U[:, ui], S[:, gi] = Xp * xs[xi], Up * us[ui], Sp
            status, iters = max(status, int(st)), max(iters, int(it))
            if p["thard"].size:
                miss = max(miss, float(Sp[1:, p["thard"]].max(initial=0.0)))
                row_miss = max(row_miss, float(Sp[1:, p["rhard"]].max(initial=0.0)))
        soft = np.flatnonzero(self.soft)
        Ssoft = S[:, soft] * self.row_scale[soft]
        if status != 0:
            # an unfinished solve that still misses the set by far is a horizon too short (measured:
            # candidates 12 m short of the rendezvous stopped on a non-positive-definite Newton
            # matrix after ~18 steps, their terminal slacks already at the miss)
            return IPMCandidate(INFEASIBLE if miss > FAR_MISS else NOT_CONVERGED, N, X, U, Ssoft, np.nan, miss, iters,
                                row_miss=row_miss)
        if miss > FEAS_TOL:  # no value: the search only compares feasible horizons
            return IPMCandidate(INFEASIBLE, N, X, U, Ssoft, np.nan, miss, iters, duals, row_miss)
        return IPMCandidate(SOLVED, N, X, U, Ssoft, self.value(N, X, U, Ssoft), miss, iters, duals, row_miss)

    def value(self, N, X, U, S) -> float:
        """J_N of a plan (user units): tracking cost with the terminal weight and the soft-row penalties."""
        dX, dU = X - self.x_ref[: N + 1], U - self.u_ref[:N]
        Jx = float(np.sum((dX[:N] @ self.Q[0]) * dX[:N])) if self._Q_const else \
            float(np.einsum("ki,kij,kj->", dX[:N], self.Q[:N], dX[:N]))
        J = Jx + float(dX[N] @ self.QN @ dX[N]) + float(np.sum((dU @ self.R) * dU))
        soft = np.flatnonzero(self.soft)
        s = S[1: N + 1]
        return J + float(np.sum(s * self.l1[soft]) + np.sum(s * s * self.l2[soft]))
