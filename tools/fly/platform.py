"""Where the landing platform's state comes from: the ``PlatformSource`` interface and its
MAVLink implementation (``--platform mavlink:SYSID``).

A source turns whatever it reads into cooperative-EKF measurements (estimation.SharedState,
RelativeBaseline, HeadingFix) stamped on the runtime clock, in the runtime's local ENU frame.
That is the whole contract, so other sources plug in without touching the runtime:
``--platform live:SPEC`` reads ``coopland live``'s moving-baseline solutions (the platform's
receiver as base, the drone's as rover: each fixed baseline a RelativeBaseline;
tools.fly.live_platform).

A platform is either *predicted* (it sails on its own: the SITL ship) or *commandable*
(``mavlink:SYSID,commandable``: the boat follows speed/course commands, the thesis'
cooperative scheme): then the supervisor's boat commands go out as SET_POSITION_TARGET_LOCAL_NED
velocity targets (ArduRover GUIDED; the speed/course pair as a NED velocity).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from control.quadboat.vehicle import BoatCommand
from estimation import HeadingFix, SharedState
from tools.fly.frames import LocalFrame, ned_to_enu, yaw_ned_to_enu
from tools.fly.link import MavLink, mavlink
from tools.fly.telemetry import Telemetry


class PlatformSource(Protocol):
    """name: shown in logs; commandable: send() reaches the platform."""

    name: str
    commandable: bool

    def origin(self):
        """(lat deg, lon deg, alt m) to put the runtime's local frame at, or None while unknown."""

    def start(self, frame: LocalFrame) -> None: ...

    def initial(self):
        """(SharedState of the platform, heading rad ENU or None), or None while unknown."""

    def poll(self) -> list:
        """Measurements received since the last call (oldest first)."""

    def send(self, t: float, cmd: BoatCommand) -> bool: ...


@dataclass(frozen=True)
class PlatformSpec:
    kind: str
    sysid: int | None = None
    commandable: bool = False
    rest: str = ""


def parse_platform(spec: str) -> PlatformSpec:
    """'mavlink:SYSID[,commandable]' or 'live:SPEC'; ValueError naming the accepted forms."""
    forms = "mavlink:SYSID (1-255), mavlink:SYSID,commandable or live:udp://[HOST]:PORT"
    if not isinstance(spec, str) or ":" not in spec:
        raise ValueError(f"--platform {spec!r}: expected {forms}")
    kind, rest = spec.split(":", 1)
    if kind == "live":
        from tools.fly.live_platform import parse_live_spec

        parse_live_spec(rest)  # ValueError naming the forms
        return PlatformSpec("live", None, False, rest)
    if kind != "mavlink":
        raise ValueError(f"--platform {spec!r}: unknown source {kind!r}; expected {forms}")
    parts = rest.split(",")
    try:
        sysid = int(parts[0])
    except ValueError:
        raise ValueError(f"--platform {spec!r}: SYSID must be an integer, got {parts[0]!r}") from None
    if not 1 <= sysid <= 255:
        raise ValueError(f"--platform {spec!r}: SYSID must be 1-255")
    flags = parts[1:]
    if any(f not in ("commandable",) for f in flags):
        raise ValueError(f"--platform {spec!r}: unknown option {[f for f in flags if f != 'commandable']}; "
                         f"expected {forms}")
    return PlatformSpec("mavlink", sysid, "commandable" in flags)


class MavlinkPlatform:
    """The platform as MAVLink system ``sysid`` on the vehicle's link (the SITL ship: HEARTBEAT
    1 Hz, GLOBAL_POSITION_INT and ATTITUDE 5 Hz). pos_sigma_m / vel_sigma_mps: the accuracy
    of its reported position (m) and velocity (m/s); heading_sigma_rad of its ATTITUDE yaw;
    deck_height_m: the deck above its reported altitude (m)."""

    def __init__(self, link: MavLink, tel: Telemetry, sysid: int, commandable: bool = False,
                 pos_sigma_m: float = 0.05, vel_sigma_mps: float = 0.05, heading_sigma_rad: float = 0.05,
                 deck_height_m: float = 0.0):
        self.link, self.tel, self.sysid, self.commandable = link, tel, int(sysid), bool(commandable)
        self.name = f"mavlink:{sysid}" + (",commandable" if commandable else "")
        self.deck_height_m = float(deck_height_m)
        cov = np.zeros((6, 6))
        cov[:3, :3] = np.eye(3) * pos_sigma_m ** 2
        cov[3:, 3:] = np.eye(3) * vel_sigma_mps ** 2
        self._cov = cov
        self._hdg_var = heading_sigma_rad ** 2
        self.frame: LocalFrame | None = None
        self.sent = 0

    def origin(self):
        pos = self.tel.latest.get(("platform", "position"))
        return None if pos is None else (pos.lat, pos.lon, pos.alt)

    def start(self, frame: LocalFrame) -> None:
        self.frame = frame
        self.tel.take("platform")  # what came before the frame existed

    def _state(self, s) -> SharedState:
        p = self.frame.enu(s.lat, s.lon, s.alt + self.deck_height_m)
        return SharedState(s.t, "boat", p, ned_to_enu([s.vn, s.ve, s.vd]), self._cov)

    def initial(self):
        pos = self.tel.latest.get(("platform", "position"))
        if pos is None or self.frame is None:
            return None
        att = self.tel.latest.get(("platform", "attitude"))
        return self._state(pos), None if att is None else yaw_ned_to_enu(att.yaw)

    def poll(self) -> list:
        out = []
        for kind, s in self.tel.take("platform"):
            if kind == "position":
                out.append(self._state(s))
            elif kind == "attitude":
                out.append(HeadingFix(s.t, "boat", yaw_ned_to_enu(s.yaw), self._hdg_var))
        return out

    def send(self, t: float, cmd: BoatCommand) -> bool:
        """A speed (m/s) / course (rad from east, CCW) command as a NED velocity target."""
        if not self.commandable:
            return False
        if not (math.isfinite(cmd.v) and math.isfinite(cmd.chi)):
            return False
        vn, ve = cmd.v * math.sin(cmd.chi), cmd.v * math.cos(cmd.chi)
        mask = 0b0000_1101_1100_0111  # velocity only (position, acceleration, yaw, yaw rate ignored)
        ok = self.link.send("set_position_target_local_ned", 0, self.sysid, 1, mavlink.MAV_FRAME_LOCAL_NED, mask,
                            0.0, 0.0, 0.0, vn, ve, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self.sent += int(ok)
        return ok
