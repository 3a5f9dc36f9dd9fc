"""Does a rover that static mode takes to be at rest move?

Static mode estimates one position for the whole log (no process noise on the baseline). A
rover that moves breaks that model without a word from the filter: its phase residuals grow,
ambiguities are reset epoch after epoch and the solution stays float (the bundled sample, a
rover walking 8 m in two minutes, solved static: 1829 resets in 120 epochs, 1 fix). RTKLIB
says nothing either. This check looks at the rover's own single-point solutions on a spread
of its epochs, independent of the RTK filter:

- Doppler velocity (where the log has Doppler): a receiver at rest shows a few cm/s of noise;
  a rover walking or driving 0.5 m/s and more. An epoch counts as moving above
  :data:`SPEED_MPS` and three times its formal speed sigma (u-blox M8P: 0.23 m/s).
- position (always): the median of the first fifth of the sampled epochs against the median
  of the last fifth. Single-point positions of a receiver at rest wander by metres (the
  ionosphere, multipath: geofis-ppk's static u-blox rover 10.5 m over its 4 hours), so only
  more than :data:`DISPLACEMENT_M` counts; logs without Doppler (RTCM MSM4, RINEX without D
  observations) show only such large motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gnss.obs import Epoch
from gnss.models.ephemeris import EphemerisStore

SAMPLES = 60            # rover epochs checked, evenly spread over the log
SPEED_MPS = 0.3         # Doppler speed above which an epoch moves [m/s] ...
SPEED_SIGMA_MAX_MPS = 1.0   # ... among the epochs whose speed sigma is below this [m/s]
MOVING_EPOCHS = 3       # ... and how many such epochs make the rover a moving one
DISPLACEMENT_M = 30.0   # first against last fifth of the single-point positions [m]


@dataclass(frozen=True)
class RoverMotion:
    """What :func:`rover_motion` found. ``checked``: epochs with a single-point solution;
    ``with_speed``: of them, epochs with a Doppler speed (sigma below
    :data:`SPEED_SIGMA_MAX_MPS`); ``moving``: epochs faster than :data:`SPEED_MPS` and 3 sigma;
    ``max_speed_mps``: the fastest (NaN without Doppler);
    ``displacement_m``: first against last fifth of the positions (NaN with fewer than 10)."""

    checked: int
    with_speed: int
    moving: int
    max_speed_mps: float
    displacement_m: float

    @property
    def moves(self) -> bool:
        return self.moving >= MOVING_EPOCHS or self.displacement_m > DISPLACEMENT_M

    def describe(self) -> str:
        """Why the rover is taken to move ('' when it is not)."""
        if not self.moves:
            return ""
        why = []
        if self.moving >= MOVING_EPOCHS:
            why.append(f"its Doppler speed is above {SPEED_MPS:g} m/s at {self.moving} of "
                       f"{self.with_speed} epochs checked (up to {self.max_speed_mps:.2f} m/s)")
        if self.displacement_m > DISPLACEMENT_M:
            why.append(f"its single-point positions move {self.displacement_m:.1f} m from the "
                       "first to the last fifth of the log")
        return " and ".join(why)


def rover_motion(epochs: list[Epoch], nav: EphemerisStore, systems: str = "GRECJ",
                 samples: int = SAMPLES) -> RoverMotion:
    """Single-point solutions of ``samples`` of ``epochs`` spread evenly over them, and what
    their Doppler velocities (ECEF, m/s) and positions (ECEF, m) say about motion."""
    from gnss.spp.solver import SppOptions, solve_spp

    if not epochs:
        return RoverMotion(0, 0, 0, math.nan, math.nan)
    idx = np.unique(np.linspace(0, len(epochs) - 1, min(samples, len(epochs))).round().astype(int))
    # stateless (no carrier smoothing: the epochs are far apart), RAIM on
    opts = SppOptions(systems=systems, smoothing=False)
    pos, speeds = [], []
    for i in idx.tolist():
        s = solve_spp(epochs[i], nav, opts)
        if not s.ok:
            continue
        pos.append(s.pos)
        if s.vel is not None and s.vel_cov is not None and np.all(np.isfinite(s.vel)):
            sig = math.sqrt(max(float(np.trace(s.vel_cov)), 0.0))
            if math.isfinite(sig) and sig < SPEED_SIGMA_MAX_MPS:
                speeds.append((float(np.linalg.norm(s.vel)), sig))
    n = len(pos)
    disp = math.nan
    if n >= 10:
        p = np.array(pos)
        k = max(2, n // 5)
        disp = float(np.linalg.norm(np.median(p[-k:], axis=0) - np.median(p[:k], axis=0)))
    moving = sum(1 for v, sig in speeds if v > max(SPEED_MPS, 3.0 * sig))
    return RoverMotion(n, len(speeds), moving,
                       max((v for v, _ in speeds), default=math.nan), disp)
