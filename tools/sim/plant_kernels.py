"""Compiled truth dynamics for tools.sim.plant: RK4 of the nonlinear quadcopter (3.18,
control.quadboat.model.quad_nonlinear) and boat (3.21, boat_nonlinear), and the drone's
ideal IMU reading.

Why compiled: the plant is integrated every 20 ms with two RK4 substeps (8 derivative
evaluations) plus one for the IMU; as numpy scalar code these were ~11 % of a Monte Carlo
landing's time (cProfile of a quad-boat run), about as much as the OSQP solves of the
vertical MPC. The equations are the ones of control.quadboat.model, written out for
numba; tests/test_sim.py pins both integrators and the IMU to the reference functions.

Parameter vectors (see quad_params / boat_params): the QuadParams / BoatParams fields in
a fixed order. Wind: steady (2,) m/s^2 plus gust windows [t0, t1) with accelerations (n, 2).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

# kernels called only from kernels: no CPython/C wrappers to compile (control/qp/ipm_riccati.py)
INNER = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True}

from control.quadboat.model import G, BoatParams, QuadParams


def quad_params(p: QuadParams) -> np.ndarray:
    return np.array([p.k_phi, p.w_phi, p.xi_phi, p.k_theta, p.w_theta, p.xi_theta, p.k_psi, p.tau_psi,
                     p.k_w, p.tau_w, p.kd_x, p.kd_y], float)


def boat_params(p: BoatParams) -> np.ndarray:
    return np.array([p.k_v, p.tau_v, p.k_chi, p.tau_chi], float)


@njit(cache=True, **INNER)
def _wind(t, steady, g_t0, g_t1, g_acc, out):
    out[0], out[1] = steady[0], steady[1]
    for j in range(g_t0.size):
        if g_t0[j] <= t < g_t1[j]:
            out[0] += g_acc[j, 0]
            out[1] += g_acc[j, 1]


@njit(cache=True, **INNER)
def _quad_deriv(x, u, p, ax_ext, ay_ext, d):
    vz_dot = (p[8] * u[3] - x[5]) / p[9]
    phi, th, psi = x[6], x[7], x[8]
    cps, sps = math.cos(psi), math.sin(psi)
    tth, tph_c = math.tan(th), math.tan(phi) / math.cos(th)
    d[0], d[1], d[2] = x[3], x[4], x[5]
    d[3] = (cps * tth + sps * tph_c) * (G + vz_dot) - p[10] * x[3] + ax_ext
    d[4] = (sps * tth - cps * tph_c) * (G + vz_dot) - p[11] * x[4] + ay_ext
    d[5] = vz_dot
    d[6], d[7], d[8] = x[9], x[10], x[11]
    d[9] = -p[1] ** 2 * phi - 2 * p[1] * p[2] * x[9] + p[0] * p[1] ** 2 * u[0]
    d[10] = -p[4] ** 2 * th - 2 * p[4] * p[5] * x[10] + p[3] * p[4] ** 2 * u[1]
    d[11] = (-x[11] + p[6] * u[2]) / p[7]


@njit(cache=True, inline="always")  # into plant_step: see drone_imu_ideal
def drone_rk4(x, u, t, dt, substeps, p, steady, g_t0, g_t1, g_acc):
    """x (12,) after dt s of RK4 with the command u (4,) held; wind evaluated at every stage time."""
    h = dt / substeps
    x = x.copy()
    k1, k2, k3, k4 = np.empty(12), np.empty(12), np.empty(12), np.empty(12)
    xt = np.empty(12)
    w = np.empty(2)
    for i in range(substeps):
        ti = t + i * h
        _wind(ti, steady, g_t0, g_t1, g_acc, w)
        _quad_deriv(x, u, p, w[0], w[1], k1)
        _wind(ti + 0.5 * h, steady, g_t0, g_t1, g_acc, w)
        for j in range(12):
            xt[j] = x[j] + 0.5 * h * k1[j]
        _quad_deriv(xt, u, p, w[0], w[1], k2)
        for j in range(12):
            xt[j] = x[j] + 0.5 * h * k2[j]
        _quad_deriv(xt, u, p, w[0], w[1], k3)
        _wind(ti + h, steady, g_t0, g_t1, g_acc, w)
        for j in range(12):
            xt[j] = x[j] + h * k3[j]
        _quad_deriv(xt, u, p, w[0], w[1], k4)
        for j in range(12):
            x[j] = x[j] + (h / 6.0) * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j])
    return x


@njit(cache=True, **INNER)
def _boat_deriv(x, u, p, d):
    d[0] = x[2] * math.cos(x[3])
    d[1] = x[2] * math.sin(x[3])
    d[2] = (p[0] * u[0] - x[2]) / p[1]
    d[3] = (p[2] * u[1] - x[3]) / p[3]


@njit(cache=True, inline="always")  # into plant_step: see drone_imu_ideal
def boat_rk4(x, u, dt, p):
    """Boat state [x, y, v, chi] after one RK4 step of dt s (command held)."""
    k1, k2, k3, k4, xt = np.empty(4), np.empty(4), np.empty(4), np.empty(4), np.empty(4)
    _boat_deriv(x, u, p, k1)
    for j in range(4):
        xt[j] = x[j] + 0.5 * dt * k1[j]
    _boat_deriv(xt, u, p, k2)
    for j in range(4):
        xt[j] = x[j] + 0.5 * dt * k2[j]
    _boat_deriv(xt, u, p, k3)
    for j in range(4):
        xt[j] = x[j] + dt * k3[j]
    _boat_deriv(xt, u, p, k4)
    out = np.empty(4)
    for j in range(4):
        out[j] = x[j] + (dt / 6.0) * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j])
    return out


# inline="always": numba inlines the body into its one compiled caller (drone_imu_noisy; the rk4s:
# plant_step) instead of also compiling, optimizing and emitting it as a function of its own
# (~0.3-0.5 s of a first run's compilation each, numba's compile events); called from Python it
# compiles as any kernel.
@njit(cache=True, inline="always")
def drone_imu_ideal(x, u, t, p, steady, g_t0, g_t1, g_acc, gravity_z):
    """Noise-free specific force (m/s^2) and angular rate (rad/s), both FLU, of the drone at
    state x under command u: f = R^T (a - g) with R the ZYX rotation, rates from the Euler rates."""
    w = np.empty(2)
    _wind(t, steady, g_t0, g_t1, g_acc, w)
    d = np.empty(12)
    _quad_deriv(x, u, p, w[0], w[1], d)
    phi, th, psi = x[6], x[7], x[8]
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    fx, fy, fz = d[3], d[4], d[5] - gravity_z
    # R^T f: rows of R^T are the columns of R (rot_zyx in tools.sim.plant)
    f = np.empty(3)
    f[0] = cp * ct * fx + sp * ct * fy - st * fz
    f[1] = (cp * st * sf - sp * cf) * fx + (sp * st * sf + cp * cf) * fy + ct * sf * fz
    f[2] = (cp * st * cf + sp * sf) * fx + (sp * st * cf - cp * sf) * fy + ct * cf * fz
    w1, w2, w3 = x[9], x[10], x[11]
    r = np.empty(3)
    r[0] = w1 - w3 * st
    r[1] = w2 * cf + w3 * sf * ct
    r[2] = -w2 * sf + w3 * cf * ct
    return f, r


@njit(cache=True)
def drone_imu_noisy(x, u, t, p, steady, g_t0, g_t1, g_acc, gravity_z, bias, accel_noise, gyro_noise, n):
    """drone_imu_ideal plus the sensor errors: f + (bias + accel_noise n[0:3]), w + gyro_noise n[3:6]
    (n: 6 standard normal draws). One call instead of the ideal kernel and four tiny numpy
    operations per 50 Hz sample; the same arithmetic element by element."""
    f, r = drone_imu_ideal(x, u, t, p, steady, g_t0, g_t1, g_acc, gravity_z)
    for k in range(3):
        f[k] = f[k] + (bias[k] + accel_noise * n[k])
        r[k] = r[k] + gyro_noise * n[3 + k]
    return f, r


@njit(cache=True)
def deck_heave(t, amp, omega, phase, out):
    """Deck heave z, dz/dt, d2z/dt2 (m, m/s, m/s^2) of the wave sum at time t into out (3,)."""
    z = zd = zdd = 0.0
    for j in range(amp.size):
        a, w = amp[j], omega[j]
        s, c = math.sin(w * t + phase[j]), math.cos(w * t + phase[j])
        z, zd, zdd = z + a * s, zd + a * w * c, zdd - a * w * w * s
    out[0], out[1], out[2] = z, zd, zdd


@njit(cache=True)
def plant_step(drone, boat, u_drone, u_boat, t, dt, substeps, qp, bp, steady, g_t0, g_t1, g_acc, amp, omega,
               phase, drone_free, deck):
    """One plant step of dt s from time t: the drone's RK4 (when drone_free; else it is returned
    unchanged), the boat's, and the deck heave at t + dt into deck (3,). Returns the new drone
    and boat states (fresh arrays)."""
    d = drone_rk4(drone, u_drone, t, dt, substeps, qp, steady, g_t0, g_t1, g_acc) if drone_free else drone
    b = boat_rk4(boat, u_boat, dt, bp)
    deck_heave(t + dt, amp, omega, phase, deck)
    return d, b


@njit(cache=True)
def sinusoid_sum(tau, amp, omega, phase):
    """z = Σ amp_j sin(omega_j tau + phase_j) and its rate Σ amp_j omega_j cos(...) at the times
    tau (s): the deck heave (m) and rate (m/s) of a heave model over the controller's horizon,
    one call instead of ~20 numpy operations on 51 stage times."""
    z = np.zeros(tau.size)
    zd = np.zeros(tau.size)
    for j in range(amp.size):
        a, w, p = amp[j], omega[j], phase[j]
        aw = a * w
        for i in range(tau.size):
            ph = w * tau[i] + p
            z[i] += a * math.sin(ph)
            zd[i] += aw * math.cos(ph)
    return z, zd
