"""Receiver-side error processes of the simulator: clock, C/N0 and noise, multipath, tracking
(ambiguities, lock time, cycle slips, outages). One :class:`ReceiverState` per antenna.

All random draws come from the generator handed in, in a fixed order (sorted satellites and
signals), so a seed reproduces a run exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gnss.obs import LLI_HALF_CYCLE, LLI_SLIP


@dataclass(frozen=True, slots=True)
class ErrorModel:
    """What the simulator adds to the geometry. Units: m, s, Hz, dB-Hz.

    Atmosphere: ``iono`` Klobuchar delay (code +, phase -) times ``iono_scale``; ``tropo``
    Saastamoinen delay times ``tropo_scale``. Receiver clock: initial bias ``clock_bias_s``,
    drift ``clock_drift`` [s/s], random-walk densities ``clock_bias_noise`` [s/sqrt(s)] and
    ``clock_drift_noise`` [s/s/sqrt(s)]; ``clock_ms_jumps``: keep the bias within +-0.5 ms by
    1 ms steps, as many receivers do. Noise at ``cn0_ref_dbhz`` (scaled by 10^((ref - C/N0)/20)):
    ``code_sigma_m``, ``phase_sigma_m``, ``doppler_sigma_hz``. Multipath: first-order Gauss-Markov
    with correlation time ``multipath_tau_s`` and amplitudes ``multipath_code_m``,
    ``multipath_phase_m`` at the horizon, falling as exp(-el / 15 deg). Events: ``slip_rate``
    cycle slips per signal per second, ``outage_rate`` per satellite per second, lasting
    ``outage_mean_s`` on average (exponential); ``half_cycle_s``: after (re)acquisition the
    phase may be off by half a cycle (flagged) for this long. ``elev_mask_deg``.
    ``isb_m``: receiver inter-system biases [m] on code and phase, as (system, bias) pairs
    (e.g. (("E", 2.5), ("C", -4.0))); they cancel in double differences within a system.
    ``glonass_code_ifb_m``, ``glonass_phase_icb_m``: GLONASS inter-frequency code and
    inter-channel phase biases [m per frequency channel number k], added k times to that
    satellite's pseudoranges / carrier phases. They do not cancel in GLONASS double differences
    unless the other receiver has the same (receivers of one make do, different makes differ).
    ``blockages``: sky blocked for a while, as (start, end [s GPST], elevation [deg]) triples:
    between start and end every satellite below that elevation is lost (90: a bridge or a
    tunnel, all of them; 40: a street between buildings); tracking restarts after it.
    """

    iono: bool = True
    iono_scale: float = 1.0
    tropo: bool = True
    tropo_scale: float = 1.0
    clock_bias_s: float = 2.0e-4
    clock_drift: float = 5.0e-8
    clock_bias_noise: float = 1.0e-10
    clock_drift_noise: float = 1.0e-11
    clock_ms_jumps: bool = True
    cn0_ref_dbhz: float = 45.0
    code_sigma_m: float = 0.3
    phase_sigma_m: float = 0.002
    doppler_sigma_hz: float = 0.05
    multipath_code_m: float = 0.5
    multipath_phase_m: float = 0.005
    multipath_tau_s: float = 60.0
    slip_rate: float = 0.0
    outage_rate: float = 0.0
    outage_mean_s: float = 5.0
    half_cycle_s: float = 0.0
    elev_mask_deg: float = 10.0
    isb_m: tuple[tuple[str, float], ...] = ()
    glonass_code_ifb_m: float = 0.0
    glonass_phase_icb_m: float = 0.0
    blockages: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self) -> None:
        for name in ("iono_scale", "tropo_scale", "clock_bias_noise", "clock_drift_noise",
                     "code_sigma_m", "phase_sigma_m", "doppler_sigma_hz", "multipath_code_m",
                     "multipath_phase_m", "multipath_tau_s", "slip_rate", "outage_rate",
                     "outage_mean_s", "half_cycle_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"ErrorModel.{name} = {v!r}: must be finite and >= 0")
        if not -90.0 <= self.elev_mask_deg < 90.0:
            raise ValueError(f"ErrorModel.elev_mask_deg = {self.elev_mask_deg!r}: "
                             "expected -90..90 degrees")
        for name in ("glonass_code_ifb_m", "glonass_phase_icb_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"ErrorModel.{name} = {getattr(self, name)!r}: must be finite")
        for item in self.isb_m:
            if len(item) != 2 or not isinstance(item[0], str) or not math.isfinite(item[1]):
                raise ValueError(f"ErrorModel.isb_m item {item!r}: expected (system, metres)")
        for item in self.blockages:
            if len(item) != 3 or not all(math.isfinite(v) for v in item) or item[1] < item[0]:
                raise ValueError(f"ErrorModel.blockages item {item!r}: expected (start s, "
                                 "end s >= start, elevation deg)")
        if abs(self.clock_bias_s) >= 0.1:
            raise ValueError(f"ErrorModel.clock_bias_s = {self.clock_bias_s!r}: "
                             "a receiver clock beyond 100 ms does not fit RTCM MSM ranges")

    @classmethod
    def off(cls, **kw) -> "ErrorModel":
        """No atmosphere, noise, multipath or events; the receiver clock stays (it is part of
        the measurement model every solver estimates)."""
        base = dict(iono=False, tropo=False, clock_bias_noise=0.0, clock_drift_noise=0.0,
                    code_sigma_m=0.0, phase_sigma_m=0.0, doppler_sigma_hz=0.0,
                    multipath_code_m=0.0, multipath_phase_m=0.0)
        base.update(kw)
        return cls(**base)


def cn0_model(el, band_index: int = 0) -> np.ndarray:
    """C/N0 [dB-Hz] from elevation [rad]: 30 dB-Hz at the horizon to 50 at the zenith
    (sqrt(sin el) shape, as patch antennas roll off), 3 dB less on the second signal."""
    s = np.sqrt(np.clip(np.sin(np.asarray(el, dtype=float)), 0.0, 1.0))
    return 30.0 + 20.0 * s - 3.0 * band_index


def multipath_envelope(el) -> np.ndarray:
    return np.exp(-np.asarray(el, dtype=float) / math.radians(15.0))


@dataclass
class Track:
    """Tracking state of one signal: integer ambiguity [cycles], lock start [s GPST], the two
    multipath processes (unit variance), a pending slip flag, half-cycle offset."""

    ambiguity: int
    lock_start: float
    mp_code: float
    mp_phase: float
    ever: bool = True
    flag: int = 0
    half: float = 0.0


@dataclass
class ReceiverState:
    """Clock and tracks of one antenna's receiver. ``clock`` = (bias [s], drift [s/s]) at the
    last true time ``t_last`` [s GPST]."""

    errors: ErrorModel
    rng: np.random.Generator
    bias: float
    drift: float
    t_last: float | None = None
    tracks: dict[str, dict[str, Track]] = field(default_factory=dict)   # sat -> code -> track
    seen: set = field(default_factory=set)
    outage_until: dict[str, float] = field(default_factory=dict)
    ms_jumps: int = 0

    def advance_clock(self, t_tag: float) -> float:
        """Clock bias [s] at receiver time ``t_tag`` [s]: propagate the random walk to the true
        time t_tag - bias (one fixed-point step suffices: the drift is below 1e-6)."""
        e = self.errors
        if self.t_last is not None:
            dt = (t_tag - self.bias) - self.t_last
            if dt > 0:
                wd = self.rng.normal(0.0, 1.0) * e.clock_drift_noise * math.sqrt(dt)
                wb = self.rng.normal(0.0, 1.0) * e.clock_bias_noise * math.sqrt(dt)
                self.bias += self.drift * dt + wb
                self.drift += wd
        if e.clock_ms_jumps and abs(self.bias) > 0.5e-3:
            self.bias -= math.copysign(1e-3, self.bias)
            self.ms_jumps += 1
        self.t_last = t_tag - self.bias
        return self.bias

    def in_outage(self, sat: str, t: float, dt: float) -> bool:
        """True while ``sat`` is in a (possibly just drawn) outage at true time ``t``."""
        until = self.outage_until.get(sat)
        if until is not None and t < until:
            return True
        e = self.errors
        if e.outage_rate > 0 and self.rng.random() < e.outage_rate * dt:
            self.outage_until[sat] = t + self.rng.exponential(e.outage_mean_s)
            self._drop(sat)
            return True
        return False

    def blocked(self, t: float, el_deg: float) -> bool:
        """True if a blockage hides a satellite at elevation ``el_deg`` at true time ``t``."""
        return any(a <= t < b and el_deg < e for a, b, e in self.errors.blockages)

    def _drop(self, sat: str) -> None:
        self.tracks.pop(sat, None)

    def lose(self, sat: str) -> None:
        """The satellite is not tracked this epoch (set, masked): its tracks end."""
        self._drop(sat)

    def track(self, sat: str, code: str, t: float, dt: float, init_cycles: float,
              first_epoch: bool) -> Track:
        """The track of (sat, code) at true time ``t`` [s], created on (re)acquisition with an
        ambiguity that puts the phase within a few hundred cycles of the code, as receivers
        do; a cycle slip is drawn at ``slip_rate``. ``first_epoch``: the receiver was already
        tracking before the simulation started (lock time drawn, no LLI)."""
        e = self.errors
        key = (sat, code)
        per_sat = self.tracks.setdefault(sat, {})
        tr = per_sat.get(code)
        rng = self.rng
        if tr is None:
            amb = int(round(init_cycles)) + int(rng.integers(-200, 201))
            lock0 = t - (rng.uniform(30.0, 600.0) if first_epoch else 0.0)
            tr = Track(amb, lock0, rng.normal(), rng.normal())
            if key in self.seen:
                tr.flag = LLI_SLIP
            if e.half_cycle_s > 0 and not first_epoch and rng.random() < 0.5:
                tr.half = 0.5
            per_sat[code] = tr
            self.seen.add(key)
            return tr
        tr.flag = 0
        if e.slip_rate > 0 and rng.random() < e.slip_rate * dt:
            jump = int(rng.integers(1, 50)) * (1 if rng.random() < 0.5 else -1)
            tr.ambiguity += jump
            tr.lock_start = t
            tr.flag = LLI_SLIP
        a = math.exp(-dt / e.multipath_tau_s) if e.multipath_tau_s > 0 else 0.0
        q = math.sqrt(max(1.0 - a * a, 0.0))
        tr.mp_code = a * tr.mp_code + q * rng.normal()
        tr.mp_phase = a * tr.mp_phase + q * rng.normal()
        return tr

    def half_cycle(self, tr: Track, t: float) -> tuple[float, int]:
        """(phase offset [cycles], LLI bits) of the half-cycle state at true time ``t``."""
        e = self.errors
        if e.half_cycle_s > 0 and t - tr.lock_start < e.half_cycle_s:
            return tr.half, LLI_HALF_CYCLE
        return 0.0, 0
