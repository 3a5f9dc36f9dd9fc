"""What the cooperative EKF publishes each step (thesis Algorithm 4 'Publish'), in the frames the
MPC uses (thesis 2.4): ENU inertial positions/velocities, FLU body velocity, ZYX Euler angles."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class VehicleEstimate:
    """One vehicle's estimate at time t (s).

    pos, vel: ENU (m, m/s); quat: body FLU -> ENU [w,x,y,z]; euler: [roll, pitch, yaw] rad
    (yaw from east, CCW); vel_body: FLU (m/s); accel_bias (FLU m/s^2), gyro_bias (FLU rad/s);
    cov: 15x15 error-state covariance (δp, δv, δθ ENU rad, δb_a, δb_g);
    aiding_age_s: seconds since the newest accepted position measurement of it (GNSS fix,
    shared state or relative baseline; inf if none yet); reliable: aiding_age_s <= the filter's timeout."""

    pos: np.ndarray
    vel: np.ndarray
    quat: np.ndarray
    euler: np.ndarray
    vel_body: np.ndarray
    accel_bias: np.ndarray
    gyro_bias: np.ndarray
    cov: np.ndarray
    aiding_age_s: float
    reliable: bool


@dataclass(frozen=True)
class RelativeState:
    """Drone minus boat at time t (s): pos = [Δx, Δy, Δh] (ENU m), vel = their rates (ENU m/s),
    cov = 6x6 covariance of [pos, vel]. `reliable` is False when the other vehicle's data is
    older than the timeout: the controller must then not trust this relative state."""

    t: float
    pos: np.ndarray
    vel: np.ndarray
    cov: np.ndarray
    reliable: bool
    other_age_s: float


@dataclass(frozen=True)
class FilterOutput:
    """Everything published at one filter step; `rejected` counts refused inputs by reason
    since the filter started."""

    t: float
    drone: VehicleEstimate
    boat: VehicleEstimate
    relative: RelativeState
    other_reliable: bool
    rejected: dict = field(default_factory=dict)
