"""Checks of the per-step inputs of CooperativeEKF.step: each vehicle's IMU sample and known
acceleration. Each returns (the input to use or None, the reason it was refused or None); a
wrong type is a programming error and raises ValueError naming the argument."""

from __future__ import annotations

from typing import Optional

import numpy as np

from estimation.measurements import ImuSample

# IMU plausibility limits: beyond these the sample is a sensor fault, not motion
MAX_ACCEL = 16 * 9.80665  # m/s^2
MAX_GYRO = 35.0  # rad/s


def check_imu(imu: Optional[ImuSample], t_prev: float, t: float, tol: float, name: str):
    """The IMU sample held over (t_prev, t] s (tol s either side), or why it is refused."""
    if imu is None:
        return None, None
    if not isinstance(imu, ImuSample):
        raise ValueError(f"imu_{name} must be an ImuSample or None, got {type(imu).__name__}")
    # one taken well outside the step belongs to another step
    if not (t_prev - tol <= imu.t <= t + tol):
        return None, f"imu_{name}_time"
    if imu._max_abs[0] > MAX_ACCEL or imu._max_abs[1] > MAX_GYRO:
        return None, f"imu_{name}_out_of_range"
    return imu, None


def check_accel(accel, name: str):
    """A known acceleration (3,) ENU m/s^2 as a float array, or why it is refused (a
    non-finite or implausible one is a fault upstream, not motion)."""
    if accel is None:
        return None, None
    try:
        a = np.asarray(accel, dtype=float).reshape(3)
    except (TypeError, ValueError):
        raise ValueError(f"accel_{name} must be 3 numbers (ENU m/s^2) or None, got {accel!r}") from None
    if not (np.isfinite(a).all() and float(np.abs(a).max()) <= MAX_ACCEL):
        return None, f"accel_{name}_out_of_range"
    return a, None
