"""Integer fixing of the RTK filter with every check a fix must pass before it is output or
held, and a reason for every epoch that stays float.

Per epoch, after the float update (:class:`Fixer.step`):
  1. eligible ambiguities: used this epoch, above the AR elevation mask (``ar_elev_mask_deg``,
     RTKLIB's arelmask), tracked ``min_lock_epochs`` (minlock), no half-cycle flag, GLONASS
     only when :class:`~gnss.rtk.glonass.GlonassAr` allows; at least ``min_fix_sats``
     satellites in groups of two or more (minfixsats);
  2. LAMBDA with the ratio test and the success-rate gate; partial fixing drops the least
     stable ambiguities first (tracked fewer than STABLE_LOCK epochs), then the lowest;
  3. validation (:mod:`gnss.rtk.validate`): fixed phase residuals, fixed vs float within
     ``fix_float_sigma``, no jump of the fixed-minus-float offset since the previous fix
     (``jump_sigma``, ``jump_min_m``), and, over the fixed epochs, the code double
     differences around the fixed solution (``code_check_sigma``, ``code_check_min_m``);
  4. fix-and-hold feeds the fix back only after ``hold_after`` validated fixes in a row with
     ``min_hold_sats`` satellites (minholdsats).
A float epoch's ``reason`` is "category: detail" with the categories of :data:`REASONS`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gnss.rtk.ar import ArOutcome, dd_ambiguity_map, dd_ambiguity_pairs, resolve_state
from gnss.rtk.dd import SingleDiff
from gnss.rtk.glonass import GlonassAr
from gnss.rtk.options import RtkOptions
from gnss.rtk.validate import (CodeMonitor, fixed_float_distance, jump_distance, largest_variance,
                               residual_outliers)

# Categories of a float (or no-fix) reason, the text before the first colon.
REASONS = ("ar off", "no base", "satellites", "slips", "ratio", "success rate", "validation",
           "jump", "code check", "lambda", "spp")
STABLE_LOCK = 10   # epochs of tracking after which an ambiguity counts as stable for PAR
RESIDUAL_RETRIES = 2  # fixes retried without the satellites whose fixed residuals failed


@dataclass
class FixOutcome:
    """What the epoch's solution gets: ``fixed``; state ``x``/``P`` to report; ``ratio``;
    ``quality`` ("fix 12/14" or "float"); ``reason`` for a float; ``held`` whether the fix
    is fed back (:meth:`Fixer.hold` with ``hold_args``, once the solution is out: it changes
    only the state the next epoch starts from); ``reset_all`` the ambiguities must all be
    reset (a held fix failed)."""

    fixed: bool
    x: np.ndarray
    P: np.ndarray
    ratio: float = 0.0
    quality: str = "float"
    reason: str = ""
    held: bool = False
    reset_all: bool = False
    hold_args: tuple | None = None


def ar_category(reason: str) -> str:
    """Category of a :func:`gnss.ambiguity.resolve` failure text."""
    head = reason.split(";")[1] if reason.startswith("no subset") and ";" in reason else reason
    if "success rate" in head:
        return "success rate"
    if "ratio" in head:
        return "ratio"
    return "lambda"


class Fixer:
    """AR, validation and hold of one RTK filter (state kept between epochs: the run of
    validated fixes, the previous fix for the jump test, the code monitor)."""

    def __init__(self, opt: RtkOptions, glonass: GlonassAr, stats: dict) -> None:
        self.opt = opt
        self.glonass = glonass
        self.stats = stats
        self.nfix = 0              # validated fixes in a row
        self.ar_sats = 0
        # previous fix: (fixed - float offset, its covariance, largest_variance of that)
        self._prev: tuple[np.ndarray, np.ndarray, float] | None = None
        self._confirm = 0          # fixes still to agree before output, after a jump
        self.code = CodeMonitor(opt.code_check_sigma, opt.code_check_min_m,
                                opt.code_check_tau_s)

    def restart(self) -> None:
        """The filter restarted (new position, no ambiguities): forget the fix history."""
        self.nfix = 0
        self._prev = None
        self._confirm = 0
        self.code.reset()

    def _eligible(self, st, sd: SingleDiff, used: np.ndarray, exclude=()) -> np.ndarray:
        opt = self.opt
        keys = sd.keys()
        elig = used & (sd.el >= math.radians(opt.ar_elev_mask_deg))
        if exclude:
            elig &= ~np.isin(sd.sat, list(exclude))
        for i in np.flatnonzero(elig).tolist():
            k = keys[i]
            inf = st.info[k]
            if inf.half_cycle or inf.lock < opt.min_lock_epochs or \
                    (k[0][0] == "R" and not self.glonass.eligible(k[1])):
                elig[i] = False
        idx = np.flatnonzero(elig)
        # Groups with a single eligible satellite contribute no DD: do not count them.
        return idx[np.bincount(sd.group[idx], minlength=len(sd.groups))[sd.group[idx]] >= 2]

    def step(self, st, sd: SingleDiff, used: np.ndarray, dd: dict, t: float) -> FixOutcome:
        """Fix the state ``st`` (a FilterState after this epoch's float update) if it passes;
        ``dd``: the epoch's double-difference system (:func:`gnss.rtk.dd.dd_system` ``m`` plus
        ``xlin`` and the phase/code variances)."""
        opt = self.opt
        if opt.ar == "off":
            return FixOutcome(False, st.x, st.P, reason="ar off: integer fixing disabled")
        out, why = self._resolve(st, sd, used)
        # A satellite whose phase does not fit the fixed solution (multipath, an undetected
        # slip) spoils the whole fix: retry without it, as partial AR would have.
        excl: set[str] = set()
        clean = False  # out.x known to pass the residual check (validation need not redo it)
        for _ in range(RESIDUAL_RETRIES):
            if out is None or not out.fixed:
                break
            outliers = residual_outliers(sd, dd, out.x)
            if not outliers:
                clean = True
                break
            excl.add(outliers[0])
            retry, why2 = self._resolve(st, sd, used, excl)
            if retry is None or not retry.fixed:
                break
            out, why = retry, why2
        if out is None:
            self._float()
            return FixOutcome(False, st.x, st.P, reason=why)
        if not out.fixed:
            self._float()
            return FixOutcome(False, st.x, st.P, out.ratio, reason=why)
        bad = self._validate(st, sd, out, dd, t, clean)
        if bad:
            self.stats["fix_rejected_validation"] += 1
            self._float()
            reset = bad.startswith("code check")
            return FixOutcome(False, st.x, st.P, out.ratio, reason=bad, reset_all=reset)
        if not self.glonass.on and opt.glonass_ar == "auto" and \
                self.glonass.test_fixed(sd, used, st, math.radians(opt.ar_elev_mask_deg),
                                        opt.min_lock_epochs, out.x, np.asarray(out.P)):
            self.stats["glonass_ar_on_epoch"] = self.stats["epochs"]
        self.nfix += 1
        self.stats["fixed"] += 1
        res = FixOutcome(True, out.x, out.P, out.ratio,
                         f"fix {out.n_fixed}/{out.n_amb}" + (
                             f", ratio >= {out.ratio:g}" if out.ratio_is_lower_bound else ""))
        if opt.ar == "fix-and-hold" and self.nfix >= opt.hold_after and \
                self.ar_sats >= opt.min_hold_sats:
            self.stats["hold_updates"] += 1
            res.held = True
            res.hold_args = (out.C, out.z, out.pm)
            res.quality += ", held"
        return res

    def hold(self, st, args: tuple) -> None:
        """Fix-and-hold: the fixed DD ambiguities ``args`` (C, z, +1/-1 columns or None) of
        :attr:`FixOutcome.hold_args` as tight measurements of the float state ``st``."""
        C, z, pm = args
        R = np.eye(len(z)) * self.opt.hold_sigma_cycles ** 2
        if pm is not None:
            st.update(C, z - (st.x[pm[0]] - st.x[pm[1]]), R, pm)
        else:
            st.update(C, z - C @ st.x, R)

    def _float(self) -> None:
        self.nfix = 0
        self.stats["float"] += 1

    def _resolve(self, st, sd: SingleDiff, used: np.ndarray, exclude=()
                 ) -> tuple[ArOutcome | None, str]:
        """(LAMBDA outcome, reason if not fixed); outcome None when AR was not attempted.
        ``exclude``: satellites kept out of AR."""
        opt = self.opt
        idx = self._eligible(st, sd, used, exclude)
        n_sats = len(set(sd.sat[idx].tolist()))
        self.ar_sats = n_sats
        keys = sd.keys()
        n_used = int(used.sum())
        fresh = sum(1 for i in np.flatnonzero(used).tolist()
                    if st.info[keys[i]].lock <= 2 and st.info[keys[i]].after_slip)
        if n_sats < opt.min_fix_sats:
            why = f"{n_sats} satellites for AR, fewer than {opt.min_fix_sats}"
            if fresh > 0.3 * n_used:
                return None, f"slips: {fresh} of {n_used} ambiguities just reset; {why}"
            return None, f"satellites: {why}"
        cols = np.array([st.amb[keys[i]] for i in idx], int)
        plus, minus, el = dd_ambiguity_pairs(cols, sd.group[idx], sd.el[idx])
        T, _ = dd_ambiguity_map(cols, sd.group[idx], sd.el[idx], st.x.size)
        lock = np.array([st.info[keys[i]].lock for i in idx], float)
        stable = np.zeros(st.x.size)
        stable[cols] = lock >= STABLE_LOCK
        # a DD is stable when both of its ambiguities are (|T| @ stable == 2)
        pri = np.degrees(el) + 1000.0 * (stable[plus] + stable[minus] >= 2.0)
        is_glo = sd.sat[idx].astype("U1") == "R"
        off = self.glonass.offsets(T, cols, sd.lam[idx], sd.slot[idx], is_glo, (plus, minus))
        out = resolve_state(st.x, st.P, T, pri, opt.ratio, opt.ratio_adaptive,
                            opt.min_fix_ambiguities, opt.min_success, opt.partial_ar, off,
                            (plus, minus))
        if out.fixed:
            return out, ""
        if not out.reason or out.n_amb < opt.min_fix_ambiguities:
            return out, f"satellites: {out.reason or 'no DD ambiguities'}"
        cat = ar_category(out.reason)
        if fresh > 0.3 * n_used:
            return out, f"slips: {fresh} of {n_used} ambiguities just reset; {out.reason}"
        return out, f"{cat}: {out.reason}"

    def _validate(self, st, sd: SingleDiff, out: ArOutcome, dd: dict, t: float,
                  clean: bool = False) -> str:
        """'' when the fix passes every check, else the float reason. ``clean``: the phase
        residuals of ``out.x`` were checked already and passed."""
        opt = self.opt
        if self.nfix == 0:
            need_n, need, need_sr = opt.start_rule()
            if out.n_fixed < need_n or out.ratio < need or out.success_rate < need_sr:
                return (f"validation: a first fix needs >= {need_n} "
                        f"ambiguities, ratio >= {need:g} and success rate >= {need_sr:g} (got "
                        f"{out.n_fixed}, ratio {out.ratio:.1f}, success rate "
                        f"{out.success_rate:.6f})")
        outliers = [] if clean else residual_outliers(sd, dd, out.x)
        if outliers:
            return (f"validation: fixed phase residuals beyond 4 sigma "
                    f"({', '.join(outliers[:4])})")
        d = fixed_float_distance(st.x, st.P, out.x, out.P)
        if d > opt.fix_float_sigma:
            return (f"validation: fixed solution {d:.1f} sigma from the float "
                    f"(> {opt.fix_float_sigma:g})")
        offset = out.x[:3] - st.x[:3]
        cov = st.P[:3, :3] - out.P[:3, :3]
        var = largest_variance(cov)   # kept: the next fix's jump test needs it again
        if self._prev is not None:
            prev, prev_cov, prev_var = self._prev
            jump, tol = jump_distance(offset, cov, prev, prev_cov, opt.jump_sigma, opt.jump_min_m,
                                      var, prev_var)
            if jump > tol:
                self._prev = (offset, cov, var)
                self._confirm = opt.jump_confirm
                self.code.reset()
                return (f"jump: fixed solution moved {jump:.3f} m against the float since the "
                        f"previous fix (> {tol:.3f} m)")
        self._prev = (offset, cov, var)
        bad = self.code.add(out.x[:3], sd, dd, t)
        if bad:
            self._prev = None
            return f"code check: {bad}; all ambiguities reset"
        if self._confirm > 0:
            self._confirm -= 1
            return f"jump: fix not yet confirmed ({self._confirm + 1} more agreeing epochs)"
        return ""
