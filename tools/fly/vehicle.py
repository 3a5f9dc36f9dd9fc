"""The supervisor's ``VehicleInterface`` over MAVLink (control.quadboat.vehicle): drone
commands to the autopilot as attitude setpoints, boat commands to the platform when it can be
commanded, and the hand-back to the pilot.

Hand-back: the landing is flown only while the autopilot is in its guided mode (ArduCopter
GUIDED, PX4 OFFBOARD). Once a HEARTBEAT shows any other mode — a pilot or a ground station took
over — ``released`` is set with the reason and nothing more is ever sent: no setpoint, no mode
change, nothing that could fight the pilot.

Touchdown: the supervisor's motor cut-off (height above the deck <= h_cut) is not a free fall
here. The autopilot expects to land under power: the last attitude is held and the
touchdown rate demanded, so the land detector sees the contact, and the runtime then disarms
(tools.fly.runtime).
"""
from __future__ import annotations

import math
from collections import Counter

from control.quadboat.vehicle import BoatCommand, DroneCommand
from tools.fly.autopilot import AutopilotProfile
from tools.fly.link import MavLink
from tools.fly.mapping import ArduCopterMapping, AttitudeSetpoint, Px4Mapping, YawIntegrator
from tools.fly.telemetry import Telemetry


class MavlinkVehicle:
    """send_drone / send_boat of the supervisor; ``dt`` the controller period (runtime s)."""

    def __init__(self, link: MavLink, tel: Telemetry, sysid: int, profile: AutopilotProfile,
                 mapping: ArduCopterMapping | Px4Mapping, platform=None, dt: float = 0.1,
                 touchdown_rate: float = -0.3):
        self.link, self.tel, self.sysid, self.profile, self.mapping = link, tel, int(sysid), profile, mapping
        self.platform = platform
        self.dt = float(dt)
        self.touchdown_rate = float(touchdown_rate)
        self.yaw = YawIntegrator()
        self.released: str | None = None   # why control was handed back (None while flying)
        self.engaged = False
        self.counts: Counter = Counter()
        self.last_setpoint: AttitudeSetpoint | None = None
        self.last_cmd: DroneCommand | None = None
        self._flight_cmd: DroneCommand | None = None  # the last command before the motor cut
        self.t_cut: float | None = None
        self.hold_descent: str | None = None  # set by the runtime while the data is stale: no descent

    # ------------------------------------------------------------------ mode watch
    def mode_name(self) -> str:
        s = self.tel.st("vehicle")
        return self.profile.mode_name(s.custom_mode, s.base_mode)

    def engage(self) -> None:
        """Start commanding (the caller checked the mode); the heading target starts at the
        measured heading."""
        att = self.tel.latest.get(("vehicle", "attitude"))
        if att is not None:
            self.yaw.reset(att.yaw)
        self.engaged = True

    def check_mode(self) -> str | None:
        """The hand-back reason once the autopilot left its guided mode (or disarmed), else None."""
        if self.released or not self.engaged:
            return self.released
        s = self.tel.st("vehicle")
        name = self.profile.mode_name(s.custom_mode, s.base_mode)
        if name != self.profile.guided_mode:
            self.release(f"autopilot mode changed to {name} (pilot or ground station took over)")
        elif not s.armed:
            self.release("vehicle disarmed")
        return self.released

    def release(self, why: str) -> None:
        """Stop commanding for good."""
        if not self.released:
            self.released = why
            self.engaged = False

    # ------------------------------------------------------------------ VehicleInterface
    def send_drone(self, t: float, cmd: DroneCommand) -> None:
        if not all(math.isfinite(x) for x in (cmd.phi, cmd.theta, cmd.psidot, cmd.vz)):
            # refused before anything is touched (control.inputs' rule): a NaN yaw rate would
            # otherwise stay in the heading target for good; the autopilot's GUID_TIMEOUT levels it
            self.counts["drone_command_not_finite"] += 1
            return
        self.last_cmd = cmd
        if self.check_mode() is not None or not self.engaged:
            self.counts["drone_not_sent_released"] += 1
            return
        att = self.tel.latest.get(("vehicle", "attitude"))
        yaw_meas = att.yaw if att is not None else (self.yaw.target or 0.0)
        vz = None
        if cmd.motors_off:
            if self.t_cut is None:
                self.t_cut = t
            base = self._flight_cmd or DroneCommand(0.0, 0.0, 0.0, 0.0)
            cmd, vz = DroneCommand(base.phi, base.theta, 0.0, self.touchdown_rate), self.touchdown_rate
        else:
            self._flight_cmd = cmd
            if self.hold_descent and cmd.vz < 0.0:
                # never a descent on stale data (the supervisor's hold would take the drone down
                # to its safe altitude on an estimate that is no longer fed)
                cmd = DroneCommand(cmd.phi, cmd.theta, cmd.psidot, 0.0)
                self.counts["descents_held_stale_data"] += 1
        yaw_t = self.yaw.step(-cmd.psidot, self.dt, yaw_meas)
        if isinstance(self.mapping, Px4Mapping):
            pos = self.tel.latest.get(("vehicle", "position"))
            sp = self.mapping.setpoint(cmd, yaw_t, vz, vz_meas=0.0 if pos is None else -pos.vd)
        else:
            sp = self.mapping.setpoint(cmd, yaw_t, vz)
        if not all(math.isfinite(x) for x in (*sp.q, sp.roll_rate, sp.pitch_rate, sp.yaw_rate, sp.thrust)):
            self.counts["setpoint_not_finite"] += 1  # never sent; the autopilot's timeout takes over
            return
        self.counts["vz_clipped_by_autopilot_limit"] += int(sp.clipped)
        if self.link.send("set_attitude_target", 0, self.sysid, 1, sp.type_mask, list(sp.q), sp.roll_rate,
                          sp.pitch_rate, sp.yaw_rate, sp.thrust):
            self.counts["setpoints_sent"] += 1
            self.last_setpoint = sp
        else:
            self.counts["setpoints_lost_link_down"] += 1

    def send_boat(self, t: float, cmd: BoatCommand) -> None:
        if self.released:
            return
        if self.platform is not None and self.platform.commandable:
            self.counts["boat_commands_sent" if self.platform.send(t, cmd) else "boat_commands_failed"] += 1
        else:
            self.counts["boat_commands_not_commandable"] += 1
