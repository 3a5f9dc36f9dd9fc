"""The vehicle side of the landing supervisor: the DJI Matrice 100 command set of thesis
Table 6.2 (roll, pitch, yaw rate, vertical speed) with its limits, the boat command, and the
interface the commands leave through (the simulator implements it, a MAVLink / DJI SDK
backend can later). Angles rad, rates rad/s, speeds m/s, ENU."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol


@dataclass(frozen=True)
class M100Limits:
    """DJI Matrice 100 SDK command limits (thesis Table 6.2): rad, rad/s, m/s, m."""

    attitude_max: float = math.radians(35.0)
    yaw_rate_max: float = 5.0 / 6.0 * math.pi
    vz_min: float = -5.0
    vz_max: float = 5.0
    altitude_min: float = 0.0
    altitude_max: float = 120.0
    horizontal_speed_max: float = 30.0


@dataclass(frozen=True)
class DroneCommand:
    """One M100 command: roll phi, pitch theta (rad, FLU ZYX), yaw rate (rad/s), vertical speed (m/s, up)."""

    phi: float
    theta: float
    psidot: float
    vz: float
    motors_off: bool = False


@dataclass(frozen=True)
class BoatCommand:
    """Boat speed (m/s) and absolute course (rad, from east CCW)."""

    v: float
    chi: float


def clamp_m100(cmd: DroneCommand, lim: M100Limits = M100Limits()) -> tuple[DroneCommand, bool]:
    """The command clipped to Table 6.2; second value True when anything was clipped."""
    if not all(math.isfinite(v) for v in (cmd.phi, cmd.theta, cmd.psidot, cmd.vz)):
        raise ValueError(f"non-finite drone command {cmd}")
    a, r = lim.attitude_max, lim.yaw_rate_max
    out = DroneCommand(min(max(float(cmd.phi), -a), a), min(max(float(cmd.theta), -a), a),
                       min(max(float(cmd.psidot), -r), r), min(max(float(cmd.vz), lim.vz_min), lim.vz_max),
                       cmd.motors_off)
    return out, out != cmd


class VehicleInterface(Protocol):
    """Where the supervisor's commands go (simulator now, MAVLink/DJI SDK later)."""

    def send_drone(self, t: float, cmd: DroneCommand) -> None: ...

    def send_boat(self, t: float, cmd: BoatCommand) -> None: ...
