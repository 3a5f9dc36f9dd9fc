"""Fixed-wing drone + ground vehicle models of thesis section 3.4 with the
FlightGear values of appendix C.1.

Frame: runway-aligned local frame (x along the runway, y left, h up), metres,
radians, seconds; the linearization is about course 0 (runway direction) and
ground speed v0. The lateral course dynamics use the identified C.1 model
(states chi and x3 ~ tan(phi) g / v); the UGV speed has the C.1 acceleration
time constant 10 s and its heading the 0.7 s time constant (unit gains).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from control.mpc.linear_model import LinearModel, block_diag_models, reduce_model, relative_reduction


@dataclass(frozen=True)
class FixedWingParams:
    tau_a: float = 0.6
    k_a: float = 0.98
    tau_gamma: float = 0.87
    k_gamma: float = 1.0
    k1: float = 2.2
    k2: float = 2.98
    k3: float = 2.1
    k4: float = 0.85


@dataclass(frozen=True)
class UGVParams:
    tau_a: float = 10.0
    k_a: float = 1.0
    tau_chi: float = 0.7
    k_chi: float = 1.0


FW_H_STATES = ("x_uav", "y_uav", "v_uav", "a_uav", "chi_uav", "x3_uav", "x_ugv", "y_ugv", "v_ugv", "a_ugv", "chi_ugv")
FW_H_INPUTS = ("a_cmd_uav", "chi_cmd_uav", "a_cmd_ugv", "chi_cmd_ugv")


def fixedwing_horizontal_continuous(p: FixedWingParams = FixedWingParams(), v0: float = 20.0) -> LinearModel:
    """UAV horizontal part of (3.7) linearized about course 0, speed v0, gamma 0."""
    A = np.zeros((6, 6))
    B = np.zeros((6, 2))
    A[0, 2] = 1.0
    A[1, 4] = v0
    A[2, 3] = 1.0
    A[3, 3], B[3, 0] = -1.0 / p.tau_a, p.k_a / p.tau_a
    A[4, 4], A[4, 5], B[4, 1] = -p.k1, p.k2, p.k1
    A[5, 4], A[5, 5], B[5, 1] = -p.k3, p.k4, p.k3
    return LinearModel(A, B, FW_H_STATES[:6], FW_H_INPUTS[:2])


def ugv_continuous(p: UGVParams = UGVParams(), v0: float = 20.0) -> LinearModel:
    """UGV (3.8) linearized about course 0 and speed v0."""
    A = np.zeros((5, 5))
    B = np.zeros((5, 2))
    A[0, 2] = 1.0
    A[1, 4] = v0
    A[2, 3] = 1.0
    A[3, 3], B[3, 0] = -1.0 / p.tau_a, p.k_a / p.tau_a
    A[4, 4], B[4, 1] = -1.0 / p.tau_chi, p.k_chi / p.tau_chi
    return LinearModel(A, B, FW_H_STATES[6:], FW_H_INPUTS[2:])


def fw_ugv_horizontal_continuous(pf: FixedWingParams = FixedWingParams(), pg: UGVParams = UGVParams(),
                                 v0: float = 20.0) -> LinearModel:
    return block_diag_models(fixedwing_horizontal_continuous(pf, v0), ugv_continuous(pg, v0))


def fw_ugv_reduction(full: LinearModel):
    return relative_reduction(full, ("x_uav", "y_uav"), ("x_ugv", "y_ugv"))


def fw_ugv_horizontal_reduced(full: LinearModel) -> LinearModel:
    return reduce_model(full, fw_ugv_reduction(full))


def fixedwing_vertical_ltv(v_star: np.ndarray, dt: float, p: FixedWingParams = FixedWingParams()):
    """Discrete LTV vertical model (4.10): [h, gamma], h' = v*(t) gamma, gamma' = (k_g gamma_cmd - gamma)/tau_g.

    ``v_star`` (m/s, length N) is the ground speed predicted by the horizontal
    MPC; each stage is discretized exactly (ZOH) with its own speed, in closed
    form (the same result as c2d_zoh, without N matrix exponentials).
    Returns arrays A (N, 2, 2), B (N, 2, 1).
    """
    v = np.asarray(v_star, dtype=float).ravel()
    tau, k = p.tau_gamma, p.k_gamma
    e = np.exp(-dt / tau)
    As = np.zeros((v.size, 2, 2))
    Bs = np.zeros((v.size, 2, 1))
    As[:, 0, 0] = 1.0
    As[:, 0, 1] = v * tau * (1.0 - e)
    As[:, 1, 1] = e
    Bs[:, 0, 0] = v * k * (dt - tau * (1.0 - e))
    Bs[:, 1, 0] = k * (1.0 - e)
    return As, Bs


def fixedwing_nonlinear(x: np.ndarray, u: np.ndarray, t: float = 0.0, p: FixedWingParams = FixedWingParams(),
                        accel_ext=None) -> np.ndarray:
    """(3.7) with the C.1 course model. State [x, y, h, v, a, gamma, chi, x3]; inputs [a_cmd, gamma_cmd, chi_cmd]."""
    _, _, _, v, a, gam, chi, x3 = x
    a_c, g_c, chi_c = u
    dv = a
    if accel_ext is not None:
        dv = dv + accel_ext(t)[0]
    return np.array([
        v * np.cos(gam) * np.cos(chi), v * np.cos(gam) * np.sin(chi), v * np.sin(gam), dv,
        (p.k_a * a_c - a) / p.tau_a, (p.k_gamma * g_c - gam) / p.tau_gamma,
        -p.k1 * chi + p.k2 * x3 + p.k1 * chi_c, -p.k3 * chi + p.k4 * x3 + p.k3 * chi_c,
    ])


def ugv_nonlinear(x: np.ndarray, u: np.ndarray, t: float = 0.0, p: UGVParams = UGVParams()) -> np.ndarray:
    """(3.8): state [x, y, v, a, chi], inputs [a_cmd, chi_cmd]."""
    _, _, v, a, chi = x
    a_c, chi_c = u
    return np.array([v * np.cos(chi), v * np.sin(chi), a, (p.k_a * a_c - a) / p.tau_a,
                     (p.k_chi * chi_c - chi) / p.tau_chi])
