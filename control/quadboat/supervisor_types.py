"""The data the landing supervisor (control.quadboat.supervisor) exchanges: its modes, configuration,
per-sample input and output, and logged events. Units: m, s, rad (ENU, h above the deck)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from control.quadboat.controller import LandingStep, QuadBoatState
from control.quadboat.vehicle import BoatCommand, DroneCommand, M100Limits
from control.supervision import Mode


@dataclass
class SupervisorConfig:
    """replay_max: m of 6.2.1 (samples of the last plan that may be replayed);
    max_estimate_age_s: oldest acceptable estimate time stamp; gnss_sigma_max_m: worst
    horizontal relative-position standard deviation (m) to descend on (also required in HOLD
    before a retry), and gnss_grace_s how long it may be exceeded before the descent pauses;
    gnss_sigma_abort_m: standard deviation that aborts a paused descent (the estimate can no
    longer keep the drone over the landing area, half-width dl = 0.5 m); pause_max_s: longest
    pause before an abort; pause_sigma_k / pause_clearance_m: the paused height clears the
    danger zone bound at the estimated radius plus k sigma by this much (m), at the radius the
    estimated relative velocity reaches in pause_lookahead_s (s) if that is farther out;
    dist_accel_max: horizontal acceleration (m/s^2) of the drone unexplained by the last
    plan's one-step prediction that pauses the descent (a gust; without one the closed loop's
    own prediction error in the descent stayed below 0.41 m/s^2 in 20 quad-boat landings, p99
    0.35, and the 3 m/s^2 gust shows 1.7-3.2 m/s^2 on its first sample), dist_settle_s: how long
    (s) it must stay below before the descent resumes;
    max_other_age_s: oldest acceptable data from the other vehicle (link delay plus a lost
    packet or two); safe_altitude_m: abort target above the deck; climb_rate: abort climb (m/s);
    velocity_gain: 1/s of the boat-velocity matching while aborted;
    danger_tol_m: measured depth inside the danger zone that triggers an abort;
    rearm_s: time the estimate must be healthy in HOLD before a retry; max_retries."""

    replay_max: int = 5
    max_estimate_age_s: float = 0.15
    max_other_age_s: float = 0.3
    gnss_sigma_max_m: float = 0.1
    gnss_grace_s: float = 0.3
    gnss_sigma_abort_m: float = 0.3
    pause_max_s: float = 30.0
    pause_sigma_k: float = 3.0
    pause_clearance_m: float = 0.2
    dist_accel_max: float = 1.0
    dist_settle_s: float = 1.0
    pause_lookahead_s: float = 1.0
    safe_altitude_m: float = 5.0
    climb_rate: float = 3.0
    velocity_gain: float = 1.0
    altitude_gain: float = 1.0
    danger_tol_m: float = 0.1
    rearm_s: float = 1.0
    max_retries: int = 2
    limits: M100Limits = field(default_factory=M100Limits)

    def __post_init__(self):
        if self.replay_max < 0 or self.max_retries < 0:
            raise ValueError("SupervisorConfig: replay_max and max_retries must be >= 0")
        for name in ("dist_settle_s", "pause_lookahead_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"SupervisorConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("max_estimate_age_s", "max_other_age_s", "gnss_sigma_max_m", "gnss_sigma_abort_m",
                     "pause_max_s", "safe_altitude_m", "climb_rate", "rearm_s", "dist_accel_max"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SupervisorConfig.{name} must be > 0, got {getattr(self, name)!r}")


@dataclass
class SupervisorInput:
    """What the supervisor sees at time t (s).

    state: the estimate for the controller (QuadBoatState, h above the mean deck level);
    state_t: the time stamp of that estimate; other_reliable: the EKF's flag for the other
    vehicle; other_age_s: age (s) of the newest data received from the other vehicle (a
    link outage makes it grow); rel_sigma_m: horizontal 1-sigma of the relative position (m) the
    controller uses (the filter's covariance); heave/heave_rate: predicted deck motion for
    stages 0..N or None; gnss_quality: the RTK solution state ("fix", "float", ...) for the
    logged reasons only."""

    t: float
    state: QuadBoatState
    state_t: float
    other_reliable: bool = True
    rel_sigma_m: float = 0.0
    heave: Optional[np.ndarray] = None
    heave_rate: Optional[np.ndarray] = None
    other_age_s: float = 0.0
    gnss_quality: str = ""


@dataclass
class SupervisorOutput:
    mode: Mode
    drone: DroneCommand
    boat: BoatCommand
    step: Optional[LandingStep]  # the controller result of this sample (None if not run)
    replayed: int = 0            # index into the replayed plan (0 = fresh plan)
    clipped: bool = False
