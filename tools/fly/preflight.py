"""Getting the vehicle to where ``coopland fly`` can start: the message streams it needs,
readiness checks, mode changes, arming and take-off — each refused with the reason when the
autopilot is not ready or says no (``FlyRefused``), never retried blindly.

Readiness (what ArduCopter itself needs to arm in GUIDED, measured on SITL): a 3-D GPS fix
(GPS_RAW_INT.fix_type >= 3), the pre-arm check healthy (SYS_STATUS sensor bit
MAV_SYS_STATUS_PREARM_CHECK) and the EKF's position solution good (EKF_STATUS_REPORT flags
attitude, horizontal/vertical velocity, relative/absolute horizontal and absolute vertical
position and predicted absolute position set; constant-position mode, uninitialised and GPS
glitch clear). The pre-arm bit alone turns healthy ~18 s before the EKF uses GPS.
"""
from __future__ import annotations

import time

from tools.fly.autopilot import AutopilotProfile
from tools.fly.link import MavLink, mavlink
from tools.fly.telemetry import Telemetry

EKF_READY = 1 | 2 | 4 | 8 | 16 | 32 | 512
EKF_BAD = 128 | 1024 | 32768
PREARM_BIT = 0x10000000
FORCE_DISARM = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2: disarm in the air (motors stop at once)

# (message id, Hz): what the runtime reads. Attitude and IMU at the estimator's 50 Hz, positions at
# the controller's 10 Hz.
STREAMS = (
    (mavlink.MAVLINK_MSG_ID_HEARTBEAT, 10.0),  # a mode change (hand-back) seen within 0.1 s, not 1 s
    (mavlink.MAVLINK_MSG_ID_ATTITUDE, 50.0),
    (mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, 50.0),
    (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10.0),
    (mavlink.MAVLINK_MSG_ID_GPS_RAW_INT, 5.0),
    (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5.0),
    (mavlink.MAVLINK_MSG_ID_SYS_STATUS, 2.0),
    (mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 2.0),
)


class FlyRefused(RuntimeError):
    """The vehicle is not in a state coopland may fly it from, or the autopilot refused."""


def result_name(r) -> str:
    e = mavlink.enums["MAV_RESULT"].get(r)
    return e.name if e is not None else str(r)


def find_vehicle(link: MavLink, platform_sysid: int | None, timeout_s: float = 10.0) -> tuple[int, int]:
    """(sysid, autopilot) of the first system sending an autopilot HEARTBEAT (component 1, an
    autopilot type other than MAV_AUTOPILOT_INVALID), the platform excluded."""
    found = {}

    def hb(m, t):
        if (m.get_type() == "HEARTBEAT" and m.autopilot != mavlink.MAV_AUTOPILOT_INVALID
                and m.get_srcComponent() == 1 and m.get_srcSystem() != platform_sysid
                and m.type != mavlink.MAV_TYPE_GCS):
            found.setdefault("v", (m.get_srcSystem(), m.autopilot))

    link.handlers.append(hb)
    try:
        link.wait(lambda: "v" in found, timeout_s, "autopilot HEARTBEAT")
    finally:
        link.handlers.remove(hb)
    return found["v"]


def request_streams(link: MavLink, sysid: int, streams=STREAMS, extra=()) -> list[str]:
    """Ask for every message of ``streams`` (+ extra); the ones the autopilot refuses, by name."""
    refused = []
    for mid, hz in tuple(streams) + tuple(extra):
        try:
            r = link.set_message_interval(sysid, mid, hz)
        except TimeoutError:
            r = None
        if r != mavlink.MAV_RESULT_ACCEPTED:
            refused.append(f"{mavlink.mavlink_map[mid].msgname if mid in mavlink.mavlink_map else mid}: "
                           f"{'no answer' if r is None else result_name(r)}")
    return refused


def readiness(tel: Telemetry) -> list[str]:
    """Why the vehicle may not be armed for a landing flight ([] when it may)."""
    why = []
    gps = tel.latest.get(("vehicle", "gps"))
    if gps is None:
        why.append("no GPS_RAW_INT received")
    elif gps.fix_type < 3:
        why.append(f"GPS has no 3-D fix ({gps.quality}, {gps.sats} satellites)")
    s = tel.st("vehicle")
    if s.sensors_health is None:
        why.append("no SYS_STATUS received")
    elif not s.sensors_health & PREARM_BIT:
        why.append("autopilot pre-arm checks failing")
    if s.ekf_flags is None:
        why.append("no EKF_STATUS_REPORT received")
    elif (s.ekf_flags & EKF_READY) != EKF_READY or s.ekf_flags & EKF_BAD:
        why.append(f"autopilot EKF has no good position solution yet (flags 0x{s.ekf_flags:x})")
    return why


def wait_ready(link: MavLink, tel: Telemetry, timeout_s: float) -> None:
    t_end = time.monotonic() + timeout_s
    while True:
        why = readiness(tel)
        if not why:
            return
        if time.monotonic() > t_end:
            raise FlyRefused("vehicle not ready after %g s: %s" % (timeout_s, "; ".join(why)))
        link.poll(0.05)


def recent_texts(tel: Telemetry, n: int = 3) -> str:
    t = [x[3] for x in list(tel.texts)[-n:] if x[1] == "vehicle"]
    return (" (autopilot says: " + " | ".join(t) + ")") if t else ""


def set_mode(link: MavLink, tel: Telemetry, sysid: int, prof: AutopilotProfile, name: str,
             timeout_s: float = 5.0) -> None:
    p = prof.set_mode_params(name)
    try:
        r = link.command_long(sysid, mavlink.MAV_CMD_DO_SET_MODE, p, timeout_s=timeout_s)
    except TimeoutError as exc:
        raise FlyRefused(f"mode {name}: {exc}") from None
    if r != mavlink.MAV_RESULT_ACCEPTED:
        raise FlyRefused(f"autopilot refused mode {name}: {result_name(r)}{recent_texts(tel)}")
    s = tel.st("vehicle")
    try:
        link.wait(lambda: prof.mode_name(s.custom_mode, s.base_mode) == name, timeout_s, f"HEARTBEAT in {name}")
    except TimeoutError as exc:
        raise FlyRefused(str(exc)) from None


def arm(link: MavLink, tel: Telemetry, sysid: int, timeout_s: float = 10.0) -> None:
    why = readiness(tel)
    if why:
        raise FlyRefused("not arming: " + "; ".join(why))
    r = link.command_long(sysid, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0), timeout_s=timeout_s)
    if r != mavlink.MAV_RESULT_ACCEPTED:
        raise FlyRefused(f"autopilot refused to arm: {result_name(r)}{recent_texts(tel)}")
    s = tel.st("vehicle")
    try:
        link.wait(lambda: s.armed, timeout_s, "armed HEARTBEAT")
    except TimeoutError as exc:
        raise FlyRefused(str(exc)) from None


def disarm(link: MavLink, sysid: int, force: bool = False, timeout_s: float = 3.0):
    """MAV_CMD_COMPONENT_ARM_DISARM(0); force stops the motors even in the air. The MAV_RESULT
    (None when no ACK came)."""
    try:
        return link.command_long(sysid, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0, FORCE_DISARM if force else 0),
                                 timeout_s=timeout_s)
    except TimeoutError:
        return None


def takeoff(link: MavLink, tel: Telemetry, sysid: int, prof: AutopilotProfile, alt_m: float,
            timeout_s: float = 60.0, ground_alt_m: float | None = None) -> None:
    """GUIDED, arm, MAV_CMD_NAV_TAKEOFF to alt_m above home; returns when within 0.5 m of it
    (GLOBAL_POSITION_INT altitude above ground_alt_m, default the altitude at the call)."""
    if not 1.0 <= alt_m <= 120.0:
        raise FlyRefused(f"take-off altitude {alt_m} m outside [1, 120] m")
    s = tel.st("vehicle")
    pos = tel.latest.get(("vehicle", "position"))
    if pos is None:
        raise FlyRefused("no GLOBAL_POSITION_INT from the vehicle: cannot take off")
    if s.armed and s.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR:
        raise FlyRefused("vehicle is already flying")
    g0 = pos.alt if ground_alt_m is None else ground_alt_m
    set_mode(link, tel, sysid, prof, prof.guided_mode)
    if not s.armed:
        arm(link, tel, sysid)
    r = link.command_long(sysid, mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, float("nan"), 0, 0, alt_m))
    if r != mavlink.MAV_RESULT_ACCEPTED:
        raise FlyRefused(f"autopilot refused the take-off: {result_name(r)}{recent_texts(tel)}")
    try:
        link.wait(lambda: tel.latest[("vehicle", "position")].alt - g0 > alt_m - 0.5, timeout_s,
                  f"take-off to {alt_m} m")
    except TimeoutError as exc:
        raise FlyRefused(str(exc)) from None
