"""Cycle-slip detection per receiver: loss-of-lock flags, half-cycle flag changes, lock time,
geometry-free jumps and phase vs. Doppler; a slip resets only the affected (satellite, slot)
ambiguity.

The geometry-free combination lam1 L1 - lamk Lk removes geometry and clocks and changes only
slowly with the ionosphere, so a jump beyond ``gf_m`` between epochs is a slip on one of the
two signals: both are reset (which one slipped is not observable). The Doppler test compares
the phase change with the mean Doppler times the interval; the median over the receiver's
satellites is removed first because receiver clock drift and jumps shift every satellite alike,
and the tolerance grows with the interval beyond 1 s (:func:`doppler_threshold`).
A change of the half-cycle flag (the receiver resolved, or lost, the half-cycle ambiguity and
may have shifted the phase by half a cycle) is a slip, as in RTKLIB demo5.

No test is trusted blindly: a real slip hits a few satellites now and then, so a test that
fires on most satellites at most epochs (a Doppler of the wrong sign, phases that are not
continuous) is broken for this receiver. Each test keeps the share of satellites it flagged
over the last MONITOR_EPOCHS epochs; once it flagged most of them in at least half of those
epochs it is switched off and the reason kept in ``disabled``.
"""

from __future__ import annotations

import math
import statistics
from collections import deque

import numpy as np

from gnss.rtk.zd import ZdObs, slip_flags

MONITOR_EPOCHS = 20      # epochs over which each test's firing is watched
MONITOR_MIN_ROWS = 3     # an epoch counts for a test only with this many rows checked
_TESTS = ("lock", "half", "doppler", "gf")


def doppler_threshold(cycles: float, dt: float) -> float:
    """The Doppler test's tolerance [cycles] over an interval of ``dt`` seconds: ``cycles`` up
    to 1 s, growing as dt^3 beyond. Why: the test predicts the phase change by the trapezoid
    rule on the two Dopplers, whose error is dt^3/12 times the jerk of the range, and a
    vehicle's jerk does not cancel between satellites. Measured on the simulated M8P car drive
    (gnss.sim.ublox_logs), deviations of unslipped signals, 99.9th percentile: 3.8 cycles at
    1 s, 42 at 2 s, 65 at 3 s, 240 at 5 s; with a fixed 5 cycles, 10-32 % of them flagged at
    2-5 s, every epoch, and the drive at 5 s never fixed (1145 resets in 240 epochs)."""
    return cycles * max(1.0, dt) ** 3


class SlipDetector:
    """Memory of one receiver's previous phases: ``detect(zd)`` -> set of slipped keys.

    ``counts``: slips found per test (lli, half, lock, gf, doppler); ``disabled``: test -> why
    it was switched off (see :meth:`disable`); ``lli_majority_epochs``: epochs whose LLI flags
    were set on most satellites (reported, still obeyed: the receiver says so)."""

    def __init__(self, gf_m: float = 0.05, doppler_cycles: float = 0.0) -> None:
        self.gf_m = gf_m
        self.doppler_cycles = doppler_cycles
        # Previous epoch: its time, row index per key, and its cp/dop/lock_s/half arrays.
        self._t_prev = math.nan
        self._idx: dict[tuple[str, int], int] = {}
        self._arr = (np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, bool))
        self._gf: dict[tuple[str, int], float] = {}
        self.counts = {"lli": 0, "half": 0, "lock": 0, "gf": 0, "doppler": 0}
        self.disabled: dict[str, str] = {}
        self._watch = {t: deque(maxlen=MONITOR_EPOCHS) for t in _TESTS}
        self.lli_majority_epochs = 0

    def state(self) -> tuple:
        """Everything :meth:`detect` changes, for :meth:`restore`."""
        return (self._t_prev, self._idx, self._arr, self._gf, dict(self.counts),
                dict(self.disabled), {t: deque(w, w.maxlen) for t, w in self._watch.items()},
                self.lli_majority_epochs)

    def restore(self, state: tuple) -> None:
        """Back to a :meth:`state`: as if the detections since had not been made."""
        (self._t_prev, self._idx, self._arr, self._gf, counts, disabled, watch,
         self.lli_majority_epochs) = state
        self.counts, self.disabled, self._watch = dict(counts), dict(disabled), watch

    def disable(self, test: str, why: str) -> None:
        """Switch a test ("doppler", "gf", "lock", "half") off for this receiver."""
        if test not in _TESTS:
            raise ValueError(f"slip test {test!r}: expected one of {_TESTS}")
        self.disabled.setdefault(test, why)

    def _watch_test(self, test: str, checked: int, fired: int) -> None:
        if checked < MONITOR_MIN_ROWS or test in self.disabled:
            return
        w = self._watch[test]
        w.append(fired > 0.5 * checked)
        if len(w) == MONITOR_EPOCHS and sum(w) >= MONITOR_EPOCHS // 2:
            self.disable(test, f"fired on most satellites in {sum(w)} of {MONITOR_EPOCHS} "
                               "epochs in a row")

    def detect(self, zd: ZdObs) -> set:
        t = zd.time.seconds
        keys = zd.keys()
        lli, half = slip_flags(zd)
        slipped: set = {keys[i] for i in np.flatnonzero(lli)}
        self.counts["lli"] += len(slipped)
        if len(keys) >= MONITOR_MIN_ROWS and len(slipped) > 0.5 * len(keys):
            self.lli_majority_epochs += 1
        cp_now, dop, lock_s = zd.cp, zd.dop, zd.lock_s
        # Rows seen in the previous epoch (one loop of dict look-ups, the rest vectorized).
        prev = np.array([self._idx.get(k, -1) for k in keys], int)
        cur = np.flatnonzero(prev >= 0)
        dt = t - self._t_prev
        if len(cur) and dt > 0:
            pi = prev[cur]
            cp_p, dop_p, lock_p, half_p = (a[pi] for a in self._arr)
            self._flag("half", keys, cur[half[cur] != half_p], slipped, len(cur))
            # Lock time went down (tracking restarted) or is shorter than the gap.
            lk = lock_s[cur]
            with np.errstate(invalid="ignore"):
                known = np.isfinite(lk) & np.isfinite(lock_p)
                lost = known & ((lk < lock_p) | (lk < dt - 0.5))
            self._flag("lock", keys, cur[lost], slipped, int(known.sum()))
            if self.doppler_cycles > 0:
                self._doppler(zd, keys, cur, cp_p, dop_p, dt, slipped)
        self._geometry_free(zd, keys, slipped)
        self._t_prev = t
        self._idx = zd.index()
        self._arr = (cp_now, dop, lock_s, half)
        return slipped

    def _flag(self, test: str, keys, rows, slipped: set, checked: int) -> None:
        """Add ``rows`` found by ``test`` (``checked`` rows examined) unless it is off."""
        self._watch_test(test, checked, len(rows))
        if test in self.disabled:
            return
        for i in rows.tolist() if hasattr(rows, "tolist") else rows:
            if keys[i] not in slipped:
                self.counts[test] += 1
                slipped.add(keys[i])

    def _doppler(self, zd, keys, cur, cp_p, dop_p, dt, slipped: set) -> None:
        # RINEX: positive Doppler = approaching = phase (range) decreasing.
        thr = doppler_threshold(self.doppler_cycles, dt)
        dn = zd.dop[cur]
        ok = np.isfinite(dn) & np.isfinite(dop_p)
        dev = (zd.cp[cur] - cp_p) + 0.5 * (dn + dop_p) * dt
        rows, dev = cur[ok], dev[ok]
        slot = zd.slot[rows]
        found: list[int] = []
        checked = 0
        # Per slot: a receiver clock drift or jump shifts every phase of a band by the same
        # number of cycles (c dt / lambda); at least 3 satellites make the median robust.
        for f in np.unique(slot):
            sel = slot == f
            if sel.sum() < 3:
                continue
            d = dev[sel]
            checked += int(sel.sum())
            med = statistics.median(d.tolist())  # numpy's: same value, 10x the cost
            found.extend(rows[sel][np.abs(d - med) > thr].tolist())
        self._flag("doppler", keys, found, slipped, checked)

    def _geometry_free(self, zd, keys, slipped: set) -> None:
        """Geometry-free between slot 0 and each other slot of the same satellite."""
        lam_cp = (zd.lam * zd.cp).tolist()
        first: dict[str, int] = {}
        for i, (s, f) in enumerate(keys):
            if f == 0:
                first[s] = i
        gf_now: dict[tuple[str, int], float] = {}
        found, checked = [], 0
        for i, (s, f) in enumerate(keys):
            j = first.get(s)
            if f == 0 or j is None:
                continue
            g = lam_cp[j] - lam_cp[i]
            gf_now[(s, f)] = g
            gp = self._gf.get((s, f))
            if gp is not None:
                checked += 1
                if abs(g - gp) > self.gf_m:
                    found.append((i, j))
        self._gf = gf_now
        self._watch_test("gf", checked, len(found))
        if "gf" in self.disabled:
            return
        for i, j in found:
            if keys[i] not in slipped or keys[j] not in slipped:
                self.counts["gf"] += 1
            slipped.add(keys[i])
            slipped.add(keys[j])
