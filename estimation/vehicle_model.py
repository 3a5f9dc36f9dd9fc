"""Process model of one vehicle in the error-state (multiplicative) EKF.

Nominal state per vehicle (16): p (ENU m), v (ENU m/s), q (body FLU -> ENU, [w,x,y,z]),
b_a (accelerometer bias, FLU m/s^2), b_g (gyro bias, FLU rad/s).
Error state per vehicle (15): δp, δv, δθ (ENU-frame small rotation, R_true = Exp(δθ) R),
δb_a, δb_g. The error state keeps the quaternion's unit-norm constraint out of the covariance,
which is why a 4-element quaternion state (thesis 6.2.2) becomes 3 covariance rows here.

Two propagation models:
* strapdown (IMU available): v' = R(q)(f - b_a) + g, q' = q ⊗ (ω - b_g) (thesis 2.4 kinematics);
* free (no IMU for this vehicle this step, e.g. the other vehicle when only its broadcast state
  arrives): constant velocity and attitude driven by white acceleration / rotation noise, or,
  when the vehicle's acceleration is known (the drone knows the speed and course commands it
  sends the boat, and the boat's response to them), that acceleration plus a smaller white
  noise for the model error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from estimation.quaternion import quat_exp, quat_multiply, quat_to_rot

GRAVITY_ENU = np.array([0.0, 0.0, -9.80665])  # m/s^2, up is +z

NX = 16  # nominal state size per vehicle
NE = 15  # error state size per vehicle
P_, V_, Q_, BA_, BG_ = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13), slice(13, 16)
EP, EV, ETH, EBA, EBG = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15)


@dataclass(frozen=True)
class ProcessNoise:
    """Continuous-time noise densities of one vehicle.

    accel_nd: accelerometer white noise, m/s^2/sqrt(Hz); gyro_nd: gyro white noise,
    rad/s/sqrt(Hz); accel_bias_rw: m/s^3/sqrt(Hz); gyro_bias_rw: rad/s^2/sqrt(Hz);
    free_accel_nd / free_rot_nd: white acceleration (m/s^2/sqrt(Hz)) and rotation-rate
    (rad/s/sqrt(Hz)) noise of the free model used when no IMU sample is available.
    known_accel_nd: white acceleration (m/s^2/sqrt(Hz)) about a known acceleration given to
    the free model: the error of predicting the vehicle from its commands (command delay and
    loss, an unmodelled current or wave push). 0.3 covers a boat's 0.1-0.3 m/s^2 of
    unpredicted surge/sway; 1.0 for free_accel_nd covers its commanded manoeuvres themselves.
    """

    accel_nd: float = 0.02
    gyro_nd: float = 0.002
    accel_bias_rw: float = 1e-4
    gyro_bias_rw: float = 1e-5
    free_accel_nd: float = 1.0
    free_rot_nd: float = 0.05
    known_accel_nd: float = 0.3

    def __post_init__(self):
        for name in ("accel_nd", "gyro_nd", "accel_bias_rw", "gyro_bias_rw", "free_accel_nd", "free_rot_nd",
                     "known_accel_nd"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"ProcessNoise.{name} must be a finite number >= 0, got {v!r}")


def propagate_strapdown(x: np.ndarray, f_meas: np.ndarray, w_meas: np.ndarray, dt: float,
                        noise: ProcessNoise, F: np.ndarray, Q: np.ndarray) -> None:
    """Advance nominal state `x` (16,) by `dt` s with IMU specific force `f_meas` (FLU m/s^2) and
    rate `w_meas` (FLU rad/s), in place; write the 15x15 error transition into `F` and the
    discrete process noise into `Q` (both views that already hold zeros off the written blocks)."""
    R = quat_to_rot(x[Q_])
    a_sf = R @ (f_meas - x[BA_])  # specific force in ENU
    acc = a_sf + GRAVITY_ENU
    x[P_] += x[V_] * dt + 0.5 * dt * dt * acc
    x[V_] += acc * dt
    q = quat_multiply(x[Q_], quat_exp((w_meas - x[BG_]) * dt))
    x[Q_] = q / math.sqrt(q @ q)

    # first-order discretisation of the error dynamics; dt^2 terms on δp keep the position rows
    # consistent with the second-order nominal position step above
    S = np.array([[0.0, -a_sf[2], a_sf[1]], [a_sf[2], 0.0, -a_sf[0]], [-a_sf[1], a_sf[0], 0.0]])
    F[:] = 0.0
    F[range(NE), range(NE)] = 1.0
    F[EP, EV] = np.eye(3) * dt
    F[EV, ETH] = -S * dt
    F[EP, ETH] = -0.5 * dt * dt * S
    F[EV, EBA] = -R * dt
    F[EP, EBA] = -0.5 * dt * dt * R
    F[ETH, EBG] = -R * dt

    qa = noise.accel_nd ** 2
    qg = noise.gyro_nd ** 2
    Q[:] = 0.0
    # isotropic white noise is invariant under the body->ENU rotation, so R Σ R^T = Σ
    _white_accel_block(Q, EP, EV, qa, dt)
    Q[ETH, ETH] = np.eye(3) * (qg * dt)
    Q[EBA, EBA] = np.eye(3) * (noise.accel_bias_rw ** 2 * dt)
    Q[EBG, EBG] = np.eye(3) * (noise.gyro_bias_rw ** 2 * dt)


def propagate_free(x: np.ndarray, dt: float, noise: ProcessNoise, F: np.ndarray, Q: np.ndarray,
                   accel: np.ndarray | None = None) -> None:
    """Constant-velocity / constant-attitude step of `x` (16,) by `dt` s, in place; F, Q as in
    propagate_strapdown. Biases are held (no IMU is being corrected). accel: known acceleration
    over the step (ENU m/s^2), then with noise.known_accel_nd instead of free_accel_nd. Its
    dependence on the state (a boat's speed response) is left out of F: over a 20 ms step it
    is dt / tau ~ 1 % of the identity."""
    if accel is None:
        x[P_] += x[V_] * dt
        qa = noise.free_accel_nd ** 2
    else:
        x[P_] += x[V_] * dt + 0.5 * dt * dt * accel
        x[V_] += accel * dt
        qa = noise.known_accel_nd ** 2
    F[:] = 0.0
    F[range(NE), range(NE)] = 1.0
    F[EP, EV] = np.eye(3) * dt
    Q[:] = 0.0
    _white_accel_block(Q, EP, EV, qa, dt)
    Q[ETH, ETH] = np.eye(3) * (noise.free_rot_nd ** 2 * dt)


def _white_accel_block(Q: np.ndarray, ip: slice, iv: slice, qa: float, dt: float) -> None:
    """Exact discretisation of white acceleration of density qa (m^2/s^3) on (position, velocity)."""
    Q[ip, ip] = np.eye(3) * (qa * dt ** 3 / 3.0)
    Q[ip, iv] = np.eye(3) * (qa * dt ** 2 / 2.0)
    Q[iv, ip] = np.eye(3) * (qa * dt ** 2 / 2.0)
    Q[iv, iv] = np.eye(3) * (qa * dt)
