"""The KKT factorization of StageOSQP and its packing for the iteration (thesis 5.5,
Algorithm 3): bring the forward-recursive factors up to date for the current
horizon (only the stages past the last valid one, plus the terminal pivot), keep
the union nonzero patterns of the factors, and pack the inverted factors and the
interface links as the stage-vectorized operators of ``sweeps``.

A mixin of StageOSQP (it works on the solver's arrays); split from admm.py so
that each file holds one job: data and scaling there, factors here, the ADMM
loop in ``loop``.
"""
from __future__ import annotations

import numpy as np

from control.vhmpc import kernels as kn
from control.vhmpc import sweeps as sw


class FactorPacking:
    def factorize(self):
        """Bring the factorization up to date for the current horizon; returns the stages factored."""
        N = self._N
        if self._term == N and self._valid >= N:
            return 0
        k0 = min(self._valid, N)
        bad = kn.factor(k0, N, self.settings.sigma, self.Pc, self.Cc, self.rl, self.Es, self.Ets, self.F, self.rc,
                        self.ecols, self.Lint, self.WT, self.WTt, self.Lterm, self._H)
        if bad >= 0:
            self._invalidate(bad)
            raise ValueError(f"KKT pivot of stage {bad} is not positive definite (P not positive semidefinite?)")
        sw.invert(k0, N, self.Lint, self.Lterm, self.Li, self.LiN, self.LiNT)
        self._valid = max(self._valid, N)
        self._term = N
        self.stages_factored += N - k0 + 1
        self._update_factor_pattern(k0, N)
        self._gather_factors(k0, N)
        return N - k0 + 1

    def _update_factor_pattern(self, k0, N):
        """Grow the union nonzero patterns of the factors by the stages just computed."""
        if getattr(self, "_Lmask", None) is not None and self._Lmask.shape == self.Lterm.shape \
                and self._Wmask.shape == self.WTt.shape \
                and not sw.outside(k0, N, self.Lint, self.Li, self.WT, self.WTt, self._Lmask, self._Wmask):
            return  # the new stages fit the patterns (the usual case of a horizon change: no numpy passes)
        # L's pattern for the reference substitutions, L^-1's for the products of ``sweeps``
        Lm = np.any(self.Lint[k0:N] != 0, axis=0) | np.any(self.Li[k0:N] != 0, axis=0) \
            | np.eye(self.Lterm.shape[0], dtype=bool)
        Wm = np.any(self.WT[k0:N] != 0, axis=0) | (self.WTt != 0)
        if getattr(self, "_Lmask", None) is not None and self._Lmask.shape == Lm.shape \
                and self._Wmask.shape == Wm.shape and not np.any(Lm & ~self._Lmask) and not np.any(Wm & ~self._Wmask):
            return
        if getattr(self, "_Lmask", None) is not None and self._Lmask.shape == Lm.shape \
                and self._Wmask.shape == Wm.shape:
            Lm |= self._Lmask
            Wm |= self._Wmask
        self._Lmask, self._Wmask = Lm, Wm
        nv = Lm.shape[0]
        self.Lfirst = np.ascontiguousarray([int(np.argmax(Lm[i, : i + 1])) for i in range(nv)], np.int64)
        rows = Wm.any(axis=1)
        self.Wlo = np.ascontiguousarray(np.where(rows, np.argmax(Wm, axis=1), 0), np.int64)
        self.Whi = np.ascontiguousarray(np.where(rows, nv - np.argmax(Wm[:, ::-1], axis=1), 0), np.int64)
        self._pattern_grown = True

    def _gather_factors(self, k0, N):
        """Pack the operators of ``sweeps`` for the stages k0..N-1: values (entries, K) on
        union patterns derived from the factor patterns (all stages if they grew); slot N-1
        holds the link to the terminal stage."""
        ne, nv = self.ecols.size, self.Lint.shape[1]
        K = self.Lint.shape[0]
        if not hasattr(self, "_Hd"):
            z = np.zeros
            self._Hd, self._Zd, self._Ht, self._Zt = z((K, ne, ne)), z((K, nv, ne)), z((ne, ne)), z((nv, ne))
        sw.links(k0, N, self.Li, self.WT, self.WTt, self.ecols, self._Hd, self._Zd, self._Ht, self._Zt)
        grown = getattr(self, "_pattern_grown", True) or not hasattr(self, "_pk")
        if grown:
            Lm, Wm = self._Lmask, self._Wmask
            Zm = (Wm.astype(int) @ Lm.astype(int)).T > 0  # pattern of (W' L^-1)'
            ix = lambda m: tuple(np.ascontiguousarray(a, np.int64) for a in np.nonzero(m))
            self._pk = dict(L=ix(Lm), Y=ix(Lm[:, self.ecols]), D=ix(Wm), Z=ix(Zm))
            self._pv = {n: np.zeros((r.size, K)) for n, (r, _) in self._pk.items()}
            self._pv["H"], self._pv["HT"] = np.zeros((K, ne, ne)), np.zeros((K, ne, ne))  # dense: see sweeps
            self._pattern_grown = False
        t, old = N - 1, getattr(self, "_tslot", -1)
        self._pack(slice(0, self._valid) if grown else slice(k0, t))
        if 0 <= old != t and old < self._valid:
            self._pack(slice(old, old + 1))  # the previous terminal link slot is interior again
        pk, pv, e = self._pk, self._pv, self.ecols
        pv["L"][:, t] = self.Li[t][pk["L"]]
        pv["Y"][:, t] = self.Li[t][pk["Y"][0], e[pk["Y"][1]]]
        pv["D"][:, t] = self.WTt[pk["D"]]
        pv["H"][t], pv["HT"][t] = self._Ht, self._Ht.T
        pv["Z"][:, t] = self._Zt[pk["Z"]]
        self._tslot = t
        self._fargs = (tuple(a for n in "LYD" for a in (pv[n],) + pk[n]) + (pv["H"], pv["HT"], pv["Z"]) + pk["Z"]
                       + (self.LiN, self.LiNT, self.ecols))

    def _pack(self, sl):
        """Packed values of the interior operators of stages sl."""
        if sl.start >= sl.stop:
            return
        pk, pv, e = self._pk, self._pv, self.ecols
        pv["L"][:, sl] = self.Li[sl][:, pk["L"][0], pk["L"][1]].T
        pv["Y"][:, sl] = self.Li[sl][:, pk["Y"][0], e[pk["Y"][1]]].T
        pv["D"][:, sl] = self.WT[sl][:, pk["D"][0], pk["D"][1]].T
        pv["H"][sl], pv["HT"][sl] = self._Hd[sl], self._Hd[sl].transpose(0, 2, 1)
        pv["Z"][:, sl] = self._Zd[sl][:, pk["Z"][0], pk["Z"][1]].T
