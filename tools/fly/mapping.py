"""The M100 command set (control.quadboat.vehicle.DroneCommand: roll phi, pitch theta in the
project's FLU convention, yaw rate, vertical speed up) as MAVLink SET_ATTITUDE_TARGET fields.

ArduCopter (GUIDED; ArduCopter/mode_guided.cpp, GCS_MAVLink_Copter.cpp), tested on SITL:
* accepted only in a guided mode; otherwise silently ignored;
* attitude as a unit quaternion (w, x, y, z) of ZYX angles of the FRD body in NED: roll = phi,
  pitch = -theta (FLU theta > 0 is nose down), yaw = an absolute heading. The M100 set has a
  yaw *rate*, so the heading target is integrated from it (``YawIntegrator``) and also sent as
  the body yaw-rate feed-forward; ArduCopter takes body rates all or none (a partial mask
  makes GUIDED stop and hold), so all three are given (roll and pitch rates 0);
* thrust (GUID_OPTIONS bit 3 clear, the default) is a climb-rate demand: 0.5 holds the
  altitude, 1 climbs at WPNAV_SPEED_UP, 0 descends at WPNAV_SPEED_DN (both cm/s parameters,
  read from the autopilot), linear in between, reached at WPNAV_ACCEL_Z. A command outside
  [-WPNAV_SPEED_DN, WPNAV_SPEED_UP] is clipped there and counted.

PX4 (OFFBOARD) — written from PX4's documentation and mavlink_receiver.cpp, NOT tested here
(no PX4 SITL on this machine): the same quaternion; PX4 takes a body yaw-rate with the
attitude ignored or the attitude alone, so the yaw is sent as the integrated heading; the
thrust field is a normalised collective thrust, not a climb rate, so a vertical-speed demand needs a hover-thrust estimate and a P loop around the measured climb
rate (``Px4Mapping.thrust_gain``). OFFBOARD also needs setpoints streamed at >= 2 Hz before the
mode is entered, which the runtime does (10 Hz).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from control.quadboat.vehicle import DroneCommand
from estimation.quaternion import euler_to_quat
from tools.fly.frames import wrap_pi

# SET_ATTITUDE_TARGET type_mask bits
RATES_IGNORE = 1 | 2 | 4
THRUST_IGNORE = 64
ATTITUDE_IGNORE = 128


@dataclass(frozen=True)
class AttitudeSetpoint:
    """SET_ATTITUDE_TARGET fields: type_mask, q (w, x, y, z; FRD body in NED), body rates
    (rad/s FRD), thrust (0..1); clipped: the vertical speed was beyond the autopilot's limit."""

    type_mask: int
    q: tuple
    roll_rate: float
    pitch_rate: float
    yaw_rate: float
    thrust: float
    clipped: bool = False


class YawIntegrator:
    """The heading target (rad, NED from north clockwise) integrated from yaw-rate commands,
    kept within ``lead_max`` of the measured heading so that it cannot wind up while the
    autopilot is slower than the command."""

    def __init__(self, lead_max: float = 0.5):
        self.lead_max = lead_max
        self.target: float | None = None

    def reset(self, yaw_ned: float) -> None:
        self.target = float(yaw_ned)

    def step(self, yaw_rate_ned: float, dt: float, yaw_meas_ned: float) -> float:
        if self.target is None:
            self.target = float(yaw_meas_ned)
        t = self.target + yaw_rate_ned * dt
        err = wrap_pi(t - yaw_meas_ned)
        if abs(err) > self.lead_max:
            t = yaw_meas_ned + math.copysign(self.lead_max, err)
        self.target = wrap_pi(t)
        return self.target


@dataclass(frozen=True)
class ArduCopterMapping:
    """Climb-rate thrust scale of ArduCopter GUIDED: speed_up / speed_dn (m/s) =
    WPNAV_SPEED_UP / WPNAV_SPEED_DN of the autopilot."""

    speed_up: float = 2.5
    speed_dn: float = 1.5
    name: str = "arducopter"

    def __post_init__(self):
        for n in ("speed_up", "speed_dn"):
            v = getattr(self, n)
            if not (math.isfinite(v) and 0.05 <= v <= 20.0):
                raise ValueError(f"ArduCopterMapping.{n} = {v!r} m/s is not a plausible WPNAV speed")

    def thrust(self, vz: float) -> tuple[float, bool]:
        """Climb-rate demand vz (m/s, up) -> thrust field, and whether vz was clipped."""
        if vz >= 0.0:
            return min(0.5 + 0.5 * vz / self.speed_up, 1.0), vz > self.speed_up + 1e-9
        return max(0.5 + 0.5 * vz / self.speed_dn, 0.0), vz < -self.speed_dn - 1e-9

    def setpoint(self, cmd: DroneCommand, yaw_target_ned: float, vz: float | None = None) -> AttitudeSetpoint:
        """cmd in the project's convention; yaw_target_ned: the integrated heading (rad).
        vz overrides cmd.vz (m/s up), e.g. for the touchdown descent."""
        thrust, clipped = self.thrust(cmd.vz if vz is None else vz)
        q = tuple(float(x) for x in euler_to_quat(cmd.phi, -cmd.theta, yaw_target_ned))
        return AttitudeSetpoint(0, q, 0.0, 0.0, -cmd.psidot, thrust, clipped)


@dataclass(frozen=True)
class Px4Mapping:
    """PX4 OFFBOARD attitude setpoint (untested here; see the module docstring). hover_thrust:
    MPC_THR_HOVER of the vehicle (0..1); thrust_gain: collective thrust per m/s of climb-rate
    error; vz_meas (m/s up) must be given to ``setpoint``."""

    hover_thrust: float = 0.5
    thrust_gain: float = 0.08
    name: str = "px4"

    def thrust(self, vz: float, vz_meas: float) -> tuple[float, bool]:
        raw = self.hover_thrust + self.thrust_gain * (vz - vz_meas)
        t = min(max(raw, 0.05), 0.95)
        return t, t != raw

    def setpoint(self, cmd: DroneCommand, yaw_target_ned: float, vz: float | None = None,
                 vz_meas: float = 0.0) -> AttitudeSetpoint:
        thrust, clipped = self.thrust(cmd.vz if vz is None else vz, vz_meas)
        q = tuple(float(x) for x in euler_to_quat(cmd.phi, -cmd.theta, yaw_target_ned))
        return AttitudeSetpoint(RATES_IGNORE, q, 0.0, 0.0, 0.0, thrust, clipped)
