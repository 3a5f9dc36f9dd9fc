"""Raw GNSS observations of one or more antennas from a synthetic constellation.

Measurement model (per satellite s, signal f, antenna at true reception time t, receiver clock
bias dtr so that the epoch is tagged t + dtr, as receivers tag their epochs):

    P = rho + c dtr - c dts + I_f + T + d_f + mp_P + e_P                      [m]
    L = (rho + c dtr - c dts - I_f + T + mp_L + e_L) / lambda_f + N_f        [cycles]
    D = -(drho/dt + c ddtr/dt - c ddts/dt) / lambda_f + e_D                  [Hz]

rho is the light-time solution in the Earth-fixed frame of reception (satellite at transmit
time rotated by the Earth's turn during the flight), dts the broadcast clock incl. relativity
(:func:`gnss.models.orbit.satellite_states`), d_f the broadcast group delay of the signal
(:func:`gnss.models.orbit.group_delay_m`), I_f Klobuchar scaled by 1/f^2, T Saastamoinen: the same
functions the SPP solver models, so with errors off SPP returns the antenna to millimetres.
The atmosphere is evaluated at each antenna, so antennas tens of metres apart share it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from gnss.geodesy import azel, ecef_to_geodetic
from gnss.models.atmosphere import F_L1, KLOBUCHAR_DEFAULT, klobuchar_delay_m, saastamoinen_delay_m
from gnss.models.ephemeris import EphemerisStore, GlonassEphemeris, KlobucharParams
from gnss.models.orbit import OMGE_WGS84, group_delay_m, satellite_states
from gnss.obs import CLIGHT, Epoch, SignalObs, carrier_frequency
from gnss.sim.constellation import Constellation
from gnss.sim.receiver import ErrorModel, ReceiverState, cn0_model, multipath_envelope
from gnss.sim.trajectory import Trajectory, as_trajectory, velocity
from gnss.time import GPSTime

# Signals per system (RINEX 3 codes), primary first.
DEFAULT_SIGNALS: dict[str, tuple[str, ...]] = {
    "G": ("1C", "2W"), "E": ("1C", "5Q"), "C": ("2I", "7I"), "R": ("1C", "2C"), "J": ("1C", "2L"),
}


@dataclass(frozen=True, slots=True)
class AntennaTruth:
    """What the simulator knows about one antenna epoch. ``t_rx`` the epoch tag (receiver
    time), ``t_true`` the true reception time (GPST); ``pos`` ECEF [m] and ``vel`` [m/s] at
    ``t_true``; ``clock_s`` receiver clock bias [s] (t_rx - t_true), ``drift`` [s/s].
    Per satellite: geometric range ``rho`` [m], elevation ``el`` [rad], satellite clock
    ``sat_clock_s``; per (sat, code): integer ``ambiguity`` [cycles], ``iono_m`` code delay [m]."""

    t_rx: GPSTime
    t_true: GPSTime
    pos: np.ndarray
    vel: np.ndarray
    clock_s: float
    drift: float
    rho: dict[str, float] = field(default_factory=dict)
    el: dict[str, float] = field(default_factory=dict)
    sat_clock_s: dict[str, float] = field(default_factory=dict)
    tropo_m: dict[str, float] = field(default_factory=dict)
    ambiguity: dict[tuple[str, str], int] = field(default_factory=dict)
    iono_m: dict[tuple[str, str], float] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class SimEpoch:
    """One antenna's simulated epoch: the observations as a receiver gives them, and truth."""

    epoch: Epoch
    truth: AntennaTruth


class ObservationSimulator:
    """Observations of the antennas ``antennas`` (name -> trajectory: a callable GPSTime -> ECEF
    [m], or a fixed ECEF point) tracking ``constellation``.

    ``errors``: one :class:`ErrorModel` for all antennas or a mapping name -> model.
    ``signals``: codes per system (default :data:`DEFAULT_SIGNALS`); ``systems`` restricts the
    constellation. ``iono_params``: the "true" ionosphere (Klobuchar coefficients).
    ``sisre_m``: signal-in-space range error [m, 1 sigma] of the broadcast orbit and clock, a
    first-order Gauss-Markov process per satellite with correlation time ``sisre_tau_s``,
    the same for every antenna (satellite-side: it cancels between nearby antennas).
    Each antenna has its own receiver clock, noise, multipath and slips, drawn from a generator
    seeded by (``seed``, antenna index). Call :meth:`step` with increasing epoch tags.
    """

    def __init__(self, constellation: Constellation, antennas: Mapping[str, object],
                 errors: ErrorModel | Mapping[str, ErrorModel] = ErrorModel(), seed: int = 0,
                 signals: Mapping[str, tuple[str, ...]] | None = None, systems: str | None = None,
                 iono_params: KlobucharParams = KLOBUCHAR_DEFAULT, station_ids=None,
                 sisre_m: float = 0.0, sisre_tau_s: float = 1800.0):
        if not antennas:
            raise ValueError("ObservationSimulator needs at least one antenna")
        self.const = constellation
        self.names = list(antennas)
        self.traj: dict[str, Trajectory] = {n: as_trajectory(p) for n, p in antennas.items()}
        self.signals = dict(signals or DEFAULT_SIGNALS)
        sel = systems or "".join(sorted({s[0] for s in constellation.sats}))
        self.sats = [s for s in constellation.sats if s[0] in sel and s[0] in self.signals]
        if not self.sats:
            raise ValueError(f"no satellites of systems {sel!r} with signals configured")
        self.iono_params = iono_params
        if not (math.isfinite(sisre_m) and sisre_m >= 0 and sisre_tau_s > 0):
            raise ValueError(f"sisre_m = {sisre_m!r}, sisre_tau_s = {sisre_tau_s!r}: expected "
                             ">= 0 and > 0")
        self.sisre_m, self.sisre_tau_s = sisre_m, sisre_tau_s
        self._sis_rng = np.random.default_rng([seed, 1 << 20])
        self._sis = np.zeros(len(self.sats)) if sisre_m == 0 else \
            self._sis_rng.normal(0.0, sisre_m, len(self.sats))
        self._sis_t: float | None = None
        self._sis_index = {s: i for i, s in enumerate(self.sats)}
        self.states: dict[str, ReceiverState] = {}
        for k, n in enumerate(self.names):
            em = errors.get(n) if isinstance(errors, Mapping) else errors
            if not isinstance(em, ErrorModel):
                raise ValueError(f"antenna {n}: no ErrorModel given (errors has "
                                 f"{sorted(errors) if isinstance(errors, Mapping) else errors!r})")
            rng = np.random.default_rng([seed, k])
            bias = em.clock_bias_s * (1.0 + 0.5 * rng.uniform(-1.0, 1.0)) * (1 if k % 2 == 0
                                                                              else -1)
            drift = em.clock_drift * rng.uniform(0.5, 1.5) * (1 if k % 2 else -1)
            self.states[n] = ReceiverState(em, rng, bias, drift)
        self.station_ids = dict(station_ids or {n: k for k, n in enumerate(self.names)})
        self._t_prev: dict[str, float] = {}

    # ------------------------------------------------------------------------------------
    def store(self, t0: GPSTime, t1: GPSTime) -> EphemerisStore:
        """Every broadcast ephemeris issue in force over [t0, t1] for the simulated systems."""
        systems = "".join(sorted({s[0] for s in self.sats}))
        return self.const.store(t0 - 60.0, t1 + 60.0, systems)

    def step(self, t_rx: GPSTime) -> dict[str, SimEpoch]:
        """Observations of every antenna for the epoch tagged ``t_rx`` (receiver time, GPST)."""
        self._advance_sisre(t_rx.seconds)
        return {n: self._antenna_epoch(n, t_rx) for n in self.names}

    def _advance_sisre(self, t: float) -> None:
        if self.sisre_m == 0:
            return
        if self._sis_t is not None and t > self._sis_t:
            a = math.exp(-(t - self._sis_t) / self.sisre_tau_s)
            self._sis = a * self._sis + math.sqrt(1 - a * a) * self.sisre_m * \
                self._sis_rng.normal(size=len(self._sis))
        self._sis_t = t

    def run(self, t0: GPSTime, n: int, interval_s: float = 1.0) -> dict[str, list[SimEpoch]]:
        """``n`` epochs from ``t0`` every ``interval_s`` seconds, per antenna."""
        out: dict[str, list[SimEpoch]] = {name: [] for name in self.names}
        for k in range(n):
            for name, se in self.step(t0 + k * interval_s).items():
                out[name].append(se)
        return out

    # ------------------------------------------------------------------------------------
    def _antenna_epoch(self, name: str, t_rx: GPSTime) -> SimEpoch:
        st = self.states[name]
        em = st.errors
        prev = self._t_prev.get(name)
        if prev is not None and t_rx.seconds <= prev:
            raise ValueError(f"antenna {name}: epoch {t_rx} not after the previous one")
        first = prev is None
        dt = 1.0 if first else t_rx.seconds - prev
        self._t_prev[name] = t_rx.seconds
        bias = st.advance_clock(t_rx.seconds)
        t_true = t_rx - bias
        traj = self.traj[name]
        rcv = np.asarray(traj(t_true), dtype=float)
        if rcv.shape != (3,) or not np.all(np.isfinite(rcv)) or np.dot(rcv, rcv) < 3.6e13:
            raise ValueError(f"antenna {name}: trajectory gave {rcv!r} at {t_true}, not an "
                             "ECEF point [m] near the Earth")
        vr = velocity(traj, t_true)
        lat, lon, hgt = ecef_to_geodetic(rcv)

        mask = math.radians(em.elev_mask_deg)
        ep = Epoch(time=t_rx, station_id=self.station_ids.get(name), source="simulated")
        truth = AntennaTruth(t_rx, t_true, rcv, vr, bias, st.drift)
        # Cull with positions at reception time (a satellite moves < 0.02 deg of elevation in
        # the flight time), then solve the light time for the candidates only.
        all_ephs = [self.const.ephemeris(s, t_true) for s in self.sats]
        _, el0 = azel(satellite_states(all_ephs, t_true).pos, rcv)
        cand = np.flatnonzero(el0 >= mask - math.radians(1.0))
        for i in np.flatnonzero(el0 < mask - math.radians(1.0)):
            st.lose(self.sats[i])
        sats = [self.sats[i] for i in cand]
        ephs = [all_ephs[i] for i in cand]
        if not sats:
            return SimEpoch(ep, truth)
        pos, vel, clk, drift, rho = _light_time(ephs, t_true, rcv)
        az, el = azel(pos, rcv)
        vis = [i for i in range(len(sats)) if el[i] >= mask]
        for i in range(len(sats)):
            if el[i] < mask:
                st.lose(sats[i])
        if not vis:
            return SimEpoch(ep, truth)
        idx = np.array(vis)
        e_los = (pos[idx] - rcv) / rho[idx, None]
        # Exact rate of rho = |R(w tau) r_s(t - tau) - r_r(t)| with tau = rho / c: with
        # A = e.R v_s, B = w e.(p_y, -p_x, 0), C = e.v_r, rho' = (A - C) / (1 + (A - B) / c).
        # (The frame is that of reception, so no separate Sagnac-rate term appears.)
        ps = pos[idx]
        a_ = np.einsum("ij,ij->i", e_los, vel[idx])
        b_ = OMGE_WGS84 * (e_los[:, 0] * ps[:, 1] - e_los[:, 1] * ps[:, 0])
        c_ = e_los @ vr
        rdot = (a_ - c_) / (1.0 + (a_ - b_) / CLIGHT)
        trop = (saastamoinen_delay_m(lat, hgt, el[idx]) * em.tropo_scale if em.tropo
                else np.zeros(len(idx)))
        env = multipath_envelope(el[idx])
        # L1 delay for all satellites at once; each signal scales it by (f_L1 / f)^2
        iono_l1 = (klobuchar_delay_m(self.iono_params, t_true.tow, lat, lon, az[idx], el[idx])
                   * em.iono_scale if em.iono else np.zeros(len(idx)))
        rng = st.rng
        isb = dict(em.isb_m)
        cn0_el = [cn0_model(el[idx], b) for b in range(max(len(c) for c in self.signals.values()))]
        for j, i in enumerate(vis):
            sat = sats[i]
            t_s = t_true.seconds
            if em.blockages and st.blocked(t_s, math.degrees(el[i])):
                st.lose(sat)
                continue
            if st.in_outage(sat, t_s, dt):
                continue
            eph = ephs[i]
            fcn = eph.fcn if isinstance(eph, GlonassEphemeris) else None
            geo = (rho[i] + CLIGHT * (bias - clk[i]) + isb.get(sat[0], 0.0)
                   + self._sis[self._sis_index[sat]])
            ifb, icb = ((fcn * em.glonass_code_ifb_m, fcn * em.glonass_phase_icb_m)
                        if fcn is not None else (0.0, 0.0))
            truth.rho[sat] = float(rho[i])
            truth.el[sat] = float(el[i])
            truth.sat_clock_s[sat] = float(clk[i])
            truth.tropo_m[sat] = float(trop[j])
            for b, code in enumerate(self.signals[sat[0]]):
                f = carrier_frequency(sat, code, fcn)
                gd = group_delay_m(eph, code)
                if not (math.isfinite(f) and math.isfinite(gd)):
                    continue
                lam = CLIGHT / f
                iono = float(iono_l1[j]) * (F_L1 / f) ** 2
                tr = st.track(sat, code, t_s, dt, (gd + 2.0 * iono) / lam, first)
                cn0 = float(cn0_el[b][j]) + rng.normal(0.0, 0.3)
                k_noise = 10.0 ** ((em.cn0_ref_dbhz - cn0) / 20.0)
                half, hflag = st.half_cycle(tr, t_s)
                pr = (geo + ifb + iono + trop[j] + gd + em.multipath_code_m * env[j] * tr.mp_code
                      + rng.normal(0.0, 1.0) * em.code_sigma_m * k_noise)
                ph_m = (geo + icb - iono + trop[j] + em.multipath_phase_m * env[j] * tr.mp_phase
                        + rng.normal(0.0, 1.0) * em.phase_sigma_m * k_noise)
                dop = (-(rdot[j] + CLIGHT * (st.drift - drift[i])) / lam
                       + rng.normal(0.0, 1.0) * em.doppler_sigma_hz * k_noise)
                ep.add(sat, SignalObs(code, pr=pr, cp=ph_m / lam + tr.ambiguity + half, dop=dop,
                                      cn0=round(cn0 * 16.0) / 16.0,
                                      lock_s=max(t_s - tr.lock_start, 0.0),
                                      lli=tr.flag | hflag), fcn)
                truth.ambiguity[(sat, code)] = tr.ambiguity
                truth.iono_m[(sat, code)] = iono
        return SimEpoch(ep, truth)


def _light_time(ephs, t_true: GPSTime, rcv: np.ndarray, iterations: int = 2):
    """Satellite states at transmit time and the geometric range [m] to ``rcv`` in the frame of
    reception, solving tau = |R(omega tau) r_s(t - tau) - r_r| / c by fixed point (converges
    by a factor ~1e-5 per iteration: from 75 ms the second step is at 1e-12 s).
    Returns pos (rotated), vel (rotated), clk, drift, rho."""
    n = len(ephs)
    tau = np.full(n, 0.075)
    for _ in range(iterations):
        st = satellite_states(ephs, t_true, -tau)
        pos = _rotate(st.pos, tau)
        rho = np.linalg.norm(pos - rcv, axis=1)
        tau = rho / CLIGHT
    st = satellite_states(ephs, t_true, -tau)
    pos = _rotate(st.pos, tau)
    vel = _rotate(st.vel, tau)
    rho = np.linalg.norm(pos - rcv, axis=1)
    return pos, vel, st.clk, st.drift, rho


def _rotate(v: np.ndarray, tau: np.ndarray) -> np.ndarray:
    ang = OMGE_WGS84 * tau
    c, s = np.cos(ang), np.sin(ang)
    return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=1)
