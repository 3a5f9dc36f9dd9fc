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

import numpy as np

from .zd import ZdObs, slip_flags


class SlipDetector:
    """Memory of one receiver's previous phases: ``detect(zd)`` -> set of slipped keys."""

    def __init__(self, gf_m: float = 0.05, doppler_cycles: float = 0.0) -> None:
        self.gf_m = gf_m
        self.doppler_cycles = doppler_cycles
        self._prev: dict[tuple[str, int], tuple[float, float, float, float]] = {}
        self._gf: dict[tuple[str, int], float] = {}
        self.counts = {"lli": 0, "lock": 0, "gf": 0, "doppler": 0}

    def detect(self, zd: ZdObs) -> set:
        t = zd.time.seconds
        keys = zd.keys()
        lli, _half = slip_flags(zd)
        # Python floats: indexing numpy arrays element by element costs more than the test.
        lock_s, dop, cp_now, lam = (zd.lock_s.tolist(), zd.dop.tolist(), zd.cp.tolist(),
                                    zd.lam.tolist())
        slipped: set = set()
        for k, f in zip(keys, lli.tolist()):
            if f:
                slipped.add(k)
                self.counts["lli"] += 1
        # Lock time went down (tracking restarted) or is shorter than the gap.
        dop_dev = []
        for i, k in enumerate(keys):
            prev = self._prev.get(k)
            if prev is None:
                continue
            tp, cp, dp, lp = prev
            dt = t - tp
            lk = lock_s[i]
            if math.isfinite(lk) and math.isfinite(lp) and dt > 0 and (lk < lp or lk < dt - 0.5):
                if k not in slipped:
                    self.counts["lock"] += 1
                slipped.add(k)
            if self.doppler_cycles > 0 and dt > 0 and math.isfinite(dop[i]) and math.isfinite(dp):
                # RINEX: positive Doppler = approaching = phase (range) decreasing.
                dop_dev.append((k, (cp_now[i] - cp) + 0.5 * (dop[i] + dp) * dt))
        # Per slot: a receiver clock drift or jump shifts every phase of a band by the same
        # number of cycles (c dt / lambda); at least 3 satellites make the median robust.
        for slot in {k[1] for k, _ in dop_dev}:
            part = [(k, d) for k, d in dop_dev if k[1] == slot]
            if len(part) < 3:
                continue
            med = float(np.median([d for _, d in part]))
            for k, d in part:
                if abs(d - med) > self.doppler_cycles:
                    if k not in slipped:
                        self.counts["doppler"] += 1
                    slipped.add(k)
        # Geometry-free between slot 0 and each other slot of the same satellite.
        first: dict[str, int] = {}
        for i, (s, f) in enumerate(keys):
            if f == 0:
                first[s] = i
        gf_now: dict[tuple[str, int], float] = {}
        for i, (s, f) in enumerate(keys):
            j = first.get(s)
            if f == 0 or j is None:
                continue
            g = lam[j] * cp_now[j] - lam[i] * cp_now[i]
            gf_now[(s, f)] = g
            gp = self._gf.get((s, f))
            if gp is not None and abs(g - gp) > self.gf_m:
                if (s, f) not in slipped or (s, 0) not in slipped:
                    self.counts["gf"] += 1
                slipped.add((s, f))
                slipped.add((s, 0))
        self._gf = gf_now
        self._prev = {k: (t, cp_now[i], dop[i], lock_s[i]) for i, k in enumerate(keys)}
        return slipped
