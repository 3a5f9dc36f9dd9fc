"""Carrier-smoothed code (Hatch filter) for single point positioning, per satellite and signal.

Each pseudorange P_k is smoothed with a phase observable that follows the same geometry and
the same ionosphere as the code, so the filter does not diverge:

    Phi_k = L_k + 2 (f_a / f_k)^2 I_a,     I_a = (L_a - L_b) / ((f_a / f_b)^2 - 1)        [m]

with L in metres, (a, b) the first two bands of the satellite that have phase (the ionosphere
pair). Phi_k changes like rho + I_k + T + clocks, i.e. like the code, up to a constant.
Then ``Ps(t) = P(t) / n + (n - 1) / n (Ps(t-1) + Phi(t) - Phi(t-1))``, n = min(epochs since
reset, window / interval). A satellite with phase on one band only is smoothed with its own
phase (code-carrier divergence 2 dI/dt x window) over the shorter ``window_single_s``.

A signal restarts (n = 1, raw code) on: loss-of-lock indicator, lock time going down, a gap
longer than ``max_gap_s``, receiver power-failure epochs, a code-minus-phase jump larger than
``jump_m`` (cycle slip, receiver clock step on one observable only), or, where Doppler is
given, a phase change inconsistent with the integrated Doppler by more than ``doppler_tol_cycles``.
A restart of an ionosphere-pair signal restarts every signal of that satellite (their Phi uses it).

Stateful only where it is real: one record per (satellite, signal). Feed epochs in time order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from gnss.obs import CLIGHT, Epoch, SatObs, carrier_frequency


@dataclass(frozen=True, slots=True)
class SmoothingOptions:
    """``window_s``: Hatch window [s] with a dual-frequency (divergence-free) phase;
    ``window_single_s``: window [s] when only one band has phase (ionospheric divergence);
    ``max_gap_s``: longer gaps between observations of a signal restart it;
    ``jump_m``: restart when the new code is further than this [m] from the prediction;
    ``doppler_tol_cycles``: restart when the phase change differs from the integrated mean
    Doppler by more than this [cycles] (only where the receiver gives Doppler);
    ``gf_jump_m`` + ``gf_rate_mps`` x gap: restart the satellite when its geometry-free phase
    L_a - L_b [m] moves more than this (a slip of a few cycles, invisible to the code test,
    would bias Phi by ~0.75 m per L2 cycle; the ionosphere moves it by mm/s)."""

    window_s: float = 100.0
    window_single_s: float = 30.0
    max_gap_s: float = 30.0
    jump_m: float = 15.0
    doppler_tol_cycles: float = 5.0
    gf_jump_m: float = 0.15
    gf_rate_mps: float = 0.01

    def __post_init__(self) -> None:
        for name in ("window_s", "window_single_s", "max_gap_s", "jump_m", "doppler_tol_cycles",
                     "gf_jump_m", "gf_rate_mps"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"SmoothingOptions.{name} = {v!r}: must be finite and > 0")


@dataclass(slots=True)
class _Track:
    t: float            # time of the last update [s]
    ps: float           # smoothed code [m]
    phi: float          # divergence-free phase proxy [m]
    n: int              # epochs since the restart
    lock: float         # last lock time [s] (NaN unknown)
    cp: float           # last raw phase [cycles]
    dop: float          # last Doppler [Hz] (NaN if none)
    dual: bool          # phi uses the dual-frequency ionosphere
    pair: tuple[str, str] | None
    gf: float = math.nan  # geometry-free phase L_a - L_b [m] of the pair


@dataclass(frozen=True, slots=True)
class SmoothingStats:
    """Counts since the smoother was created: ``updates`` smoothed signal epochs, and the
    restarts by cause (``lli``, ``lock``, ``gap``, ``jump``, ``doppler``, ``gf``, ``flag``,
    ``pair``)."""

    updates: int
    restarts: dict[str, int]


class CodeSmoother:
    """Hatch filter over successive :class:`Epoch` s of one receiver.

    ``smooth(epoch)`` returns ``(smoothed_epoch, n)``: a copy of ``epoch`` whose pseudoranges
    are carrier-smoothed (signals without phase keep their raw code), and per (sat, code) the
    number of epochs averaged (1 = raw). The input epoch is not modified.
    """

    def __init__(self, opts: SmoothingOptions = SmoothingOptions()):
        self.opts = opts
        self._tracks: dict[tuple[str, str], _Track] = {}
        self._t_last: float | None = None
        self._interval: float | None = None
        self._updates = 0
        self._restarts = {k: 0 for k in ("lli", "lock", "gap", "jump", "doppler", "gf",
                                         "flag", "pair")}

    @property
    def stats(self) -> SmoothingStats:
        return SmoothingStats(self._updates, dict(self._restarts))

    def reset(self) -> None:
        self._tracks.clear()
        self._t_last = None

    def smooth(self, epoch: Epoch) -> tuple[Epoch, dict[tuple[str, str], int]]:
        t = epoch.time.seconds
        if self._t_last is not None and t <= self._t_last:
            # Repeated or older epoch (reused base epochs, unsorted input): no smoothing, and
            # the state restarts so that the time order is valid again.
            self.reset()
        if epoch.flag == 1 and self._tracks:
            self._restarts["flag"] += len(self._tracks)
            self._tracks.clear()
        if self._t_last is not None:
            dt = t - self._t_last
            self._interval = dt if self._interval is None else min(self._interval, dt)
        self._t_last = t
        out = Epoch(time=epoch.time, flag=epoch.flag, clock_offset_s=epoch.clock_offset_s,
                    station_id=epoch.station_id, source=epoch.source)
        counts: dict[tuple[str, str], int] = {}
        seen = set()
        for sat, so in epoch.sats.items():
            new = SatObs(sat, glo_fcn=so.glo_fcn)
            smoothed = self._smooth_sat(sat, so, t, counts)
            for code, sig in so.signals.items():
                seen.add((sat, code))
                ps = smoothed.get(code)
                new.signals[code] = sig if ps is None else replace(sig, pr=ps)
            out.sats[sat] = new
        # Signals unseen for longer than a gap restart when they come back: drop them now.
        for key in [k for k in self._tracks if k not in seen
                    and t - self._tracks[k].t > self.opts.max_gap_s]:
            del self._tracks[key]
            self._restarts["gap"] += 1
        return out, counts

    # --------------------------------------------------------------------------------------
    def _smooth_sat(self, sat: str, so: SatObs, t: float, counts) -> dict[str, float]:
        """Smoothed code [m] per signal code of one satellite."""
        lam: dict[str, float] = {}
        freq: dict[str, float] = {}
        for code, s in so.signals.items():
            f = carrier_frequency(sat, code, so.glo_fcn)
            if math.isfinite(f) and math.isfinite(s.pr) and s.pr > 1e6 and math.isfinite(s.cp):
                freq[code], lam[code] = f, CLIGHT / f
        if not freq:
            return {}
        # Ionosphere pair: the two signals with phase on different bands, lowest band digit
        # first (L1/E1/B1 before the others) so the pair is stable from epoch to epoch.
        codes = sorted(freq, key=lambda c: (c[0], c))
        pair = None
        for c in codes[1:]:
            if abs(freq[c] - freq[codes[0]]) > 1e6:
                pair = (codes[0], c)
                break
        iono_a = None
        gf = math.nan
        restart_all = None
        if pair is not None:
            a, b = pair
            gf = so.signals[a].cp * lam[a] - so.signals[b].cp * lam[b]
            iono_a = gf / ((freq[a] / freq[b]) ** 2 - 1.0)
            # A restart of a pair signal restarts the whole satellite (its Phi uses it).
            for c in pair:
                if self._restart_cause(sat, c, so, t, lam[c], True, pair) is not None:
                    restart_all = "pair"
            tr_a = self._tracks.get((sat, a))
            if restart_all is None and tr_a is not None and tr_a.pair == pair:
                tol = self.opts.gf_jump_m + self.opts.gf_rate_mps * (t - tr_a.t)
                if abs(gf - tr_a.gf) > tol:
                    restart_all = "gf"
        out: dict[str, float] = {}
        for code in codes:
            s = so.signals[code]
            dual = iono_a is not None
            phi = s.cp * lam[code] + (2.0 * (freq[pair[0]] / freq[code]) ** 2 * iono_a
                                      if dual else 0.0)
            key = (sat, code)
            cause = self._restart_cause(sat, code, so, t, lam[code], dual, pair if dual else None)
            tr = self._tracks.get(key)
            if cause is None and restart_all and tr is not None:
                cause = restart_all
            if cause is None and tr is not None:
                pred = tr.ps + (phi - tr.phi)
                if abs(s.pr - pred) > self.opts.jump_m:
                    cause = "jump"
            if tr is None or cause is not None:
                if cause is not None and tr is not None:
                    self._restarts[cause] += 1
                self._tracks[key] = _Track(t, s.pr, phi, 1, s.lock_s, s.cp, s.dop, dual,
                                           pair if dual else None, gf)
                counts[key] = 1
                out[code] = s.pr
                continue
            window = self.opts.window_s if dual else self.opts.window_single_s
            n_max = max(1, int(round(window / (self._interval or 1.0))))
            n = min(tr.n + 1, n_max)
            ps = s.pr / n + (n - 1) / n * (tr.ps + phi - tr.phi)
            tr.t, tr.ps, tr.phi, tr.n, tr.lock, tr.cp, tr.dop, tr.gf = (t, ps, phi, n, s.lock_s,
                                                                        s.cp, s.dop, gf)
            self._updates += 1
            counts[key] = n
            out[code] = ps
        return out

    def _restart_cause(self, sat, code, so, t, lam, dual, pair) -> str | None:
        """Why the track of (sat, code) cannot continue at ``t`` (None: it can, or is new)."""
        tr = self._tracks.get((sat, code))
        if tr is None:
            return None
        s = so.signals[code]
        if s.slip:
            return "lli"
        dt = t - tr.t
        if dt > self.opts.max_gap_s:
            return "gap"
        if math.isfinite(s.lock_s) and math.isfinite(tr.lock) and (
                s.lock_s < tr.lock or s.lock_s < dt - 1e-3):
            return "lock"
        if tr.dual != dual or tr.pair != pair:
            return "pair"
        if math.isfinite(s.dop) and math.isfinite(tr.dop):
            # RINEX sign convention: the phase (range-like) decreases at the Doppler rate.
            expect = -0.5 * (s.dop + tr.dop) * dt
            if abs((s.cp - tr.cp) - expect) > self.opts.doppler_tol_cycles:
                return "doppler"
        return None
