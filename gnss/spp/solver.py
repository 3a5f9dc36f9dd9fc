"""Single point positioning: weighted least squares on code pseudoranges (thesis Algorithm 9),
RAIM fault detection and exclusion, DOPs, and Doppler velocity.

State: ECEF position [m], the receiver clock of the first used system [m] and one
inter-system bias [m] per further system (GLONASS's also absorbs its inter-frequency biases).
The satellite positions depend only on the pseudoranges (see :func:`gnss.models.orbit.transmit_states`),
so they are computed once per epoch; each Gauss-Newton iteration re-evaluates what depends on the
receiver position (Sagnac, elevation mask, atmosphere, weights), which is Algorithm 9's outer loop.
:func:`solve_spp` is single-epoch and stateless; :class:`SppSolver` adds carrier smoothing of
the code (:mod:`gnss.spp.smoothing`) over successive epochs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Mapping

import numpy as np

from gnss.chisquare import chi2_isf
from gnss.geodesy import azel, ecef_to_geodetic, enu_rotation
from gnss.models.atmosphere import klobuchar_delay_m, saastamoinen_delay_m
from gnss.models.ephemeris import EphemerisStore, KeplerEphemeris
from gnss.models.orbit import geometric_range, select_ephemerides, transmit_states
from gnss.obs import CLIGHT, Epoch
from gnss.option_checks import ELEVATION_MASK, Range, at_least, check_fields, positive
from gnss.solution.model import Q_SINGLE, Dop, Solution
from gnss.spp.pseudorange import CodeMeasurements, select_code
from gnss.spp.smoothing import CodeSmoother, SmoothingOptions
from gnss.spp.velocity import doppler_velocity

SYSTEM_ORDER = "GRECJSI"
# Receiver clock groups (system -> the system whose clock it shares). QZSS could share GPS's
# clock, but on STR24 its L1C/A+L2C combination sits ~5 m from GPS's L1C/A+L2P (no ISC in the
# broadcast model) and sharing made the 3-D RMS 0.3 m worse: each system gets its own bias.
CLOCK_GROUP: dict[str, str] = {}


def clock_group(system: str) -> str:
    return CLOCK_GROUP.get(system, system)
_SYS_ERR_FACTOR = {"G": 1.0, "R": 1.5, "E": 1.0, "C": 1.0, "J": 1.0, "S": 3.0, "I": 1.5}


IONO_MODES = ("auto", "iflc", "klobuchar", "off")
# Ranges and choices of SppOptions (gnss.option_checks; types from the annotations)
SPP_RANGES = {"elev_mask_deg": ELEVATION_MASK, "iono": Range(choices=IONO_MODES), "code_sigma_m": positive("m"),
              "cn0_ref_dbhz": Range(0.0, 100.0, unit="dB-Hz"), "raim_alpha": Range(0.0, 1.0, True, True),
              "raim_max_exclude": at_least(0), "max_iter": at_least(1), "max_gdop": positive(),
              "smooth_var_floor": Range(0.0, 1.0, lo_open=True)}


@dataclass(frozen=True, slots=True)
class SppOptions:
    """Options of :func:`solve_spp`.

    ``systems``: constellation letters to use. ``elev_mask_deg``: elevation mask [deg].
    ``iono``: "auto" (ionosphere-free when dual frequency, else Klobuchar), "iflc", "klobuchar",
    "off". ``code_sigma_m``: zenith code sigma [m] (elevation model a^2 + a^2/sin^2 el, as RTKLIB)
    ``cn0_ref_dbhz``: signals weaker than this get their variance scaled by 10^((ref-cn0)/10).
    ``raim_alpha``: false-alarm probability of the chi-square test; ``raim_max_exclude``: at
    most this many satellites are excluded per epoch. ``max_gdop``: solutions above are flagged.
    ``signal_weighting``: the C/N0 factor is applied to each signal of a combination and
    propagated through it (False, the default: the primary signal's C/N0 and the nominal
    combination factor). Off by default because reported C/N0 is not comparable across signal
    types: on STR24 (Trimble) the semi-codeless L2 P(Y) reports 20-37 dB-Hz yet has 6 cm of
    epoch-to-epoch code noise against 27 cm for L1 C/A at 45 dB-Hz, and the propagated
    weighting made STR24 (and, with smoothing, STR17 and a u-blox log) worse.
    ``smoothing``: :class:`SppSolver` carrier-smooths the code (Hatch filter,
    :mod:`gnss.spp.smoothing`, options ``smoothing_opts``); :func:`solve_spp` alone is stateless
    and never smooths. ``smooth_var_floor`` (used with ``signal_weighting``): the variance of
    a smoothed code is taken as max(1/n, floor) times the raw one after n averaged epochs.
    The default 1 leaves weights alone: multipath is correlated over minutes, and trusting the
    1/n reduction (floor 0.1) pulled the pygnssutils u-blox solution 15 m off by letting a few
    smoothed satellites outweigh the rest.
    """

    systems: str = "GRECJ"
    elev_mask_deg: float = 10.0
    iono: str = "auto"
    tropo: bool = True
    code_sigma_m: float = 0.3
    cn0_ref_dbhz: float = 40.0
    raim: bool = True
    raim_alpha: float = 1e-3
    raim_max_exclude: int = 3
    max_iter: int = 15
    max_gdop: float = 30.0
    velocity: bool = True
    signal_weighting: bool = False
    smoothing: bool = True
    smoothing_opts: SmoothingOptions = SmoothingOptions()
    smooth_var_floor: float = 1.0

    def __post_init__(self) -> None:
        check_fields(self, SPP_RANGES)
        if not self.systems or set(self.systems) - set("GRECJ"):
            raise ValueError(f"systems {self.systems!r}: letters from GRECJ")


@dataclass
class _Geometry:
    """Per-iteration quantities of the used satellites."""

    h: np.ndarray          # design matrix (n, 3 + nsys)
    v: np.ndarray          # prefit residuals [m]
    var: np.ndarray        # measurement variances [m^2]
    el: np.ndarray         # elevations [rad]
    los: np.ndarray        # unit vectors receiver->satellite (n,3)
    systems: list[str] = field(default_factory=list)
    az: np.ndarray | None = None  # azimuths [rad]


def _measurement_model(x: np.ndarray, clk: dict[str, float], meas: CodeMeasurements,
                       sat_pos: np.ndarray, sat_clk: np.ndarray, use: np.ndarray,
                       opts: SppOptions, store: EphemerisStore, tow: float,
                       ura: np.ndarray) -> tuple[_Geometry, np.ndarray]:
    """Design matrix and residuals at receiver position ``x``; also returns the mask of
    satellites above the elevation mask (all, while the position is still unknown)."""
    known = np.dot(x, x) > 1e12  # farther than 1000 km from the Earth's centre
    rng, los = geometric_range(sat_pos, x)
    if known:
        az, el = azel(sat_pos, x)
        lat, lon, hgt = ecef_to_geodetic(x)
        above = el >= math.radians(opts.elev_mask_deg)
    else:
        az = np.zeros(len(rng))
        el = np.full(len(rng), math.pi / 2)
        above = np.ones(len(rng), bool)
    ok = use & above
    idx = np.flatnonzero(ok)
    present = {clock_group(meas.sats[i][0]) for i in idx}
    systems = [s for s in SYSTEM_ORDER if s in present]
    iono = np.zeros(len(idx))
    iono_var = np.zeros(len(idx))
    trop = np.zeros(len(idx))
    trop_var = np.zeros(len(idx))
    e_i = el[idx]
    if known and len(idx):
        if opts.iono in ("auto", "klobuchar"):
            single = ~meas.iflc[idx]
            if single.any():
                model = store.iono
                d = klobuchar_delay_m(model, tow, lat, lon, az[idx][single], e_i[single],
                                      meas.freq[idx][single])
                iono[single] = d
                # Klobuchar removes about half the delay: keep the other half as noise.
                iono_var[single] = (0.5 * d) ** 2 + (0.0 if model else 5.0 ** 2)
        if opts.tropo:
            trop = saastamoinen_delay_m(lat, hgt, e_i)
            trop_var = (0.3 / (np.sin(e_i) + 0.1)) ** 2
    sysidx = np.array([systems.index(clock_group(meas.sats[i][0])) for i in idx], dtype=int)
    h = np.zeros((len(idx), 3 + len(systems)))
    h[:, :3] = -los[idx]
    h[np.arange(len(idx)), 3 + sysidx] = 1.0
    clk_vec = np.array([clk.get(s, 0.0) for s in systems])
    pred = rng[idx] + (clk_vec[sysidx] if len(idx) else 0.0) - CLIGHT * sat_clk[idx] + iono + trop
    v = meas.pr[idx] - pred
    sin_el = np.maximum(np.sin(e_i), 0.05)
    a = opts.code_sigma_m
    fac = np.array([_SYS_ERR_FACTOR.get(meas.sats[i][0], 1.0) for i in idx])
    if meas.var_factor is not None:
        code_fac = fac ** 2 * meas.var_factor[idx]
    else:
        cn0 = meas.cn0[idx]
        cn0_fac = np.where(np.isfinite(cn0),
                           10.0 ** (np.maximum(opts.cn0_ref_dbhz - cn0, 0.0) / 10.0), 1.0)
        code_fac = (fac * meas.noise_factor[idx]) ** 2 * cn0_fac
    var = code_fac * (a * a + a * a / sin_el ** 2) + ura[idx] ** 2 + iono_var + trop_var
    return _Geometry(h, v, var, e_i, los[idx], systems, az[idx]), ok


@lru_cache(maxsize=256)
def chi2_threshold(dof: int, alpha: float) -> float:
    """Chi-square test threshold for ``dof`` degrees of freedom at false-alarm rate ``alpha``."""
    return chi2_isf(alpha, dof)


def _wls(g: _Geometry) -> tuple[np.ndarray, np.ndarray]:
    w = 1.0 / g.var
    hw = g.h * w[:, None]
    n = g.h.T @ hw
    q = np.linalg.inv(n)
    return q @ (hw.T @ g.v), q


def _dops(g: _Geometry, x: np.ndarray) -> Dop:
    lat, lon, _ = ecef_to_geodetic(x)
    e = enu_rotation(lat, lon)
    h = g.h.copy()
    h[:, :3] = -(g.los @ e.T)
    try:
        q = np.linalg.inv(h.T @ h)
    except np.linalg.LinAlgError:
        return Dop()
    d = np.diag(q)
    return Dop(gdop=float(np.sqrt(np.trace(q))), pdop=float(np.sqrt(d[:3].sum())),
               hdop=float(np.sqrt(d[:2].sum())), vdop=float(np.sqrt(d[2])),
               tdop=float(np.sqrt(d[3])))


def _estimate(x0, clk0, meas, sat_pos, sat_clk, use, opts, store, tow, ura):
    """Gauss-Newton from (x0, clk0). Returns (x, clk, geometry, ok-mask, q, iterations) or
    a reason string."""
    x = np.array(x0, dtype=float)
    clk = dict(clk0)
    for it in range(1, opts.max_iter + 1):
        g, ok = _measurement_model(x, clk, meas, sat_pos, sat_clk, use, opts, store, tow, ura)
        n, nx = len(g.v), 3 + len(g.systems)
        if n < nx or n < 4:
            where = " above the elevation mask" if np.dot(x, x) > 1e12 else ""
            return (f"too few satellites{where} ({n} usable for {nx} unknowns at iteration "
                    f"{it})")
        try:
            dx, q = _wls(g)
        except np.linalg.LinAlgError:
            return "singular geometry"
        x = x + dx[:3]
        for k, s in enumerate(g.systems):
            clk[s] = clk.get(s, 0.0) + dx[3 + k]
        if np.linalg.norm(dx[:3]) < 1e-4:
            g, ok2 = _measurement_model(x, clk, meas, sat_pos, sat_clk, use, opts, store, tow,
                                        ura)
            if (ok2 != ok).any():  # the mask changed with the last step: iterate once more
                continue
            return x, clk, g, ok, q, it
    return f"no convergence in {opts.max_iter} iterations"


def solve_spp(epoch: Epoch, store: EphemerisStore, opts: SppOptions = SppOptions(),
              x0=None, clk0: dict[str, float] | None = None, *,
              smooth_var: Mapping[tuple[str, str], float] | None = None) -> Solution:
    """Single point position of ``epoch`` with the broadcast data in ``store``.

    ``x0`` ECEF [m] initial position (e.g. the previous solution; the Earth's centre if None),
    ``clk0`` initial receiver clocks [m] by system. ``smooth_var``: per (sat, signal code) the
    variance ratio of already carrier-smoothed pseudoranges in ``epoch`` (see
    :class:`SppSolver`). Never raises for bad data: the returned :class:`Solution` has status 0
    and a ``reason`` when no position could be computed.
    """
    t = epoch.time
    sol = Solution(time=t)
    excluded: dict[str, str] = {}
    cand = []
    for sat in sorted(epoch.sats):
        if sat[0] not in opts.systems:
            excluded[sat] = f"system {sat[0]} not selected"
        else:
            cand.append(sat)
    ephs, why = select_ephemerides(store, cand, t)
    excluded.update(why)
    have = [(s, e) for s, e in zip(cand, ephs) if e is not None]
    meas, why = select_code(epoch, [s for s, _ in have], [e for _, e in have], opts.iono,
                            opts.cn0_ref_dbhz if opts.signal_weighting else None, smooth_var)
    excluded.update(why)
    sol.excluded = excluded
    if len(meas.sats) < 4:
        missing = sum(1 for r in excluded.values() if "ephemeris" in r or r == "unhealthy")
        sol.quality = "no-ephemeris" if missing and len(meas.sats) + missing >= 4 else "few-sats"
        sol.reason = (f"too few satellites: {len(meas.sats)} with measurements and ephemerides "
                      f"(of {len(epoch.sats)} observed; {missing} lack a usable ephemeris)")
        return sol
    eph_by_sat = dict(have)
    used_ephs = [eph_by_sat[s] for s in meas.sats]
    st = transmit_states(used_ephs, t, meas.pr)
    # Broadcast accuracy (URA/SISA) enters the variance; absent or "no prediction" values
    # (>= 100 m flags an unusable signal in space, which health already screens) count as 0.
    ura = np.array([e.ura_m if isinstance(e, KeplerEphemeris) and math.isfinite(e.ura_m)
                    and e.ura_m < 100.0 else 0.0 for e in used_ephs])
    use = np.all(np.isfinite(st.pos), axis=1) & np.isfinite(st.clk)
    for i in np.flatnonzero(~use):
        excluded[meas.sats[i]] = "satellite position not computable"

    x0 = np.zeros(3) if x0 is None or not np.all(np.isfinite(x0)) else np.asarray(x0, float)
    clk0 = dict(clk0 or {})
    res = _estimate(x0, clk0, meas, st.pos, st.clk, use, opts, store, t.tow, ura)
    if isinstance(res, str) and np.any(x0):
        res = _estimate(np.zeros(3), {}, meas, st.pos, st.clk, use, opts, store, t.tow, ura)
    if isinstance(res, str):
        sol.reason, sol.quality = res, ("few-sats" if "few" in res else "diverged")
        return sol
    quality = "ok"
    if opts.raim:
        res, quality = _raim(res, meas, st, use, opts, store, t.tow, ura, excluded)
    x, clk, g, ok, q, iters = res
    for i in np.flatnonzero(use & ~ok):
        excluded.setdefault(meas.sats[i], "below elevation mask")
    radius = float(np.linalg.norm(x))
    if not 6.0e6 < radius < 1.6e7:  # from below the crust to 10 000 km up: not a receiver
        sol.reason = f"implausible solution {radius / 1e3:.0f} km from the Earth's centre"
        sol.quality = "diverged"
        return sol
    dof = len(g.v) - g.h.shape[1]
    chi = float(np.sum(g.v ** 2 / g.var))
    dop = _dops(g, x)
    if not (np.isfinite(dop.gdop) and dop.gdop <= opts.max_gdop):
        quality = "high-gdop"
    idx = np.flatnonzero(ok)
    ref = g.systems[0]
    sol.status = Q_SINGLE
    sol.pos = x
    sol.cov = q[:3, :3]
    sol.clock_m = {s: clk[s] for s in g.systems}
    sol.isb_m = {s: clk[s] - clk[ref] for s in g.systems[1:]}
    sol.ns = len(idx)
    sol.sats = tuple(meas.sats[i] for i in idx)
    sol.residuals = {meas.sats[i]: float(r) for i, r in zip(idx, g.v)}
    sol.azel_deg = {meas.sats[i]: (math.degrees(a), math.degrees(e))
                    for i, a, e in zip(idx, g.az, g.el)}
    sol.dop = dop
    sol.chi2, sol.dof, sol.iterations = chi, dof, iters
    sol.quality = quality
    sol.reason = _flag_reason(quality, chi, dof, dop.gdop, opts)
    sol.time = t - clk[ref] / CLIGHT
    if opts.velocity:
        vel = doppler_velocity(x, st, meas, ok, g.el)
        if vel is not None:
            sol.vel, sol.vel_cov, sol.clock_drift_mps = vel
    return sol


def _flag_reason(quality: str, chi: float, dof: int, gdop: float, opts: SppOptions) -> str:
    """Why a position that is output may be wrong ('' when nothing is suspect): a .pos line of
    a RAIM failure (on real logs: kilometres off) must say so, not only a count on stderr."""
    if quality == "raim-failed":
        return (f"raim-failed: chi-square {chi:.1f} > {chi2_threshold(max(dof, 1), opts.raim_alpha):.1f}"
                f" (dof {dof}) after exclusion: the position may be far off")
    if quality == "no-redundancy":
        return "no-redundancy: as many satellites as unknowns, RAIM cannot check the position"
    if quality == "high-gdop":
        return f"high-gdop: GDOP {gdop:.1f} > {opts.max_gdop:g}"
    return ""


def _raim(res, meas, st, use, opts, store, tow, ura, excluded):
    """Chi-square test of the weighted residuals; on failure exclude the satellite with the
    largest normalized residual (w-test) and re-solve, up to ``raim_max_exclude`` times."""
    quality = "ok"
    use = use.copy()
    for _ in range(opts.raim_max_exclude + 1):
        x, clk, g, ok, q, iters = res
        dof = len(g.v) - g.h.shape[1]
        if dof < 1:
            return res, quality if quality != "ok" else "no-redundancy"
        chi = float(np.sum(g.v ** 2 / g.var))
        if chi <= chi2_threshold(dof, opts.raim_alpha):
            return res, quality
        if dof < 2:
            return res, "raim-failed"
        # Normalized residuals w_i = v_i / sqrt(Qv_ii), Qv = R - H Q H^T.
        qv = g.var - np.einsum("ij,jk,ik->i", g.h, q, g.h)
        w = np.abs(g.v) / np.sqrt(np.maximum(qv, 1e-6 * g.var))
        idx = np.flatnonzero(ok)
        worst = idx[int(np.argmax(w))]
        trial_use = use.copy()
        trial_use[worst] = False
        new = _estimate(x, clk, meas, st.pos, st.clk, trial_use, opts, store, tow, ura)
        if isinstance(new, str):
            return res, "raim-failed"
        excluded[meas.sats[worst]] = (f"RAIM: residual {g.v[int(np.argmax(w))]:+.1f} m "
                                      f"(w={w.max():.1f})")
        use, res, quality = trial_use, new, "raim-excluded"
    x, clk, g, ok, q, iters = res
    dof = len(g.v) - g.h.shape[1]
    if float(np.sum(g.v ** 2 / g.var)) > chi2_threshold(max(dof, 1), opts.raim_alpha):
        quality = "raim-failed"
    return res, quality


class SppSolver:
    """Incremental SPP: ``solve(epoch)`` -> :class:`Solution`, keeping the last good solution
    as the next initial guess and, with ``opts.smoothing`` (default), carrier-smoothing the
    code over successive epochs (:class:`gnss.spp.smoothing.CodeSmoother`, state per satellite and
    signal; feed epochs in time order). ``store`` may be filled while solving (live streams)."""

    def __init__(self, store: EphemerisStore, opts: SppOptions = SppOptions()):
        self.store = store
        self.opts = opts
        self.last: Solution | None = None
        self.smoother = CodeSmoother(opts.smoothing_opts) if opts.smoothing else None

    def solve(self, epoch: Epoch) -> Solution:
        x0 = clk0 = None
        if self.last is not None and self.last.ok and abs(epoch.time - self.last.time) < 600:
            x0, clk0 = self.last.pos, self.last.clock_m
        smooth_var = None
        if self.smoother is not None:
            epoch, counts = self.smoother.smooth(epoch)
            floor = self.opts.smooth_var_floor
            smooth_var = {k: max(1.0 / n, floor) for k, n in counts.items() if n > 1}
        sol = solve_spp(epoch, self.store, self.opts, x0, clk0, smooth_var=smooth_var)
        if sol.ok:
            self.last = sol
        return sol
