"""Raw GNSS in the loop: the simulated constellation observed by the drone and
boat antennas (gnss.sim: broadcast ephemerides, satellite and receiver clocks,
ionosphere and troposphere common to both antennas, noise, multipath, slips),
the boat's observations sent as RTCM3 MSM7 bytes (gnss.sim.stream) and decoded on
the drone (gnss.io.reader.StreamDecoder), then the moving-baseline RTK filter
(gnss.rtk, mode "moving-base") and single-point solutions of each receiver.

Produces the same GnssEpoch records as the error model (tools.sim.gnss_model):
what the controller sees includes the real float periods and fix loss.
"""
from __future__ import annotations

import math

import numpy as np

from estimation import GnssFix, RelativeBaseline
from gnss.geodesy import enu_rotation, geodetic_to_ecef
from gnss.io.reader import StreamDecoder
from gnss.obs import Epoch
from gnss.rtk import RtkOptions, RtkSolver
from gnss.sim import ErrorModel, ObservationSimulator, RtcmStreamer, StreamOptions, make_constellation
from gnss.solution.model import Q_FIX, Q_FLOAT
from gnss.spp.solver import solve_spp
from gnss.time import GPSTime

from tools.sim.gnss_model import FIX, FLOAT, NONE, GnssEpoch
from tools.sim.scenarios import GnssErrorModel

ORIGIN_LLH = (math.radians(59.35), math.radians(18.07), 0.0)  # Stockholm archipelago, sea level
T0 = GPSTime(2410, 36000.0)
SYSTEMS = "GEC"


class RawGnss:
    """GNSS epochs from raw observations through the project's RTK pipeline (10 Hz).

    Positions in the simulator's local ENU frame (origin ORIGIN_LLH); the antennas
    follow the plant through a trajectory callable that extrapolates the current
    state (the simulator asks for t +- 50 ms to form range rates)."""

    def __init__(self, m: GnssErrorModel, rng: np.random.Generator, systems: str = SYSTEMS):
        self.m = m
        self.origin = geodetic_to_ecef(list(ORIGIN_LLH))
        self.R = enu_rotation(ORIGIN_LLH[0], ORIGIN_LLH[1])  # rows: E, N, U in ECEF
        seed = int(rng.integers(0, 2**31))
        self.const = make_constellation(T0, systems, seed=seed)
        self._now = {"boat": (0.0, np.zeros(3), np.zeros(3)), "drone": (0.0, np.zeros(3), np.zeros(3))}
        ants = {n: self._trajectory(n) for n in ("boat", "drone")}
        self.sim = ObservationSimulator(self.const, ants, ErrorModel(), seed=seed, sisre_m=0.3)
        self.nav = self.sim.store(T0, T0 + 600.0)
        self.streamer = RtcmStreamer(self.const, 1, StreamOptions(systems=systems))
        self.decoder = StreamDecoder(time_hint=T0)
        self.rtk = RtkSolver(RtkOptions(mode="moving-base", systems=systems, frequencies=2))
        self.counts = {FIX: 0, FLOAT: 0, NONE: 0}
        self.decoded_epochs = 0
        self._x0 = {"boat": None, "drone": None}

    def _trajectory(self, name):
        def pos(t: GPSTime) -> np.ndarray:
            t0, p, v = self._now[name]
            return self.origin + self.R.T @ (p + v * ((t - T0) - t0))
        return pos

    def _enu(self, ecef) -> np.ndarray:
        return self.R @ (np.asarray(ecef, float) - self.origin)

    def _fix(self, t: float, vehicle: str, ep: Epoch) -> GnssFix | None:
        sol = solve_spp(ep, self.nav, x0=self._x0[vehicle])
        if not sol.ok:
            return None
        self._x0[vehicle] = sol.pos
        pc = self.R @ sol.cov @ self.R.T
        if sol.vel is not None and sol.vel_cov is not None and np.all(np.isfinite(sol.vel)):
            return GnssFix(t, vehicle, self._enu(sol.pos), pc, self.R @ sol.vel, self.R @ sol.vel_cov @ self.R.T)
        return GnssFix(t, vehicle, self._enu(sol.pos), pc)

    def epoch(self, t: float, drone_pos, drone_vel, boat_pos, boat_vel) -> GnssEpoch:
        self._now["drone"] = (t, np.asarray(drone_pos, float), np.asarray(drone_vel, float))
        self._now["boat"] = (t, np.asarray(boat_pos, float), np.asarray(boat_vel, float))
        eps = self.sim.step(T0 + t)
        # the boat's receiver output travels as RTCM3 bytes and is decoded on the drone
        base = None
        for obj in self.decoder.feed(self.streamer.encode(eps["boat"])):
            if isinstance(obj, Epoch):
                base = obj
                self.decoded_epochs += 1
        rover = eps["drone"].epoch
        sol = self.rtk.update(rover, base, self.nav)
        dfix = self._fix(t, "drone", rover)
        bfix = self._fix(t, "boat", eps["boat"].epoch)
        if sol.status not in (Q_FIX, Q_FLOAT) or sol.base_pos is None:
            self.counts[NONE] += 1
            return GnssEpoch(t, None, NONE, math.inf, dfix, bfix)
        b = self.R @ (np.asarray(sol.pos) - np.asarray(sol.base_pos))
        cov = self.R @ sol.cov @ self.R.T
        q = FIX if sol.status == Q_FIX else FLOAT
        self.counts[q] += 1
        sig_h = float(math.sqrt(max(cov[0, 0], cov[1, 1])))
        # a fixed solution's formal sigma is mm-level; the EKF gets at least the error model's
        floor = np.array([self.m.sigma_fix_h, self.m.sigma_fix_h, self.m.sigma_fix_v]) ** 2
        cov = cov + np.diag(floor)
        return GnssEpoch(t, RelativeBaseline(t, b, cov), q, sig_h, dfix, bfix)
