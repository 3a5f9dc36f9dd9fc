"""Heave (vertical wave motion) estimation and prediction from vertical accelerometer samples
(thesis 3.5.2): z(t) = Σ_i A_i sin(2π f_i (t - t_ref) + ξ_i), identified from the last M samples.

Method, per component (strongest first, up to `n_components`):
1. FFT of the Hann-windowed, mean-removed acceleration residual; peak bin in [fmin, fmax] with
   log-parabolic sub-bin interpolation.
2. Joint Gauss-Newton least-squares fit of all components found so far (frequency, cos and sin
   amplitudes, constant accelerometer offset) on the actual time stamps.
The least-squares step is why this is not the plain FFT of the thesis: FFT amplitudes are biased
by window scalloping and by leakage between close wave components (7 s and 10 s waves are only
~2 bins apart in a 50 s window), while the fit at the interpolated frequencies is not.
The thesis amplitude formula A = sqrt(2/M Σ z²) equals the fitted A for a single sinusoid.

Heave amplitude comes from the acceleration amplitude: A = A_acc / (2π f)^2 (m, up positive).
Heave has no DC information in acceleration, so z is relative to the mean surface level.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from estimation.heave_kernels import fit as _compiled_fit  # the same fit as _fit below, compiled


@dataclass(frozen=True)
class HeaveComponent:
    """One sinusoid z(t) = amplitude * sin(2π freq (t - t_ref) + phase); Hz, m, rad."""

    freq_hz: float
    amplitude_m: float
    phase_rad: float


@dataclass(frozen=True)
class HeaveEstimate:
    """Heave model at reference time t_ref (s, the newest sample used).

    confidence in [0, 1]: fraction of the window's acceleration variance the fitted sinusoids
    explain, scaled by how full the window is; `trusted` is confidence >= the estimator's
    threshold; `reason` is "ok", "too_few_samples", "partial_window" or "flat_spectrum".
    peak_to_median: strongest spectral peak power over the median power in the band."""

    t_ref: float
    components: tuple
    confidence: float
    trusted: bool
    reason: str
    n_samples: int
    explained_fraction: float
    peak_to_median: float

    def predict(self, t) -> np.ndarray:
        """Heave z (m, up, about the mean level) at time(s) t (s, same scale as t_ref)."""
        tau = np.asarray(t, dtype=float) - self.t_ref
        z = np.zeros_like(tau)
        for c in self.components:
            z += c.amplitude_m * np.sin(2.0 * math.pi * c.freq_hz * tau + c.phase_rad)
        return z

    def predict_horizon(self, dt: float, n: int, t0: float | None = None) -> np.ndarray:
        """z(t0 + k dt) for k = 0..n (the vertical MPC's reference); t0 defaults to t_ref."""
        if not (math.isfinite(dt) and dt > 0) or int(n) != n or n < 0:
            raise ValueError(f"need dt > 0 and integer n >= 0, got dt={dt!r}, n={n!r}")
        t0 = self.t_ref if t0 is None else float(t0)
        return self.predict(t0 + dt * np.arange(int(n) + 1))


def _peak(resid: np.ndarray, window: np.ndarray, fs: float, fmin: float, fmax: float):
    """Interpolated peak frequency (Hz) of resid's spectrum in [fmin, fmax] and peak/median power."""
    n = len(resid)
    spec = np.fft.rfft(resid * window)
    pw = spec.real ** 2 + spec.imag ** 2
    k0 = max(1, int(math.ceil(fmin * n / fs)))
    k1 = min(len(pw) - 2, int(math.floor(fmax * n / fs)))
    if k1 <= k0:
        return None, 0.0
    band = pw[k0:k1 + 1]
    k = k0 + int(np.argmax(band))
    if not pw[k] > 0:  # no power at all (constant data): no peak, and nothing a fit could resolve
        return None, 0.0
    med = float(np.median(band))
    ratio = float(pw[k] / med) if med > 0 else math.inf
    a, b, c = np.log(pw[k - 1:k + 2] + 1e-300)
    den = a - 2.0 * b + c
    delta = 0.5 * (a - c) / den if den < 0 else 0.0
    return (k + max(-0.5, min(0.5, delta))) * fs / n, ratio


def _linear_fit(tau: np.ndarray, a: np.ndarray, w: np.ndarray):
    """Least-squares c0, α, β of a(τ) = c0 + Σ α_i cos(w_i τ) + β_i sin(w_i τ) at fixed w.
    Returns the design matrix transposed, At = [1; cos(w_i τ); sin(w_i τ)] ((1 + 2K, n): one
    contiguous row per column, so every array operation runs along the n samples), c0, α, β and
    the residual."""
    K = len(w)
    At = np.empty((1 + 2 * K, len(tau)))
    At[0] = 1.0
    ph = w[:, None] * tau
    np.cos(ph, out=At[1:1 + K])
    np.sin(ph, out=At[1 + K:])
    coef = np.linalg.solve(At @ At.T, At @ a)
    return At, coef[0], coef[1:1 + K], coef[1 + K:], a - coef @ At


def _fit(tau: np.ndarray, a: np.ndarray, w: np.ndarray, max_iter: int = 6):
    """Gauss-Newton refinement of the frequencies w (rad/s) of a(τ) = c0 + Σ α_i cos(w_i τ) +
    β_i sin(w_i τ); returns (w, alpha, beta, c0, residual). The numpy reference of
    heave_kernels.fit, which the estimator uses."""
    span = tau[-1] - tau[0]
    lim = math.pi / span  # half an FFT bin (rad/s)
    w = w.copy()
    K = len(w)
    At, c0, al, be, resid = _linear_fit(tau, a, w)
    ts = tau * span
    Jt = np.empty((1 + 3 * K, len(tau)))
    for _ in range(max_iter):
        # frequency columns scaled by the window span so the normal matrix is well conditioned
        Jt[:1 + 2 * K] = At
        for i in range(K):
            Jt[1 + 2 * K + i] = ts * (-al[i] * At[1 + K + i] + be[i] * At[1 + i])
        dw = np.linalg.solve(Jt @ Jt.T, Jt @ resid)[1 + 2 * K:] * span
        # never move more than half a bin per iteration: keeps GN in the basin it started in
        w += np.clip(dw, -lim, lim)
        At, c0, al, be, resid = _linear_fit(tau, a, w)
        if np.max(np.abs(dw)) < 1e-6 * lim:
            break
    return w, al, be, c0, resid


def estimate_heave(t, az, *, n_components: int = 1, fmin: float = 0.04, fmax: float = 0.5,
                   min_samples: int = 200, full_samples: int = 1000, min_peak_ratio: float = 10.0,
                   min_confidence: float = 0.5) -> HeaveEstimate:
    """Heave model from samples az (m/s^2, vertical ENU acceleration, gravity removed; a constant
    offset is tolerated) taken at times t (s, strictly increasing, near-uniform).

    Up to n_components sinusoids with frequencies in [fmin, fmax] Hz; a further component is
    only added while its spectral peak stands min_peak_ratio above the median (a flat spectrum
    yields no component; so does constant data, a calm deck: the estimate is then invalid with
    reason "flat_spectrum", not an exception). Raises ValueError for wrong shapes, non-finite or
    non-increasing input."""
    t = np.asarray(t, dtype=float)
    az = np.asarray(az, dtype=float)
    if t.ndim != 1 or az.shape != t.shape:
        raise ValueError(f"t and az must be 1-D of equal length, got shapes {t.shape} and {az.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(az))):
        bad = int(np.count_nonzero(~np.isfinite(t)) + np.count_nonzero(~np.isfinite(az)))
        raise ValueError(f"t/az contain {bad} non-finite values")
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        i = int(np.argmin(np.diff(t) > 0))
        raise ValueError(f"t is not strictly increasing at index {i + 1} ({t[i]} -> {t[i + 1]})")
    _check_params(n_components, fmin, fmax)
    return _estimate_checked(t, az, n_components=n_components, fmin=fmin, fmax=fmax, min_samples=min_samples,
                             full_samples=full_samples, min_peak_ratio=min_peak_ratio, min_confidence=min_confidence)


def _check_params(n_components: int, fmin: float, fmax: float) -> None:
    if n_components < 1 or not (0 < fmin < fmax):
        raise ValueError(f"need n_components >= 1 and 0 < fmin < fmax, got {n_components}, {fmin}, {fmax}")


@lru_cache(maxsize=8)
def _hann(n: int) -> np.ndarray:
    """np.hanning(n), computed once per window length (read-only: it is shared)."""
    w = np.hanning(n)
    w.setflags(write=False)
    return w


def _estimate_checked(t: np.ndarray, az: np.ndarray, *, n_components: int = 1, fmin: float = 0.04,
                      fmax: float = 0.5, min_samples: int = 200, full_samples: int = 1000,
                      min_peak_ratio: float = 10.0, min_confidence: float = 0.5) -> HeaveEstimate:
    """estimate_heave on input already known good (1-D float arrays, finite, t strictly
    increasing; parameters checked): HeaveEstimator's buffer guarantees it, so its 1 Hz refit
    does not re-validate the whole window."""
    n = len(t)
    t_ref = float(t[-1]) if n else math.nan
    if n < max(min_samples, 8):
        return HeaveEstimate(t_ref, (), 0.0, False, "too_few_samples", n, 0.0, 0.0)

    fs = 1.0 / float(np.median(np.diff(t)))
    tau = t - 0.5 * (t[0] + t[-1])  # centred time keeps the fit well conditioned
    a = az - az.mean()
    var_a = float(a @ a) / n
    window = _hann(n)
    w = np.zeros(0)
    resid = a
    first_ratio = 0.0
    al = be = np.zeros(0)
    for k in range(n_components):
        f, ratio = _peak(resid, window, fs, fmin, fmax)
        if k == 0:
            first_ratio = ratio
        if f is None or ratio < min_peak_ratio:
            break
        try:
            w, al, be, _, resid = _compiled_fit(tau, a, np.append(w, 2.0 * math.pi * f), 6)
        except np.linalg.LinAlgError:  # frequencies too close to separate in this window
            break
    if len(w) == 0 or var_a <= 0.0:
        return HeaveEstimate(t_ref, (), 0.0, False, "flat_spectrum", n, 0.0, first_ratio)

    explained = max(0.0, 1.0 - float(resid @ resid) / n / var_a)
    comps = []
    shift = t_ref - 0.5 * (t[0] + t[-1])
    for wi, ai, bi in zip(w, al, be):
        # z = -a / w^2 = -(α cos wτ + β sin wτ) / w^2 = A sin(wτ + ξ): A cos ξ = -β/w², A sin ξ = -α/w²
        amp = math.hypot(ai, bi) / (wi * wi)
        xi = math.atan2(-ai, -bi) + wi * shift  # re-reference the phase from window centre to t_ref
        comps.append(HeaveComponent(float(wi / (2 * math.pi)), float(amp), float((xi + math.pi) % (2 * math.pi) - math.pi)))
    comps.sort(key=lambda c: -c.amplitude_m * (2 * math.pi * c.freq_hz) ** 2)
    coverage = min(1.0, n / full_samples)
    conf = coverage * explained
    if explained < min_confidence:
        reason = "flat_spectrum"
    elif coverage < 1.0:
        reason = "partial_window"
    else:
        reason = "ok"
    return HeaveEstimate(t_ref, tuple(comps), conf, conf >= min_confidence, reason, n, explained, first_ratio)


def vertical_acceleration(accel_flu, quat) -> np.ndarray:
    """Vertical (ENU up) kinematic acceleration (m/s^2) from IMU specific force `accel_flu`
    (N, 3) FLU and attitude `quat` (N, 4) [w,x,y,z] body -> ENU, e.g. the EKF's boat attitude:
    a_up = (R(q) f)_up - g. This is the input estimate_heave expects."""
    f = np.asarray(accel_flu, dtype=float)
    q = np.asarray(quat, dtype=float)
    if f.ndim != 2 or f.shape[1] != 3 or q.shape != (f.shape[0], 4):
        raise ValueError(f"need accel_flu (N, 3) and quat (N, 4), got {f.shape} and {q.shape}")
    w, x, y, z = q.T
    n = np.sqrt(w * w + x * x + y * y + z * z)
    if not np.all(np.isfinite(n) & (n > 0)):
        raise ValueError("quat has non-finite or zero rows")
    w, x, y, z = w / n, x / n, y / n, z / n
    # third row of R(q): the up component of a body vector
    up = 2.0 * (x * z - w * y) * f[:, 0] + 2.0 * (y * z + w * x) * f[:, 1] + (1.0 - 2.0 * (x * x + y * y)) * f[:, 2]
    return up - 9.80665


class HeaveEstimator:
    """Streaming front end: keeps the newest `window` samples (thesis: M = 1000 at 20 Hz).

    add() refuses and counts (in `rejected`) non-finite samples and time stamps that do not
    increase; a gap longer than max_gap_s restarts the window (counted as "gap_reset") because
    the sinusoid phase cannot be carried across an unobserved stretch reliably."""

    def __init__(self, window: int = 1000, max_gap_s: float = 1.0, **estimate_kwargs):
        if int(window) != window or window < 8:
            raise ValueError(f"window must be an integer >= 8, got {window!r}")
        if not (math.isfinite(max_gap_s) and max_gap_s > 0):
            raise ValueError(f"max_gap_s must be > 0, got {max_gap_s!r}")
        self.window = int(window)
        self.max_gap_s = max_gap_s
        self.kwargs = {"full_samples": self.window, **estimate_kwargs}
        _check_params(self.kwargs.get("n_components", 1), self.kwargs.get("fmin", 0.04), self.kwargs.get("fmax", 0.5))
        self._t = np.empty(2 * self.window)
        self._a = np.empty(2 * self.window)
        self._n = 0
        self.rejected: Counter = Counter()

    def add(self, t, az) -> None:
        """Append sample(s): scalars or equal-length 1-D arrays (s, m/s^2)."""
        if type(t) is float and type(az) is float:  # the streaming case: no array round trip
            self._add_one(t, az)
            return
        t = np.atleast_1d(np.asarray(t, dtype=float))
        az = np.atleast_1d(np.asarray(az, dtype=float))
        if t.ndim != 1 or az.shape != t.shape:
            raise ValueError(f"t and az must be scalars or 1-D of equal length, got {t.shape} and {az.shape}")
        for ti, ai in zip(t.tolist(), az.tolist()):
            self._add_one(ti, ai)

    def _add_one(self, ti: float, ai: float) -> None:
        if not (math.isfinite(ti) and math.isfinite(ai)):
            self.rejected["nonfinite"] += 1
            return
        if self._n:
            last = self._t[self._n - 1]
            if not ti > last:
                self.rejected["non_monotonic"] += 1
                return
            if ti - last > self.max_gap_s:
                self.rejected["gap_reset"] += 1
                self._n = 0
        if self._n == len(self._t):
            # amortised shift: one copy per `window` samples rather than per sample
            self._t[:self.window] = self._t[self._n - self.window:self._n]
            self._a[:self.window] = self._a[self._n - self.window:self._n]
            self._n = self.window
        self._t[self._n] = ti
        self._a[self._n] = ai
        self._n += 1

    @property
    def n_samples(self) -> int:
        return min(self._n, self.window)

    def estimate(self) -> HeaveEstimate:
        """Heave model from the newest `window` samples."""
        lo = max(0, self._n - self.window)
        # add() only stores finite samples with increasing times, and the parameters were checked
        # at construction: the whole-window validation of estimate_heave is not repeated
        return _estimate_checked(self._t[lo:self._n], self._a[lo:self._n], **self.kwargs)
