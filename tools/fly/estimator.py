"""Telemetry into the cooperative EKF (estimation.CooperativeEKF), at the estimator rate.

The drone side: its IMU (HIGHRES_IMU, body FRD -> FLU; the samples of one estimator step
averaged into one), the autopilot's navigation solution (GLOBAL_POSITION_INT, position and
velocity) as the drone's position fix, and its heading (ATTITUDE) as a heading fix. The
autopilot's solution is itself filtered, so its errors are correlated in time: it is fused at
``fix_hz`` with ``pos_sigma_m`` / ``vel_sigma_mps`` rather than at its full rate as white noise.
The platform's measurements come ready made from its source (tools.fly.platform).

Heights are above the deck: the drone's reported altitude minus ``landed_height_m`` (what it
reports when standing on the deck) and the platform's reported altitude (its deck level).
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from estimation import (CooperativeEKF, EkfConfig, GnssFix, HeadingFix, ImuSample, RelativeBaseline, SharedState,
                        VehicleInit)
from estimation.quaternion import euler_to_quat
from tools.fly.frames import LocalFrame, euler_frd_to_flu, frd_to_flu, ned_to_enu, yaw_ned_to_enu


@dataclass(frozen=True)
class EstimatorConfig:
    """Sigmas of the drone's own aiding: position (m) and velocity (m/s) of the autopilot's
    solution, heading (rad); fix_hz: rate they are fused at; landed_height_m: the drone's
    reported altitude minus the deck's when it stands on the deck; nav_latency_s: how much the
    autopilot's reported position lags its own time stamp (s; ArduCopter 4.7 SITL: 0.03 —
    riding its ship at 3 m/s, GLOBAL_POSITION_INT sat 9.5 cm behind the ship's report of the same
    instant while the simulator's truth sat on it)."""

    pos_sigma_m: float = 0.1
    vel_sigma_mps: float = 0.1
    heading_sigma_rad: float = 0.03
    fix_hz: float = 10.0
    landed_height_m: float = 0.0
    nav_latency_s: float = 0.0

    def __post_init__(self):
        for n in ("pos_sigma_m", "vel_sigma_mps", "heading_sigma_rad", "fix_hz"):
            v = getattr(self, n)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"EstimatorConfig.{n} must be finite and > 0, got {v!r}")
        if not (math.isfinite(self.nav_latency_s) and 0.0 <= self.nav_latency_s <= 1.0):
            raise ValueError(f"navigation latency {self.nav_latency_s!r} s outside [0, 1] s")
        if not (math.isfinite(self.landed_height_m) and abs(self.landed_height_m) < 5.0):
            raise ValueError(f"landed height {self.landed_height_m!r} m is not plausible (|h| < 5 m)")


class FlightEstimator:
    """The EKF and what feeds it. ``start`` once the first drone position/attitude and the
    first platform state are known; then ``step(t, vehicle_samples, platform_measurements)``
    at the estimator rate."""

    def __init__(self, frame: LocalFrame, cfg: EstimatorConfig = EstimatorConfig()):
        self.frame, self.cfg = frame, cfg
        self.ekf: CooperativeEKF | None = None
        self.gyro = np.zeros(3)            # newest body rates (FLU rad/s) for the controller state
        self.last_vehicle_t = -math.inf    # newest drone sample time fused (runtime s)
        self.last_platform_t = -math.inf
        self._last_fix_t = -math.inf
        self._last_hdg_t = -math.inf
        self.counts: Counter = Counter()
        p, v = cfg.pos_sigma_m ** 2, cfg.vel_sigma_mps ** 2
        self._pos_cov, self._vel_cov = np.diag([p, p, p]), np.diag([v, v, v])

    def drone_enu(self, pos) -> tuple[np.ndarray, np.ndarray]:
        """(position, velocity) ENU of a telemetry.GlobalPosition of the drone, height above the deck."""
        e = self.frame.enu(pos.lat, pos.lon, pos.alt)
        e[2] -= self.cfg.landed_height_m
        return e, ned_to_enu([pos.vn, pos.ve, pos.vd])

    def start(self, t: float, pos, att, platform: SharedState, platform_yaw: float | None = None) -> None:
        """pos/att: telemetry.GlobalPosition / Attitude of the drone; platform: its first state."""
        p, v = self.drone_enu(pos)
        phi, theta, psi = euler_frd_to_flu(att.roll, att.pitch, att.yaw)
        c = self.cfg
        # both start from their own measurement, with its sigma (the filter is usable at once)
        cov = np.array([c.pos_sigma_m] * 3 + [c.vel_sigma_mps] * 3 + [0.03] * 3 + [0.05] * 3 + [0.01] * 3) ** 2
        drone = VehicleInit(p, v, euler_to_quat(phi, theta, psi), cov)
        vb = platform.vel
        yaw_b = platform_yaw if platform_yaw is not None else (
            math.atan2(vb[1], vb[0]) if math.hypot(vb[0], vb[1]) > 0.5 else 0.0)
        sd = np.sqrt(np.diag(platform.cov))
        boat = VehicleInit(platform.pos, platform.vel, euler_to_quat(0.0, 0.0, yaw_b),
                           np.concatenate([sd, [0.1] * 3, [0.05] * 3, [0.01] * 3]) ** 2)
        self.ekf = CooperativeEKF(t - 0.02, drone, boat, EkfConfig(own="drone"))

    @staticmethod
    def warm_up() -> None:
        """Run the filter's compiled kernels once on made-up data (a first run in a new
        environment compiles them: seconds that must not fall inside the landing loop)."""
        from estimation.warmup import compile_kernels

        compile_kernels()

    def _drone_measurements(self, samples) -> tuple[list, ImuSample | None]:
        meas, imus = [], []
        for kind, s in samples:
            if kind == "imu":
                imus.append(s)
            elif kind == "position":
                self.last_vehicle_t = max(self.last_vehicle_t, s.t)
                if s.t - self._last_fix_t >= 1.0 / self.cfg.fix_hz - 1e-3:
                    p, v = self.drone_enu(s)
                    meas.append(GnssFix.trusted(s.t - self.cfg.nav_latency_s, "drone", p, self._pos_cov, v,
                                                self._vel_cov))
                    self._last_fix_t = s.t
            elif kind == "attitude":
                if s.t - self._last_hdg_t >= 1.0 / self.cfg.fix_hz - 1e-3:
                    meas.append(HeadingFix(s.t, "drone", yaw_ned_to_enu(s.yaw), self.cfg.heading_sigma_rad ** 2))
                    self._last_hdg_t = s.t
        imu = None
        if imus:
            acc = frd_to_flu(np.mean([s.acc for s in imus], axis=0))
            gyro = frd_to_flu(np.mean([s.gyro for s in imus], axis=0))
            tm = float(np.mean([s.t for s in imus]))
            imu = ImuSample.trusted(tm, acc, gyro)
            self.gyro = frd_to_flu(imus[-1].gyro)
            self.last_vehicle_t = max(self.last_vehicle_t, imus[-1].t)
            self.counts["imu_samples"] += len(imus)
        return meas, imu

    def step(self, t: float, vehicle_samples, platform_measurements) -> None:
        meas, imu = self._drone_measurements(vehicle_samples)
        for z in platform_measurements:
            meas.append(z)
            if isinstance(z, (SharedState, RelativeBaseline)):
                self.last_platform_t = max(self.last_platform_t, z.t)
        if imu is not None and not (self.ekf.t - 0.01 <= imu.t <= t + 0.01):
            # averaged over samples that straddle steps: stamp it inside this step's interval
            imu = ImuSample.trusted(min(max(imu.t, self.ekf.t), t), imu.accel, imu.gyro)
        if imu is None:
            self.counts["steps_without_imu"] += 1
        self.ekf.step(t, imu_drone=imu, measurements=meas)
        self.counts["steps"] += 1
