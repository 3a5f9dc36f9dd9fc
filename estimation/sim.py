"""Simulated truth and sensors for the cooperative landing: a quadcopter following a landing
profile onto a boat that accelerates from 0 to 5 m/s with sinusoidal heave.

The truth is integrated with the same discrete strapdown equations the filter uses, from
noise-free IMU samples derived from analytic accelerations and attitudes, so the only errors
the filter sees are the simulated sensor errors (white noise, constant biases drawn from the
filter's prior, latency, dropouts). Used by the tests and benchmarks/estimation.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from estimation.ekf import VehicleInit
from estimation.measurements import GnssFix, HeadingFix, HeightFix, ImuSample, RelativeBaseline, SharedState
from estimation.quaternion import euler_to_quat, quat_exp, quat_log, quat_multiply, quat_to_rot, rot_to_quat
from estimation.vehicle_model import GRAVITY_ENU, ProcessNoise


@dataclass(frozen=True)
class SimConfig:
    """Scenario and sensor parameters (SI units, ENU/FLU). Rates in Hz, sigmas 1-sigma."""

    duration: float = 60.0
    dt: float = 0.02
    boat_speed: float = 5.0
    heave_amp: float = 0.8
    heave_period: float = 7.0
    start_offset: tuple = (-30.0, 10.0, 20.0)  # drone minus boat at t=0, m
    end_offset: tuple = (0.0, 0.0, 1.0)
    boat_imu_shared: bool = True  # boat IMU relayed to the drone's filter (thesis Algorithm 4)
    accel_nd: float = 0.01  # m/s^2/sqrt(Hz)
    gyro_nd: float = 0.001  # rad/s/sqrt(Hz)
    accel_bias_sigma: float = 0.05
    gyro_bias_sigma: float = 0.002
    gnss_rate: float = 5.0
    gnss_pos_sigma: tuple = (1.0, 1.0, 2.0)
    gnss_vel_sigma: float = 0.1
    gnss_time_offset: float = 0.007  # receiver epochs are not aligned with IMU ticks, s
    rel_rate: float = 5.0
    rel_sigma: tuple = (0.02, 0.02, 0.04)
    rel_latency: float = 0.1
    link_latency: float = 0.075  # thesis 6.2: measured average Wi-Fi latency < 75 ms
    baro_rate: float = 10.0
    baro_sigma: float = 0.5
    heading_rate: float = 10.0
    heading_sigma: float = 0.05
    dropout: Optional[tuple] = None  # (start, end) s: no link data (boat state, baseline)
    init_pos_sigma: tuple = (2.0, 2.0, 3.0)
    init_vel_sigma: float = 0.5
    init_att_sigma: tuple = (0.03, 0.03, 0.1)

    def __post_init__(self):
        if not (self.duration >= 2.0 and 0.0 < self.dt <= 0.1):
            raise ValueError(f"SimConfig needs duration >= 2 s and 0 < dt <= 0.1 s, got {self.duration}, {self.dt}")


@dataclass
class Scenario:
    """Simulated run: feed step k as ekf.step(t[k], imu_drone[k], imu_boat[k], meas[k]) for
    k >= 1 (k = 0 is the initial time); truth[k] is the (2, 16) true nominal state at t[k]."""

    t: np.ndarray
    truth: np.ndarray
    imu_drone: list
    imu_boat: list
    meas: list
    init_drone: VehicleInit
    init_boat: VehicleInit
    noise: ProcessNoise
    link_up: np.ndarray = field(default=None)


def _smooth(t, t0, t1):
    """Quintic smoothstep s(t) from 0 to 1 on [t0, t1] and its first two derivatives."""
    T = t1 - t0
    u = np.clip((t - t0) / T, 0.0, 1.0)
    s = u ** 3 * (10 - 15 * u + 6 * u * u)
    ds = 30 * u * u * (1 - u) ** 2 / T
    dds = 60 * u * (1 - u) * (1 - 2 * u) / T ** 2
    return s, ds, dds


def _boat_kinematics(t, cfg):
    s, ds, dds = _smooth(t, 5.0, 35.0)
    speed, dspeed = cfg.boat_speed * s, cfg.boat_speed * ds
    w_turn = 2 * math.pi / 60.0
    chi = 0.3 + 0.2 * np.sin(w_turn * t)
    dchi = 0.2 * w_turn * np.cos(w_turn * t)
    wh = 2 * math.pi / cfg.heave_period
    acc = np.stack([dspeed * np.cos(chi) - speed * dchi * np.sin(chi),
                    dspeed * np.sin(chi) + speed * dchi * np.cos(chi),
                    -wh * wh * cfg.heave_amp * np.sin(wh * t)], axis=1)
    vel0 = np.array([0.0, 0.0, wh * cfg.heave_amp])
    roll = 0.05 * np.sin(2 * math.pi * t / 5.0)
    pitch = 0.03 * np.sin(2 * math.pi * t / 7.0 + 1.0)
    quats = np.array([euler_to_quat(r, p, y) for r, p, y in zip(roll, pitch, chi)])
    return acc, vel0, quats


def _drone_kinematics(t, cfg, boat_acc):
    margin = min(5.0, 0.1 * cfg.duration)
    s, ds, dds = _smooth(t, margin, cfg.duration - margin)
    o0, o1 = np.array(cfg.start_offset), np.array(cfg.end_offset)
    acc = np.empty_like(boat_acc)
    acc[:, 0:2] = boat_acc[:, 0:2] + dds[:, None] * (o1 - o0)[0:2]
    acc[:, 2] = dds * (o1 - o0)[2]
    vel0 = np.zeros(3)
    quats = np.empty((len(t), 4))
    for k in range(len(t)):
        # a quadcopter's thrust is along body up: tilt so that R e_z is parallel to a - g
        zb = acc[k] - GRAVITY_ENU
        zb /= np.linalg.norm(zb)
        yaw = 0.3 + 0.2 * math.sin(2 * math.pi * t[k] / 60.0) + 0.1 * math.sin(2 * math.pi * t[k] / 23.0)
        xc = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        yb = np.cross(zb, xc)
        yb /= np.linalg.norm(yb)
        xb = np.cross(yb, zb)
        quats[k] = rot_to_quat(np.column_stack([xb, yb, zb]))
    return acc, vel0, quats


def _integrate(acc, vel0, quats, dt, p0):
    """Discrete truth with the filter's own strapdown equations; returns states and the exact
    noise-free IMU (specific force, rate) per interval."""
    K = len(acc)
    X = np.zeros((K, 16))
    X[0, 0:3], X[0, 3:6], X[0, 6:10] = p0, vel0, quats[0]
    f = np.zeros((K, 3))
    w = np.zeros((K, 3))
    for k in range(K - 1):
        q = X[k, 6:10]
        # rate that takes the propagated attitude exactly onto the next analytic attitude
        q_inv = q * np.array([1.0, -1.0, -1.0, -1.0])
        w[k] = quat_log(quat_multiply(q_inv, quats[k + 1])) / dt
        f[k] = quat_to_rot(q).T @ (acc[k] - GRAVITY_ENU)
        X[k + 1, 0:3] = X[k, 0:3] + X[k, 3:6] * dt + 0.5 * dt * dt * acc[k]
        X[k + 1, 3:6] = X[k, 3:6] + acc[k] * dt
        qn = quat_multiply(q, quat_exp(w[k] * dt))
        X[k + 1, 6:10] = qn / np.linalg.norm(qn)
    return X, f, w


def _every(t, rate, offset=0.0):
    """Indices k (of steps t[k]) at which a sensor running at `rate` Hz takes a sample."""
    period = 1.0 / rate
    n = np.floor((t - offset) / period + 1e-9)
    return np.nonzero(np.diff(n, prepend=-1) > 0)[0]


def simulate(cfg: SimConfig = SimConfig(), seed: int = 0) -> Scenario:
    """Build a landing scenario; random draws (noise, biases, initial errors) from `seed`."""
    rng = np.random.default_rng(seed)
    dt = cfg.dt
    K = int(round(cfg.duration / dt)) + 1
    t = np.arange(K) * dt
    b_acc, b_v0, b_q = _boat_kinematics(t, cfg)
    d_acc, d_v0, d_q = _drone_kinematics(t, cfg, b_acc)
    Xb, fb, wb = _integrate(b_acc, b_v0, b_q, dt, np.zeros(3))
    Xd, fd, wd = _integrate(d_acc, d_v0, d_q, dt, np.array(cfg.start_offset))
    truth = np.stack([Xd, Xb], axis=1)  # (K, 2, 16)
    acc = np.stack([d_acc, b_acc], axis=1)

    # constant biases drawn from the filter prior, so the Monte-Carlo NEES is meaningful
    ba = rng.normal(0.0, cfg.accel_bias_sigma, (2, 3))
    bg = rng.normal(0.0, cfg.gyro_bias_sigma, (2, 3))
    if not cfg.boat_imu_shared:
        ba[1] = 0.0
        bg[1] = 0.0
    truth[:, :, 10:13] = ba
    truth[:, :, 13:16] = bg

    link_up = np.ones(K, dtype=bool)
    if cfg.dropout is not None:
        link_up = ~((t >= cfg.dropout[0]) & (t < cfg.dropout[1]))
    sa, sg = cfg.accel_nd / math.sqrt(dt), cfg.gyro_nd / math.sqrt(dt)
    imu = [[None] * K, [None] * K]
    for i, (f, w) in enumerate(((fd, wd), (fb, wb))):
        if i == 1 and not cfg.boat_imu_shared:
            continue
        fn = f + ba[i] + rng.normal(0.0, sa, f.shape)
        wn = w + bg[i] + rng.normal(0.0, sg, w.shape)
        for k in range(1, K):
            # sample k is held over (t[k-1], t[k]]: the interval that starts at k-1; the boat's
            # relayed IMU is lost with the link
            if i == 0 or link_up[k]:
                imu[i][k] = ImuSample(t[k], fn[k - 1], wn[k - 1])

    meas = [[] for _ in range(K)]

    def at(i, k, delta):
        """True state of vehicle i at t[k] + delta (0 <= delta < dt), on the discrete model."""
        x = truth[k, i]
        a = acc[k, i]
        return x[0:3] + x[3:6] * delta + 0.5 * a * delta * delta, x[3:6] + a * delta

    def deliver(k_meas, tm, latency, z):
        k_arr = int(math.ceil((tm + latency) / dt - 1e-9))
        if k_arr < K:
            meas[k_arr].append(z)

    pos_cov = np.diag(np.square(cfg.gnss_pos_sigma))
    vel_cov = np.eye(3) * cfg.gnss_vel_sigma ** 2
    off = cfg.gnss_time_offset
    for k in _every(t, cfg.gnss_rate):
        if k + 1 >= K or k == 0:
            continue
        tm = t[k] + off
        for i, name in ((0, "drone"), (1, "boat")):
            p, v = at(i, k, off)
            pz = p + rng.multivariate_normal(np.zeros(3), pos_cov)
            vz = v + rng.normal(0.0, cfg.gnss_vel_sigma, 3)
            if i == 0:
                deliver(k, tm, 0.0, GnssFix(tm, name, pz, pos_cov, vz, vel_cov))
            elif link_up[k]:
                cov = np.zeros((6, 6))
                cov[:3, :3], cov[3:, 3:] = pos_cov, vel_cov
                deliver(k, tm, cfg.link_latency, SharedState(tm, name, pz, vz, cov))
    rel_cov = np.diag(np.square(cfg.rel_sigma))
    for k in _every(t, cfg.rel_rate):
        if k == 0 or not link_up[k]:
            continue
        b = truth[k, 0, 0:3] - truth[k, 1, 0:3] + rng.multivariate_normal(np.zeros(3), rel_cov)
        deliver(k, t[k], cfg.rel_latency, RelativeBaseline(t[k], b, rel_cov))
    for k in _every(t, cfg.baro_rate):
        if k == 0:
            continue
        h = truth[k, 0, 2] + rng.normal(0.0, cfg.baro_sigma)
        deliver(k, t[k], 0.0, HeightFix(t[k], "drone", h, cfg.baro_sigma ** 2))
    for k in _every(t, cfg.heading_rate):
        if k == 0:
            continue
        for i, name in ((0, "drone"), (1, "boat")):
            if i == 1 and not link_up[k]:
                continue
            R = quat_to_rot(truth[k, i, 6:10])
            yaw = math.atan2(R[1, 0], R[0, 0]) + rng.normal(0.0, cfg.heading_sigma)
            deliver(k, t[k], 0.0 if i == 0 else cfg.link_latency,
                    HeadingFix(t[k], name, yaw, cfg.heading_sigma ** 2))

    inits = []
    for i in (0, 1):
        sd = np.concatenate([cfg.init_pos_sigma, [cfg.init_vel_sigma] * 3, cfg.init_att_sigma,
                             [cfg.accel_bias_sigma] * 3, [cfg.gyro_bias_sigma] * 3])
        if i == 1 and not cfg.boat_imu_shared:
            sd[9:15] = 1e-6  # no boat IMU: its bias states carry nothing
        e = rng.normal(0.0, sd)
        x = truth[0, i]
        q = quat_multiply(quat_exp(-e[6:9]), x[6:10])
        inits.append(VehicleInit(pos=x[0:3] - e[0:3], vel=x[3:6] - e[3:6], quat=q, cov=sd ** 2,
                                 accel_bias=x[10:13] - e[9:12], gyro_bias=x[13:16] - e[12:15]))
    noise = ProcessNoise(accel_nd=cfg.accel_nd, gyro_nd=cfg.gyro_nd, accel_bias_rw=1e-5,
                         gyro_bias_rw=1e-6)
    return Scenario(t=t, truth=truth, imu_drone=imu[0], imu_boat=imu[1], meas=meas,
                    init_drone=inits[0], init_boat=inits[1], noise=noise, link_up=link_up)
