"""Cycle-slip detection per receiver: loss-of-lock flags, lock time, geometry-free jumps and
phase vs. Doppler; a slip resets only the affected (satellite, slot) ambiguity.

The geometry-free combination lam1 L1 - lamk Lk removes geometry and clocks and changes only
slowly with the ionosphere, so a jump beyond ``gf_m`` between epochs is a slip on one of the
two signals: both are reset (which one slipped is not observable). The Doppler test compares
the phase change with the mean Doppler times the interval; the median over the receiver's
satellites is removed first because receiver clock drift and jumps shift every satellite alike.
"""

from __future__ import annotations

import math
import statistics

import numpy as np

from gnss.rtk.zd import ZdObs, slip_flags


class SlipDetector:
    """Memory of one receiver's previous phases: ``detect(zd)`` -> set of slipped keys."""

    def __init__(self, gf_m: float = 0.05, doppler_cycles: float = 0.0) -> None:
        self.gf_m = gf_m
        self.doppler_cycles = doppler_cycles
        # Previous epoch: its time, row index per key, and its cp/dop/lock_s arrays.
        self._t_prev = math.nan
        self._idx: dict[tuple[str, int], int] = {}
        self._arr = (np.zeros(0), np.zeros(0), np.zeros(0))
        self._gf: dict[tuple[str, int], float] = {}
        self.counts = {"lli": 0, "lock": 0, "gf": 0, "doppler": 0}

    def detect(self, zd: ZdObs) -> set:
        t = zd.time.seconds
        keys = zd.keys()
        lli, _half = slip_flags(zd)
        slipped: set = {keys[i] for i in np.flatnonzero(lli)}
        self.counts["lli"] += len(slipped)
        cp_now, dop, lock_s = zd.cp, zd.dop, zd.lock_s
        # Rows seen in the previous epoch (one loop of dict look-ups, the rest vectorized).
        prev = np.array([self._idx.get(k, -1) for k in keys], int)
        cur = np.flatnonzero(prev >= 0)
        dt = t - self._t_prev
        if len(cur) and dt > 0:
            pi = prev[cur]
            cp_p, dop_p, lock_p = (a[pi] for a in self._arr)
            # Lock time went down (tracking restarted) or is shorter than the gap.
            lk = lock_s[cur]
            with np.errstate(invalid="ignore"):
                lost = np.isfinite(lk) & np.isfinite(lock_p) & ((lk < lock_p) | (lk < dt - 0.5))
            for i in cur[lost]:
                if keys[i] not in slipped:
                    self.counts["lock"] += 1
                    slipped.add(keys[i])
            if self.doppler_cycles > 0:
                # RINEX: positive Doppler = approaching = phase (range) decreasing.
                dn = dop[cur]
                ok = np.isfinite(dn) & np.isfinite(dop_p)
                dev = (cp_now[cur] - cp_p) + 0.5 * (dn + dop_p) * dt
                rows, dev = cur[ok], dev[ok]
                slot = zd.slot[rows]
                # Per slot: a receiver clock drift or jump shifts every phase of a band by
                # the same number of cycles (c dt / lambda); at least 3 satellites make the
                # median robust.
                for f in np.unique(slot):
                    sel = slot == f
                    if sel.sum() < 3:
                        continue
                    d = dev[sel]
                    med = statistics.median(d.tolist())  # numpy's: same value, 10x the cost
                    for i in rows[sel][np.abs(d - med) > self.doppler_cycles]:
                        if keys[i] not in slipped:
                            self.counts["doppler"] += 1
                            slipped.add(keys[i])
        # Geometry-free between slot 0 and each other slot of the same satellite.
        lam_cp = (zd.lam * cp_now).tolist()
        first: dict[str, int] = {}
        for i, (s, f) in enumerate(keys):
            if f == 0:
                first[s] = i
        gf_now: dict[tuple[str, int], float] = {}
        for i, (s, f) in enumerate(keys):
            j = first.get(s)
            if f == 0 or j is None:
                continue
            g = lam_cp[j] - lam_cp[i]
            gf_now[(s, f)] = g
            gp = self._gf.get((s, f))
            if gp is not None and abs(g - gp) > self.gf_m:
                if (s, f) not in slipped or (s, 0) not in slipped:
                    self.counts["gf"] += 1
                slipped.add((s, f))
                slipped.add((s, 0))
        self._gf = gf_now
        self._t_prev = t
        self._idx = {k: i for i, k in enumerate(keys)}
        self._arr = (cp_now, dop, lock_s)
        return slipped
