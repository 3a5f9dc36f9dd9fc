"""Quadcopter (DJI Matrice 100) + boat models of thesis sections 3.5 and 4.5.

Frames: a local level frame with x, y horizontal and h (or z) up, metres;
angles in radians; time in seconds. Drone parameters are Table C.1 of the
thesis. Two values are not in Table C.1 and are documented here:

* linear drag k_d = 0.1 1/s, read off the B.1 test model (velocity diagonal
  0.99 at dt = 0.1 s means exp(-k_d 0.1) = 0.99);
* the boat's first-order speed and course time constants, which the thesis
  does not identify (C.3 only shows CB90 capability plots): 3.0 s and 2.0 s,
  unit gains, chosen as plausible for a small fast boat.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from control.mpc.linear_model import (LinearModel, RelativeReduction, block_diag_models, reduce_model,
                                      relative_reduction)

G = 9.81


@dataclass(frozen=True)
class QuadParams:
    """Closed-loop attitude/velocity responses of the quadcopter (Table C.1)."""

    k_phi: float = 0.95
    w_phi: float = 9.0
    xi_phi: float = 0.72
    k_theta: float = 1.0
    w_theta: float = 11.0
    xi_theta: float = 0.7
    k_psi: float = 1.0
    tau_psi: float = 0.1
    k_w: float = 1.0
    tau_w: float = 0.4
    kd_x: float = 0.1
    kd_y: float = 0.1


@dataclass(frozen=True)
class BoatParams:
    """First-order speed and course response of the boat (3.21, simplified)."""

    k_v: float = 1.0
    tau_v: float = 3.0
    k_chi: float = 1.0
    tau_chi: float = 2.0


QUAD_H_STATES = ("x_uav", "y_uav", "vx", "vy", "phi", "theta", "w1", "w2",
                 "x_usv", "y_usv", "v_usv", "dchi_usv")
QUAD_H_INPUTS = ("phi_cmd", "theta_cmd", "v_usv_cmd", "dchi_usv_cmd")


def quad_horizontal_continuous(p: QuadParams = QuadParams(), psi0: float = 0.0) -> LinearModel:
    """Drone horizontal dynamics of section 4.5, linearized about heading psi0 (v_z' = 0)."""
    A = np.zeros((8, 8))
    B = np.zeros((8, 2))
    A[0, 2] = A[1, 3] = 1.0
    A[2, 2], A[2, 5], A[2, 4] = -p.kd_x, G * np.cos(psi0), G * np.sin(psi0)
    A[3, 3], A[3, 5], A[3, 4] = -p.kd_y, G * np.sin(psi0), -G * np.cos(psi0)
    A[4, 6] = A[5, 7] = 1.0
    A[6, 4], A[6, 6], B[6, 0] = -p.w_phi**2, -2 * p.w_phi * p.xi_phi, p.k_phi * p.w_phi**2
    A[7, 5], A[7, 7], B[7, 1] = -p.w_theta**2, -2 * p.w_theta * p.xi_theta, p.k_theta * p.w_theta**2
    return LinearModel(A, B, QUAD_H_STATES[:8], QUAD_H_INPUTS[:2])


def boat_continuous(p: BoatParams = BoatParams(), v0: float = 0.0, chi0: float = 0.0) -> LinearModel:
    """Boat position, speed and course deviation dchi = chi - chi0, linearized about (v0, chi0).

    x' = v cos(chi) ~ cos(chi0) v - v0 sin(chi0) dchi (exact at the trim point, no affine term).
    """
    A = np.zeros((4, 4))
    B = np.zeros((4, 2))
    A[0, 2], A[0, 3] = np.cos(chi0), -v0 * np.sin(chi0)
    A[1, 2], A[1, 3] = np.sin(chi0), v0 * np.cos(chi0)
    A[2, 2], B[2, 0] = -1.0 / p.tau_v, p.k_v / p.tau_v
    A[3, 3], B[3, 1] = -1.0 / p.tau_chi, p.k_chi / p.tau_chi
    return LinearModel(A, B, QUAD_H_STATES[8:], QUAD_H_INPUTS[2:])


def quadboat_horizontal_continuous(qp: QuadParams = QuadParams(), bp: BoatParams = BoatParams(),
                                   psi0: float = 0.0, v0: float = 0.0, chi0: float | None = None) -> LinearModel:
    """Stacked 12-state horizontal model [drone; boat] (absolute positions)."""
    chi0 = psi0 if chi0 is None else chi0
    return block_diag_models(quad_horizontal_continuous(qp, psi0), boat_continuous(bp, v0, chi0))


def quadboat_reduction(full: LinearModel) -> RelativeReduction:
    """N matrix: [dx, dy, vx, vy, phi, theta, w1, w2, v_usv, dchi_usv] (B.2 state order)."""
    return relative_reduction(full, ("x_uav", "y_uav"), ("x_usv", "y_usv"))


def quadboat_horizontal_reduced(full: LinearModel) -> LinearModel:
    return reduce_model(full, quadboat_reduction(full))


def quad_vertical_continuous(p: QuadParams = QuadParams()) -> LinearModel:
    """[h, vz] with h' = vz, vz' = (k_w vz_cmd - vz) / tau_w (section 4.5)."""
    A = np.array([[0.0, 1.0], [0.0, -1.0 / p.tau_w]])
    B = np.array([[0.0], [p.k_w / p.tau_w]])
    return LinearModel(A, B, ("h", "vz"), ("vz_cmd",))


def quad12_continuous(p: QuadParams = QuadParams(), psi0: float = 0.0) -> LinearModel:
    """Full 12-state linearized quadcopter (3.19 about hover, heading psi0).

    States [x, y, z, vx, vy, vz, phi, theta, psi, w1, w2, w3];
    inputs [vz_cmd, phi_cmd, theta_cmd, psidot_cmd] (the B.1 ordering).
    """
    A = np.zeros((12, 12))
    B = np.zeros((12, 4))
    A[0, 3] = A[1, 4] = A[2, 5] = 1.0
    A[3, 3], A[3, 7], A[3, 6] = -p.kd_x, G * np.cos(psi0), G * np.sin(psi0)
    A[4, 4], A[4, 7], A[4, 6] = -p.kd_y, G * np.sin(psi0), -G * np.cos(psi0)
    A[5, 5], B[5, 0] = -1.0 / p.tau_w, p.k_w / p.tau_w
    A[6, 9] = A[7, 10] = A[8, 11] = 1.0
    A[9, 6], A[9, 9], B[9, 1] = -p.w_phi**2, -2 * p.w_phi * p.xi_phi, p.k_phi * p.w_phi**2
    A[10, 7], A[10, 10], B[10, 2] = -p.w_theta**2, -2 * p.w_theta * p.xi_theta, p.k_theta * p.w_theta**2
    A[11, 11], B[11, 3] = -1.0 / p.tau_psi, p.k_psi / p.tau_psi
    states = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "w1", "w2", "w3")
    return LinearModel(A, B, states, ("vz_cmd", "phi_cmd", "theta_cmd", "psidot_cmd"))


# ---------------------------------------------------------------- nonlinear models
QUAD_NL_STATES = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "w1", "w2", "w3")
QUAD_NL_INPUTS = ("phi_cmd", "theta_cmd", "psidot_cmd", "vz_cmd")


def quad_nonlinear(x: np.ndarray, u: np.ndarray, t: float = 0.0, p: QuadParams = QuadParams(),
                   accel_ext=None) -> np.ndarray:
    """Nonlinear quadcopter (3.18) with the thrust law of section 3.5 (no small-angle step).

    The thrust realises v_z' = (k_w vz_cmd - vz)/tau_w, so the horizontal
    acceleration is (g + v_z') times the exact attitude factors of 3.5.
    ``accel_ext(t)`` (m/s^2, 3-vector, e.g. wind force / mass) is added.
    """
    px, py, pz, vx, vy, vz, phi, th, psi, w1, w2, w3 = x
    phi_c, th_c, psid_c, vz_c = u
    vz_dot = (p.k_w * vz_c - vz) / p.tau_w
    ax = (np.cos(psi) * np.tan(th) + np.sin(psi) * np.tan(phi) / np.cos(th)) * (G + vz_dot) - p.kd_x * vx
    ay = (np.sin(psi) * np.tan(th) - np.cos(psi) * np.tan(phi) / np.cos(th)) * (G + vz_dot) - p.kd_y * vy
    az = vz_dot
    if accel_ext is not None:
        e = accel_ext(t)
        ax, ay, az = ax + e[0], ay + e[1], az + e[2]
    return np.array([
        vx, vy, vz, ax, ay, az, w1, w2, w3,
        -p.w_phi**2 * phi - 2 * p.w_phi * p.xi_phi * w1 + p.k_phi * p.w_phi**2 * phi_c,
        -p.w_theta**2 * th - 2 * p.w_theta * p.xi_theta * w2 + p.k_theta * p.w_theta**2 * th_c,
        (-w3 + p.k_psi * psid_c) / p.tau_psi,
    ])


BOAT_NL_STATES = ("x", "y", "v", "chi")
BOAT_NL_INPUTS = ("v_cmd", "chi_cmd")


def boat_nonlinear(x: np.ndarray, u: np.ndarray, t: float = 0.0, p: BoatParams = BoatParams()) -> np.ndarray:
    """Nonlinear boat (3.21 with first-order speed): [x, y, v, chi], inputs [v_cmd, chi_cmd] (absolute course)."""
    _, _, v, chi = x
    v_c, chi_c = u
    return np.array([v * np.cos(chi), v * np.sin(chi), (p.k_v * v_c - v) / p.tau_v,
                     (p.k_chi * chi_c - chi) / p.tau_chi])


def boat_accel(v: float, chi: float, v_cmd: float, chi_cmd: float, p: BoatParams = BoatParams()) -> tuple[float, float]:
    """Horizontal acceleration (x, y; m/s^2) of boat_nonlinear at speed v (m/s) and course chi
    (rad, from east CCW) under the commands (v_cmd m/s, chi_cmd rad): d/dt (v cos chi, v sin chi).
    The course error is taken the short way round, so a course estimate from atan2 may sit
    on the other side of +-pi from the command."""
    dchi = math.remainder(p.k_chi * chi_cmd - chi, 2.0 * math.pi)
    vdot = (p.k_v * v_cmd - v) / p.tau_v
    w = dchi / p.tau_chi
    c, s = math.cos(chi), math.sin(chi)
    return vdot * c - v * w * s, vdot * s + v * w * c


@dataclass(frozen=True)
class SineHeave:
    """Deck heave z(t) = A sin(2 pi f t + phase) (section 3.5.2), metres."""

    amplitude: float = 0.0
    frequency_hz: float = 0.1
    phase: float = 0.0

    def z(self, t):
        return self.amplitude * np.sin(2 * np.pi * self.frequency_hz * np.asarray(t) + self.phase)

    def zdot(self, t):
        w = 2 * np.pi * self.frequency_hz
        return self.amplitude * w * np.cos(w * np.asarray(t) + self.phase)
