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

from tools.sim.scenarios import GnssErrorModel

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
    """The error-model GNSS of one run; epoch() at the GNSS rate. Noise draws, in order per
    epoch: the Markov transition's uniforms, then one normal vector of the float bias drive (3),
    the drone's and the boat's position and velocity noise (4 x 3) and, unless in an outage,
    the baseline noise (3)."""

    def __init__(self, m: GnssErrorModel, rng: np.random.Generator):
        self.m, self.rng = m, rng
        self.state = FIX if m.start_fixed else FLOAT
        self.bias = rng.standard_normal(3) * m.float_bias * np.array([1, 1, 1.5])
        self.outage_until = -np.inf
        self.dt = 1.0 / m.rate_hz
        self.counts = {FIX: 0, FLOAT: 0, NONE: 0}
        # constants of every epoch: the bias decay and drive, and the covariances, validated once
        # by normally built measurements and then shared read-only by the epochs' fixes, which
        # are built with the trusted constructors (a Cholesky per covariance per epoch was most
        # of this model's cost)
        a = np.exp(-self.dt / m.tau_float)
        self._decay, self._drive = a, np.sqrt(1 - a * a) * m.float_bias * np.array([1, 1, 1.5])
        z = np.zeros(3)
        ref = GnssFix(0.0, "drone", z, np.eye(3) * m.abs_sigma**2, z, np.eye(3) * m.vel_sigma**2)
        self._pc, self._vc = _frozen(ref.pos_cov), _frozen(ref.vel_cov)
        self._s_fix = np.array([m.sigma_fix_h, m.sigma_fix_h, m.sigma_fix_v])
        self._s_float = np.array([m.sigma_float_h, m.sigma_float_h, m.sigma_float_v])
        # a float solution reports its ambiguity-driven uncertainty, not just the noise
        s_rep = np.sqrt(self._s_float**2 + (m.float_bias * np.array([1, 1, 1.5]))**2)
        self._cov_fix = _frozen(RelativeBaseline(0.0, z, np.diag(self._s_fix**2)).cov)
        self._cov_float = _frozen(RelativeBaseline(0.0, z, np.diag(s_rep**2)).cov)
        self._sig_h = {FIX: float(m.sigma_fix_h), FLOAT: float(s_rep[0])}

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
        """One epoch at time t (s) from the truth positions (ENU m) and velocities (m/s)."""
        m = self.m
        self._transition(t)
        outage = t < self.outage_until
        n = self.rng.standard_normal(15 if outage else 18)  # one draw: the same stream as 5-6 draws of 3
        self.bias = self._decay * self.bias + self._drive * n[0:3]
        mk = GnssFix.trusted
        dfix = mk(t, "drone", drone_pos + m.abs_sigma * n[3:6], self._pc, drone_vel + m.vel_sigma * n[6:9], self._vc)
        bfix = mk(t, "boat", boat_pos + m.abs_sigma * n[9:12], self._pc, boat_vel + m.vel_sigma * n[12:15], self._vc)
        if outage:
            self.counts[NONE] += 1
            return GnssEpoch(t, None, NONE, np.inf, dfix, bfix)
        truth = np.asarray(drone_pos) - np.asarray(boat_pos)
        if self.state == FIX:
            b, cov = truth + self._s_fix * n[15:18], self._cov_fix
        else:
            b, cov = truth + self.bias + self._s_float * n[15:18], self._cov_float
        self.counts[self.state] += 1
        return GnssEpoch(t, RelativeBaseline.trusted(t, b, cov), self.state, self._sig_h[self.state], dfix, bfix)


def _frozen(a: np.ndarray) -> np.ndarray:
    """a, made read-only: it is shared by every epoch's measurements."""
    a.setflags(write=False)
    return a
