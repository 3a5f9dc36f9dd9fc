"""Opening a vehicle: the link, the runtime clock fed with the vehicle's time stamps, the
telemetry parser, the vehicle's system id and autopilot, and the message streams."""
from __future__ import annotations

import math
from dataclasses import dataclass

from tools.fly.autopilot import AutopilotProfile, profile_for
from tools.fly.link import MavLink, mavlink
from tools.fly.preflight import FlyRefused, find_vehicle, request_streams
from tools.fly.telemetry import Telemetry


@dataclass
class Session:
    link: MavLink
    tel: Telemetry
    clock: object
    sysid: int
    profile: AutopilotProfile
    refused_streams: list


def open_session(url: str, clock, platform_sysid: int | None = None, vehicle_sysid: int | None = None,
                 truth: bool = False, timeout_s: float = 15.0) -> Session:
    """Connect, find the vehicle (its first autopilot HEARTBEAT, unless vehicle_sysid is given),
    ask for the streams the runtime reads (plus SIM_STATE with ``truth``, SITL only)."""
    link = MavLink(url)
    link.open()
    if vehicle_sysid is None:
        vehicle_sysid, autopilot = find_vehicle(link, platform_sysid, timeout_s)
    else:
        autopilot = None
    tel = Telemetry(vehicle=vehicle_sysid, platform=platform_sysid, vehicle_clock=clock.name == "autopilot")

    def handle(m, mono):
        if m.get_srcSystem() == vehicle_sysid and hasattr(m, "time_boot_ms") and m.get_type() == "ATTITUDE":
            clock.observe(m.time_boot_ms * 1e-3, mono)
        tel.handle(m, clock.now() if clock.ready() else math.nan)

    link.handlers.append(handle)
    if autopilot is None:
        link.wait(lambda: tel.st("vehicle").autopilot is not None, timeout_s, f"HEARTBEAT of system {vehicle_sysid}")
        autopilot = tel.st("vehicle").autopilot
    try:
        profile = profile_for(autopilot)
    except ValueError as exc:
        link.close()
        raise FlyRefused(str(exc)) from None
    extra = ((mavlink.MAVLINK_MSG_ID_SIM_STATE, 10.0),) if truth else ()
    refused = request_streams(link, vehicle_sysid, extra=extra)
    return Session(link, tel, clock, vehicle_sysid, profile, refused)
