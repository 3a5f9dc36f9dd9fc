"""When GLONASS (FDMA) ambiguities may be fixed, and the inter-channel biases to remove first.

A GLONASS double difference between satellites on frequency channels k_i and k_ref carries the
difference of the two receivers' inter-channel biases: about linear in the channel, so
c_slot * (k_i - k_ref) cycles. Receivers of one make share them (c = 0, RTKLIB's
gloarmode=on); different makes differ by up to some hundredths of a cycle per channel
(STR24 Trimble NetR9 vs STR17 Septentrio PolaRx5: -0.048 cycle per channel on G1), so a DD
of satellites 4 channels apart is 0.19 cycle off an integer and fixing it as an integer
is wrong.

``glonass_ar`` "auto" measures c instead of assuming it: once the other systems are fixed,
the GLONASS float DDs of the fixed solution are integer + c (k_i - k_ref) to a few
hundredths of a cycle; fitting c per frequency slot on GLO_CHECK_EPOCHS consecutive epochs,
with every residual below GLO_FRAC_CYC, calibrates it (RTKLIB's gloarmode=autocal estimates it
as a filter state instead). AR then fixes T x - c dk to integers.
"""

from __future__ import annotations

import math

import numpy as np

from gnss.obs import CLIGHT
from gnss.rtk.ar import dd_ambiguity_map

GLONASS_AR_MODES = ("off", "on", "auto")

# FDMA carriers: f = F0 + k * DF per slot (G1, G2) [Hz]
_F0 = {0: 1602.0e6, 1: 1246.0e6}
_DF = {0: 0.5625e6, 1: 0.4375e6}

GLO_CHECK_EPOCHS = 10    # consecutive passing epochs before GLONASS enters AR
GLO_FRAC_CYC = 0.05      # largest DD residual [cycles] after removing c dk
GLO_SIGMA_CYC = 0.05     # largest sigma [cycles] of a tested DD ambiguity
GLO_SPREAD_CYC = 0.005   # largest spread of c over the tested epochs [cycles/channel]
ICB_MAX_CYC = 0.1        # |c| searched [cycles/channel]
_GRID = np.arange(-ICB_MAX_CYC, ICB_MAX_CYC + 1e-9, 5e-4)


def channel_numbers(lam: np.ndarray, slot: np.ndarray) -> np.ndarray:
    """GLONASS frequency channel k of rows with wavelength ``lam`` [m] in slot 0 (G1) or 1
    (G2); 0 for other slots."""
    out = np.zeros(len(lam))
    for s, f0 in _F0.items():
        sel = slot == s
        out[sel] = np.round((CLIGHT / lam[sel] - f0) / _DF[s])
    return out


def fit_icb(a: np.ndarray, dk: np.ndarray) -> tuple[float, float]:
    """Inter-channel bias rate c [cycles per channel] with a - c dk closest to integers
    (|c| <= ICB_MAX_CYC, least squares on the nearest integers of the best grid point) and
    the largest remaining distance to an integer [cycles]. NaN, inf when c is not unique:
    fewer than 2 DDs, or all channel steps sharing a factor above 4 (then c + 1/gcd fits as
    well inside the searched range)."""
    dk = np.asarray(dk, float)
    steps = np.abs(dk[dk != 0]).astype(int)
    if len(steps) < 2 or math.gcd(*steps.tolist()) > 4:
        return math.nan, math.inf
    r = a[None, :] - _GRID[:, None] * dk[None, :]
    c0 = _GRID[int(np.argmin(((r - np.round(r)) ** 2).sum(axis=1)))]
    n = np.round(a - c0 * dk)
    c = float(dk @ (a - n) / (dk @ dk))
    return c, float(np.max(np.abs(a - n - c * dk)))


class GlonassAr:
    """GLONASS AR state of one RTK filter: on or not, and the calibrated bias per slot."""

    def __init__(self, mode: str) -> None:
        if mode not in GLONASS_AR_MODES:
            raise ValueError(f"glonass_ar {mode!r}: expected one of {GLONASS_AR_MODES}")
        self.mode = mode
        self.on = mode == "on"
        # slot -> c [cycles per channel] once calibrated; None: biases taken to cancel
        self.icb: dict[int, float] | None = None
        self._hist: list[dict[int, float]] = []
        self.receivers: tuple[str, str] = ("", "")   # as given to set_receivers

    def eligible(self, slot: int) -> bool:
        """Whether GLONASS ambiguities of this frequency slot may be fixed."""
        return self.on and (self.icb is None or slot in self.icb)

    def set_receivers(self, rover: str | None, base: str | None) -> bool:
        """Receiver types of the two logs (RTCM 1033, RINEX REC # / TYPE / VERS; None or ""
        unknown). "auto": the same known type on both sides (case and spacing ignored)
        switches AR on with the biases taken to cancel, without calibration. Returns
        whether AR is on."""
        self.receivers = ((rover or "").strip(), (base or "").strip())
        if self.mode == "auto" and not self.on:
            r, b = (" ".join(x.upper().split()) for x in self.receivers)
            self.on = bool(r) and r == b
        return self.on

    def receiver_note(self) -> str:
        """Why "auto" had to calibrate: which receiver type was missing or different; ''
        when both are known and the same."""
        r, b = self.receivers
        if r and b:
            same = " ".join(r.upper().split()) == " ".join(b.upper().split())
            return "" if same else f"different receiver types (rover {r}, base {b})"
        if not r and not b:
            missing, known = "rover and base", ""
        elif not r:
            missing, known = "rover", f"; base: {b}"
        else:
            missing, known = "base", f"; rover: {r}"
        return (f"{missing} receiver type unknown{known} (the log has no RTCM 1033, RINEX "
                "REC # / TYPE or UBX MON-VER: name it with --rover-receiver/--base-receiver)")

    def offsets(self, T: np.ndarray, cols: np.ndarray, lam: np.ndarray, slot: np.ndarray,
                is_glo: np.ndarray, pm: tuple[np.ndarray, np.ndarray] | None = None
                ) -> np.ndarray | None:
        """Non-integer parts c dk [cycles] of the DD rows of T (state columns ``cols`` of the
        eligible rows with their wavelengths, slots, GLONASS flags); None when all zero.
        ``pm``: the columns of each row's +1 and -1 (:func:`~gnss.rtk.ar.dd_ambiguity_pairs`),
        whose difference is T @ v bit for bit."""
        if self.icb is None or not is_glo.any():
            return None
        v = np.zeros(T.shape[1])
        k = channel_numbers(lam, slot)
        c = np.array([self.icb.get(int(s), 0.0) for s in slot.tolist()])
        v[cols[is_glo]] = (c * k)[is_glo]
        return v[pm[0]] - v[pm[1]] if pm is not None else T @ v

    def test_fixed(self, sd, used: np.ndarray, st, el_mask: float, min_lock: int,
                   x: np.ndarray, P: np.ndarray) -> bool:
        """:meth:`test` on the GLONASS float DDs of a fixed solution (x, P) of the other
        systems: the used GLONASS rows of ``sd`` (a :class:`~gnss.rtk.dd.SingleDiff`) above
        ``el_mask`` [rad], tracked ``min_lock`` epochs, without half-cycle flags, in the
        filter state ``st``. Returns whether AR is on."""
        keys = sd.keys()
        idx = np.array([i for i in np.flatnonzero(used & (sd.el >= el_mask)).tolist()
                        if keys[i][0][0] == "R" and not st.info[keys[i]].half_cycle
                        and st.info[keys[i]].lock >= min_lock], int)
        if len(idx) < 3:
            return self.on
        cols = np.array([st.amb[keys[i]] for i in idx], int)
        T, _ = dd_ambiguity_map(cols, sd.group[idx], sd.el[idx], x.size)
        k = np.zeros(x.size)
        k[cols] = channel_numbers(sd.lam[idx], sd.slot[idx])
        slot = np.zeros(x.size)
        slot[cols] = sd.slot[idx]
        sig = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", T, P, T), 0.0))
        # both columns of a DD row are in one slot: |T| @ slot = 2 slot
        return self.test(T @ x, sig, T @ k, np.abs(T) @ slot / 2.0)

    def test(self, a: np.ndarray, sig: np.ndarray, dk: np.ndarray, dd_slot: np.ndarray) -> bool:
        """One fixed epoch's GLONASS float DDs ``a`` [cycles], their sigmas, channel steps and
        slots: counts passing epochs and switches AR on (with the mean c) after
        GLO_CHECK_EPOCHS in a row that agree on c. Returns whether AR is on."""
        est: dict[int, float] = {}
        ok = len(a) > 0 and bool(np.all(sig < GLO_SIGMA_CYC))
        for s in np.unique(dd_slot).tolist() if ok else []:
            sel = dd_slot == s
            c, worst = fit_icb(a[sel], dk[sel])
            if not worst < GLO_FRAC_CYC:
                ok = False
                break
            est[int(s)] = c
        if not ok:
            self._hist.clear()
            return self.on
        self._hist.append(est)
        self._hist = self._hist[-GLO_CHECK_EPOCHS:]
        if len(self._hist) == GLO_CHECK_EPOCHS and all(h.keys() == est.keys() for h in self._hist):
            cs = {s: [h[s] for h in self._hist] for s in est}
            if all(max(v) - min(v) < GLO_SPREAD_CYC for v in cs.values()):
                self.icb = {s: float(np.mean(v)) for s, v in cs.items()}
                self.on = True
        return self.on
