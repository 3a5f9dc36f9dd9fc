"""What differs between the autopilots ``coopland fly`` talks to: mode names and numbers (from
pymavlink's own tables), the mode the landing is flown in, and the command mapping.

ArduCopter (HEARTBEAT.autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA): GUIDED, commanded by
SET_ATTITUDE_TARGET with climb-rate thrust; tested against ArduCopter 4.7-dev SITL.
PX4 (MAV_AUTOPILOT_PX4): OFFBOARD; written from PX4's documentation, not tested here.
"""
from __future__ import annotations

from dataclasses import dataclass

from tools.fly.link import mavlink, mavutil

ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
PX4 = mavlink.MAV_AUTOPILOT_PX4


@dataclass(frozen=True)
class AutopilotProfile:
    name: str
    guided_mode: str   # the mode the landing is flown in
    hold_mode: str     # where coopland leaves the vehicle when it gives up: a hold that needs no pilot input
    land_mode: str

    def mode_name(self, custom_mode: int | None, base_mode: int = 0) -> str:
        if custom_mode is None:
            return "unknown"
        if self.name == "px4":
            return mavutil.interpret_px4_mode(base_mode, custom_mode)
        return mavutil.mode_mapping_acm.get(int(custom_mode), f"mode {custom_mode}")

    def is_guided(self, custom_mode: int | None, base_mode: int = 0) -> bool:
        return self.mode_name(custom_mode, base_mode) == self.guided_mode

    def set_mode_params(self, name: str) -> tuple:
        """MAV_CMD_DO_SET_MODE params (p1, p2, p3) for a mode name; ValueError naming the known ones."""
        if self.name == "px4":
            if name not in mavutil.px4_map:
                raise ValueError(f"unknown PX4 mode {name!r}; known: {', '.join(sorted(mavutil.px4_map))}")
            return mavutil.px4_map[name]
        by_name = {v: k for k, v in mavutil.mode_mapping_acm.items()}
        if name not in by_name:
            raise ValueError(f"unknown ArduCopter mode {name!r}; known: {', '.join(sorted(by_name))}")
        return (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, by_name[name], 0)


# BRAKE, not LOITER: LOITER follows the throttle stick, and with none (SITL without RC input, a
# pilot not holding the sticks) it descended and hit the ground at 2.4 m/s, 5.8 m off the ship
ARDUCOPTER_PROFILE = AutopilotProfile("arducopter", "GUIDED", "BRAKE", "LAND")
PX4_PROFILE = AutopilotProfile("px4", "OFFBOARD", "LOITER", "LAND")


def profile_for(autopilot: int | None) -> AutopilotProfile:
    """The profile of a HEARTBEAT.autopilot value; ValueError for an autopilot we cannot fly."""
    if autopilot == ARDUPILOT:
        return ARDUCOPTER_PROFILE
    if autopilot == PX4:
        return PX4_PROFILE
    raise ValueError(f"vehicle autopilot {autopilot} is neither ArduPilot ({ARDUPILOT}) nor PX4 ({PX4}): "
                     "coopland fly cannot command it")
