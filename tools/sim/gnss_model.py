"""Error-model GNSS: the moving-baseline RTK solution as a fix / float / outage
Markov process with per-state noise, plus each vehicle's own single-point fix.

Cheap stand-in for the raw-observation pipeline (tools.sim.gnss_raw) so that
hundreds of Monte Carlo landings run quickly; the statistics are the
GnssErrorModel fields of the scenario (fixed ~1.5 cm, float ~0.3 m with a
slowly wandering bias, outages, mean time to re-fix)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimation import GnssFix, RelativeBaseline

from .scenarios import GnssErrorModel

FIX, FLOAT, NONE = "fix", "float", "none"


@dataclass
class GnssEpoch:
    """One 10 Hz epoch. baseline: drone - boat (None in an outage); quality: fix/float/none;
    sigma_h: the solution's own horizontal 1-sigma (m, inf when none); drone_fix / boat_fix:
    each receiver's own solution (pos + Doppler velocity)."""

    t: float
    baseline: RelativeBaseline | None
    quality: str
    sigma_h: float
    drone_fix: GnssFix | None
    boat_fix: GnssFix | None


class ErrorModelGnss:
    def __init__(self, m: GnssErrorModel, rng: np.random.Generator):
        self.m, self.rng = m, rng
        self.state = FIX if m.start_fixed else FLOAT
        self.bias = rng.standard_normal(3) * m.float_bias * np.array([1, 1, 1.5])
        self.outage_until = -np.inf
        self.dt = 1.0 / m.rate_hz
        self.counts = {FIX: 0, FLOAT: 0, NONE: 0}

    def _transition(self, t: float) -> None:
        m, r, dt = self.m, self.rng, self.dt
        if t < self.outage_until:
            return
        if m.outage_rate_per_s > 0 and r.random() < m.outage_rate_per_s * dt:
            self.outage_until = t + m.outage_s
            self.state = FLOAT  # a receiver re-acquiring after a gap starts float
            return
        if self.state == FIX and r.random() < dt / m.mtbf_fix_s:
            self.state = FLOAT
            self.bias = r.standard_normal(3) * m.float_bias * np.array([1, 1, 1.5])
        elif self.state == FLOAT and r.random() < dt / m.time_to_fix_s:
            self.state = FIX

    def epoch(self, t: float, drone_pos, drone_vel, boat_pos, boat_vel) -> GnssEpoch:
        m, r = self.m, self.rng
        self._transition(t)
        a = np.exp(-self.dt / m.tau_float)
        self.bias = a * self.bias + np.sqrt(1 - a * a) * m.float_bias * np.array([1, 1, 1.5]) * r.standard_normal(3)
        truth = np.asarray(drone_pos) - np.asarray(boat_pos)
        vc = np.eye(3) * m.vel_sigma**2
        pc = np.eye(3) * m.abs_sigma**2
        dfix = GnssFix(t, "drone", drone_pos + m.abs_sigma * r.standard_normal(3), pc,
                       drone_vel + m.vel_sigma * r.standard_normal(3), vc)
        bfix = GnssFix(t, "boat", boat_pos + m.abs_sigma * r.standard_normal(3), pc,
                       boat_vel + m.vel_sigma * r.standard_normal(3), vc)
        if t < self.outage_until:
            self.counts[NONE] += 1
            return GnssEpoch(t, None, NONE, np.inf, dfix, bfix)
        if self.state == FIX:
            s = np.array([m.sigma_fix_h, m.sigma_fix_h, m.sigma_fix_v])
            b = truth + s * r.standard_normal(3)
            sig_h = m.sigma_fix_h
        else:
            s = np.array([m.sigma_float_h, m.sigma_float_h, m.sigma_float_v])
            b = truth + self.bias + s * r.standard_normal(3)
            # a float solution reports its ambiguity-driven uncertainty, not just the noise
            s = np.sqrt(s**2 + (m.float_bias * np.array([1, 1, 1.5]))**2)
            sig_h = float(s[0])
        self.counts[self.state] += 1
        return GnssEpoch(t, RelativeBaseline(t, b, np.diag(s**2)), self.state, float(sig_h), dfix, bfix)
