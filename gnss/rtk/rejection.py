"""Outlier rows of one epoch's double differences, rejected around the RTK Kalman update.

:class:`RowRejector` holds the rows of one :class:`gnss.rtk.RtkSolver` epoch (which phase
and code single differences are still used) and the two tests that drop rows: before the
update each DD innovation against its predicted sigma (:meth:`RowRejector.innovation_test`),
after it each phase row's post-fit residual against its own sigma
(:meth:`RowRejector.update`). Failing rows go one at a time, the worst first, or its group's
reference satellite, or the whole group (:meth:`RowRejector.reject`). Every rejected phase
row counts against its ambiguity (``AmbInfo.rejects``); the solver resets an ambiguity
rejected on 2 consecutive epochs.
"""

from __future__ import annotations

import numpy as np

from gnss.rtk.dd import SingleDiff, dd_system
from gnss.rtk.options import RtkOptions
from gnss.rtk.state import FilterState

MAX_REJECT_PASSES = 8        # one-by-one rejections before all failing rows go at once
NO_DD = "satellites: no double differences (fewer than two satellites in every system)"
ALL_REJECTED = "satellites: every double difference rejected"


class RowRejector:
    """The DD rows of one epoch: single differences ``sd``, their ambiguity ``keys`` and
    state columns ``cols``, of the filter ``st`` (updated in place). Rejections are counted
    in ``stats["rejected_rows"]``; ``xlin`` is the baseline [m, ECEF] the rows were
    linearized at (the prediction)."""

    def __init__(self, st: FilterState, sd: SingleDiff, keys: list, cols: np.ndarray,
                 opt: RtkOptions, stats: dict) -> None:
        self.st, self.sd, self.keys, self.cols, self.opt, self.stats = \
            st, sd, keys, cols, opt, stats
        self.use_l = np.ones(sd.n, bool)
        self.use_p = np.ones(sd.n, bool)
        self.blamed: set[int] = set()   # groups whose reference was blamed this epoch
        self.ref = None                 # each group's reference row in the last system
        self.xlin = st.x[:3].copy()

    def system(self) -> tuple:
        """``(H, v, R, m)`` of the rows still used, at the current state
        (:func:`gnss.rtk.dd.dd_system`)."""
        H, v, R, m = dd_system(self.st.x, self.sd, self.cols, self.use_l, self.use_p)
        self.ref = m["ref"]
        return H, v, R, m

    def innovation_test(self, H, v, R, m) -> tuple | str:
        """Reject rows whose innovation is beyond ``reject_sigma`` sigma (prior covariance
        and the rows' own) or ``max_innovation_m`` [m], starting from the first
        :meth:`system` ``H, v, R, m``: the system of the rows that pass, or why there is
        none (:data:`NO_DD`, :data:`ALL_REJECTED`)."""
        opt, st = self.opt, self.st
        for attempt in range(MAX_REJECT_PASSES + 1):
            if attempt:
                H, v, R, m = self.system()
                if len(v) == 0:
                    return NO_DD
            S_diag = ((H @ st.P) * H).sum(axis=1) + np.diag(R)
            w = np.abs(v) / np.sqrt(S_diag)
            bad = (w > opt.reject_sigma) | (np.abs(v) > opt.max_innovation_m)
            if not bad.any():
                break
            if attempt == MAX_REJECT_PASSES:
                # Still failing after one-by-one rejection: drop every failing row at once
                # rather than update with them (a few metres pulled into the float).
                rows_l, rows_p = m["rows_l"][bad[:m["n_l"]]], m["rows_p"][bad[m["n_l"]:]]
                self.stats["rejected_rows"] += len(rows_l) + len(rows_p)
                self.use_l[rows_l] = False
                self.use_p[rows_p] = False
                for r in rows_l.tolist():
                    st.info[self.keys[r]].rejects += 1
                H, v, R, m = self.system()
                if len(v) == 0:
                    return ALL_REJECTED
                break
            self.stats["rejected_rows"] += 1
            self.reject(m, bad, w)
        return H, v, R, m

    def update(self, H, v, R, m) -> tuple:
        """Kalman update, then the post-fit phase residuals against their sigma: the
        innovation test alone passes gross phase errors whenever the prior position is
        loose (kinematic process noise: metres), and two sets of precise phases that
        disagree (an undetected jump of several satellites) then meet half way. Rows beyond
        ``reject_sigma`` after the update are rejected one by one from the prior state.
        The system of the update kept."""
        st = self.st
        x0, P0 = st.x.copy(), st.P.copy()
        for _ in range(MAX_REJECT_PASSES):
            st.update(H, v, R)
            nl = m["n_l"]
            if nl == 0:
                break
            r = v[:nl] - H[:nl] @ (st.x - x0)
            w = np.zeros(len(v))
            w[:nl] = np.abs(r) / np.sqrt(np.diag(R)[:nl])
            bad = w > self.opt.reject_sigma
            if not bad.any():
                break
            st.x, st.P = x0.copy(), P0.copy()
            self.stats["rejected_rows"] += 1
            self.reject(m, bad, w)
            H, v, R, m = self.system()
        return H, v, R, m

    def reject(self, m: dict, bad: np.ndarray, w: np.ndarray) -> None:
        """Drop the worst row; when most of a group's DDs fail together, blame its reference
        satellite (an undetected slip on the reference spoils every DD of the group). If they
        still fail against the next reference, most of the group jumped at once (an
        undetected slip of many satellites): all its phases are dropped this epoch and its
        ambiguities reset, rather than blaming one reference after the other for ever."""
        sd, use_l = self.sd, self.use_l
        n_l = m["n_l"]
        j = int(np.argmax(np.where(bad, w, -1.0)))
        phase = j < n_l
        rows = m["rows_l"] if phase else m["rows_p"]
        jj = j if phase else j - n_l
        sel = bad[:n_l] if phase else bad[n_l:n_l + m["n_p"]]
        i = rows[jj]
        g = sd.group[i]
        in_g = sd.group[rows] == g
        if in_g.sum() >= 2 and (sel & in_g).sum() > 0.5 * in_g.sum():
            if phase and g in self.blamed:
                for r in np.flatnonzero((sd.group == g) & use_l).tolist():
                    use_l[r] = False
                    self.st.info[self.keys[r]].rejects = 2
                return
            if phase:
                self.blamed.add(g)
            i = self.ref[g]
        mask = use_l if phase else self.use_p
        mask[i] = False
        if phase:
            self.st.info[self.keys[i]].rejects += 1
