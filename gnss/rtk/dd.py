"""Double differences of carrier phase and pseudorange, with their covariance.

Rover and base rows are matched by (satellite, slot) into single differences (rover - base),
then differenced against a reference satellite per group (system, slot, rover code, base code):
the highest-elevation satellite of the group. Mixed tracking modes (e.g. Galileo 1X on one
receiver, 1C on the other) are fine within a group, because the constant phase offset between
two modes is the same for every satellite and cancels in the double difference; across groups
it would not, hence the code pair in the group key.

The DD covariance is built from single-difference variances as D diag(var_sd) D^T (RTKLIB's
ddcov): every DD of a group shares the reference satellite's variance off the diagonal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gnss.rtk.zd import ZdModel, ZdObs

SYS_FACTOR = {"G": 1.0, "R": 1.5, "E": 1.0, "C": 1.0, "J": 1.0}


@dataclass
class SingleDiff:
    """Rows common to rover and base (aligned arrays). ``ir``/``ib`` index the rover/base
    ZdObs; ``sd_l``/``sd_p`` single-differenced phase/code residuals [m] at the rover's
    linearization point; ``var_l``/``var_p`` their variances [m^2]; ``el`` rover elevation
    [rad]; ``group`` (n,) int group id; ``groups`` the keys (sys, slot, rcode, bcode)."""

    ir: np.ndarray
    ib: np.ndarray
    sat: np.ndarray
    slot: np.ndarray
    lam: np.ndarray
    sd_l: np.ndarray
    sd_p: np.ndarray
    var_l: np.ndarray
    var_p: np.ndarray
    el: np.ndarray
    los: np.ndarray
    group: np.ndarray
    groups: list

    @property
    def n(self) -> int:
        return len(self.ir)

    def keys(self) -> list[tuple[str, int]]:
        """(sat, slot) per row; made once (filter, fixing and GLONASS AR ask again): read
        only."""
        k = self.__dict__.get("_keys")
        if k is None:
            k = self._keys = list(zip(self.sat.tolist(), self.slot.tolist()))
        return k


def zd_variance(sat: np.ndarray, el: np.ndarray, a: float, b: float,
                fac: np.ndarray | None = None) -> np.ndarray:
    """RTKLIB's zero-difference phase variance fac^2 (a^2 + b^2 / sin^2 el) [m^2]; ``fac``
    the system factors of ``sat`` (:data:`SYS_FACTOR`) when known."""
    if fac is None:
        fac = np.array([SYS_FACTOR.get(s[0], 1.0) for s in sat.tolist()])
    s = np.maximum(np.sin(el), 0.05)
    return fac * fac * (a * a + b * b / (s * s))


def match(rz: ZdObs, rm: ZdModel, bz: ZdObs, bm: ZdModel, elev_mask: float, a: float,
          b: float, code_ratio: float, qzss_as_gps: bool = False) -> SingleDiff:
    """Single differences of the rows both receivers have, above ``elev_mask`` [rad] at both.
    ``qzss_as_gps``: QZSS satellites share the GPS reference (same signals; assumes no
    GPS-QZSS inter-system phase bias between the two receivers)."""
    bidx = bz.index()
    jb = np.array([bidx.get(k, -1) for k in rz.keys()], int)
    ir = np.flatnonzero(jb >= 0)
    ib = jb[ir]
    if len(ir):
        ok = (rm.el[ir] >= elev_mask) & (bm.el[ib] >= elev_mask)
        ir, ib = ir[ok], ib[ok]
    sat = rz.sat[ir]
    slot = rz.slot[ir]
    fac = np.array([SYS_FACTOR.get(s[0], 1.0) for s in sat.tolist()])
    var_r = zd_variance(sat, rm.el[ir], a, b, fac)
    var_b = zd_variance(sat, bm.el[ib], a, b, fac)
    var_l = var_r + var_b
    dd_sys = {"J": "G"} if qzss_as_gps else {}
    keys = [(dd_sys.get(s[0], s[0]), f, rc, bc)
            for s, f, rc, bc in zip(sat.tolist(), slot.tolist(), rz.code[ir].tolist(),
                                    bz.code[ib].tolist())]
    groups = sorted(set(keys))
    gid = {g: k for k, g in enumerate(groups)}
    group = np.array([gid[k] for k in keys], int)
    return SingleDiff(ir, ib, sat, slot, rz.lam[ir], rm.res_l[ir] - bm.res_l[ib],
                      rm.res_p[ir] - bm.res_p[ib], var_l, var_l * code_ratio ** 2, rm.el[ir],
                      rm.los[ir], group, groups)


def references(sd: SingleDiff, usable: np.ndarray) -> np.ndarray:
    """Reference row per group (highest rover elevation among ``usable`` rows); -1 if the
    group has fewer than two usable rows."""
    ng = len(sd.groups)
    ref = np.full(ng, -1, int)
    idx = np.flatnonzero(usable)
    if len(idx) == 0:
        return ref
    # One sort instead of a flatnonzero/argmax per group (a tenth of the DD system's time):
    # by group, elevation descending, then row, so each group's head is argmax's pick (the
    # first of equal maxima). Elevations here are finite (above the mask).
    g = sd.group[idx]
    o = np.lexsort((idx, -sd.el[idx], g))
    head = np.ones(len(o), bool)
    head[1:] = g[o[1:]] != g[o[:-1]]
    gh = g[o[head]]
    ok = np.bincount(g, minlength=ng)[gh] >= 2
    ref[gh[ok]] = idx[o[head]][ok]
    return ref


def dd_operator(sd: SingleDiff, usable: np.ndarray, ref: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """(D, rows): D (m, n_sd) with +1 at each usable non-reference row and -1 at its group's
    reference; ``rows`` (m,) the SD row of each DD's non-reference satellite."""
    rows = np.flatnonzero(usable & (ref[sd.group] >= 0))
    rows = rows[rows != ref[sd.group[rows]]]
    D = np.zeros((len(rows), sd.n))
    D[np.arange(len(rows)), rows] = 1.0
    D[np.arange(len(rows)), ref[sd.group[rows]]] = -1.0
    return D, rows


def dd_covariance(var: np.ndarray, rows: np.ndarray, refs: np.ndarray) -> np.ndarray:
    """D diag(var) D^T of the DD operator with +1 at ``rows`` and -1 at ``refs`` (one pair per
    DD): var[row] + var[ref] on the diagonal, the shared reference's var between DDs of one
    group, 0 across groups. Bit for bit the matrix product (each sum has at most two
    non-zero terms, each exact), without the (m, n_sd) products."""
    C = np.where(refs[:, None] == refs[None, :], var[refs][:, None], 0.0)
    k = np.arange(len(rows))
    C[k, k] = var[rows] + var[refs]
    return C


def dd_system(x: np.ndarray, sd: SingleDiff, cols: np.ndarray, use_l: np.ndarray,
              use_p: np.ndarray):
    """The epoch's double differences for a filter state ``x`` (baseline first, ambiguities
    at columns ``cols`` of the SD rows): H, innovations v = z - h(x), covariance R of the
    phase DDs then the code DDs, and ``m`` describing the blocks: counts ``n_l``/``n_p``,
    DD rows ``rows_l``/``rows_p`` and their references ``refs_l``/``refs_p``, references
    ``ref`` per group (``refs`` the used ones), DD operators ``Dl``/``Dp``, the ambiguity
    part ``Hamb`` of the phase rows, the phase DD variances ``var_l`` [m^2], and the DD
    products Dl/Dp @ -los (``los_l``/``los_p``) and Dl @ sd_l, Dp @ sd_p (``dd_l``/``dd_p``)
    [m].

    Every product with a DD operator is formed as the difference of the two rows it picks:
    with one +1 and one -1 per row that is the matrix product bit for bit, at a fraction of
    the cost (the dense (m, n_sd) products were a third of this function)."""
    ref = references(sd, use_l & use_p)
    Dl, rows_l = dd_operator(sd, use_l, ref)
    Dp, rows_p = dd_operator(sd, use_p, ref)
    nx = x.size
    # Ambiguity part of the phase rows, D (diag(lam) at the SD columns), set directly:
    # +lam of the satellite, -lam of its group's reference.
    k = np.arange(len(rows_l))
    refs_l = ref[sd.group[rows_l]]
    refs_p = ref[sd.group[rows_p]]
    Hamb = np.zeros((len(rows_l), nx))
    Hamb[k, cols[rows_l]] = sd.lam[rows_l]
    Hamb[k, cols[refs_l]] = -sd.lam[refs_l]
    mlos = -sd.los
    los_l = mlos[rows_l] - mlos[refs_l]
    los_p = mlos[rows_p] - mlos[refs_p]
    nl, npr = len(rows_l), len(rows_p)
    H = np.zeros((nl + npr, nx))
    H[:nl] = Hamb
    H[:nl, :3] += los_l
    H[nl:, :3] = los_p
    dd_l = sd.sd_l[rows_l] - sd.sd_l[refs_l]
    dd_p = sd.sd_p[rows_p] - sd.sd_p[refs_p]
    vl = dd_l - Hamb @ x
    R = np.zeros((nl + npr, nl + npr))
    R[:nl, :nl] = dd_covariance(sd.var_l, rows_l, refs_l)
    R[nl:, nl:] = dd_covariance(sd.var_p, rows_p, refs_p)
    m = {"n_l": nl, "n_p": npr, "rows_l": rows_l, "rows_p": rows_p, "refs_l": refs_l,
         "refs_p": refs_p, "ref": ref, "refs": ref[ref >= 0], "Dl": Dl, "Dp": Dp,
         "Hamb": Hamb, "var_l": np.diag(R)[:nl].copy(), "los_l": los_l, "los_p": los_p,
         "dd_l": dd_l, "dd_p": dd_p}
    return H, np.concatenate([vl, dd_p]), R, m
