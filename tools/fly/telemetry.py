"""MAVLink messages in, validated samples out.

Every field is untrusted: a message with a NaN/inf float, a value outside its physical range,
or the "unknown" marker where a value is needed is refused as a whole and counted by
``(system, message, reason)`` in ``Telemetry.refused`` — it never reaches the estimator or the
controller. Accepted samples keep MAVLink's frames (NED, body FRD) in SI units (m, m/s, rad,
rad/s) and carry their time on the runtime clock (``tools.fly.clock.TimeAlign`` per system
and time-stamp kind). Frame conversion to the project's ENU/FLU happens in
``tools.fly.estimator``.
"""
from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from control.inputs import ACCEL_MAX, RATE_MAX, SPEED_MAX
from tools.fly.clock import TimeAlign

# plausibility limits (beyond them a value is a fault, a corrupted message or a unit error):
# the controllers' own (control.inputs), so that telemetry they would refuse never gets that far
ALT_MIN_M, ALT_MAX_M = -1000.0, 10000.0
GYRO_MAX = RATE_MAX
HDG_UNKNOWN = 65535


@dataclass(frozen=True)
class Attitude:
    """t (runtime s); roll, pitch, yaw (rad, body FRD in NED, yaw from north clockwise);
    p, q, r (rad/s, FRD)."""

    t: float
    roll: float
    pitch: float
    yaw: float
    p: float
    q: float
    r: float


@dataclass(frozen=True)
class GlobalPosition:
    """t (runtime s); lat, lon (deg); alt (m AMSL); vn, ve, vd (m/s NED); hdg (rad from north,
    None when unknown)."""

    t: float
    lat: float
    lon: float
    alt: float
    vn: float
    ve: float
    vd: float
    hdg: Optional[float]


@dataclass(frozen=True)
class Imu:
    """t (runtime s); specific force acc (m/s^2) and rates gyro (rad/s), body FRD."""

    t: float
    acc: np.ndarray
    gyro: np.ndarray


@dataclass(frozen=True)
class GpsStatus:
    """t (runtime s); fix_type (MAVLink GPS_FIX_TYPE: 3 = 3D, 5 = RTK float, 6 = RTK fixed);
    sats; h_acc_m (m, None when not reported)."""

    t: float
    fix_type: int
    sats: int
    h_acc_m: Optional[float]

    @property
    def quality(self) -> str:
        return {0: "no gps", 1: "no fix", 2: "2d", 3: "3d", 4: "dgps", 5: "float", 6: "fix",
                7: "static", 8: "ppp"}.get(self.fix_type, f"fix type {self.fix_type}")


@dataclass
class SystemStatus:
    """The newest HEARTBEAT (and friends) of one system. t_heartbeat: runtime s of the last
    one; custom_mode / base_mode as sent; landed_state (MAV_LANDED_STATE, 0 = unknown)."""

    t_heartbeat: float = -math.inf
    custom_mode: Optional[int] = None
    base_mode: int = 0
    mav_type: Optional[int] = None
    autopilot: Optional[int] = None
    landed_state: int = 0
    ekf_flags: Optional[int] = None
    sensors_health: Optional[int] = None
    heartbeats: int = 0

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & 128)  # MAV_MODE_FLAG_SAFETY_ARMED


def _finite(*v) -> bool:
    return all(math.isfinite(x) for x in v)


@dataclass
class Telemetry:
    """Validated samples of the vehicle (``vehicle`` sysid) and of the platform (``platform``
    sysid, or None). Feed it with ``handle(msg, t_rx)`` (t_rx: receipt time, runtime s);
    ``take(who)`` drains the samples accepted since the last call; ``latest[(who, kind)]`` and
    ``rx[(who, kind)]`` (runtime s of the last acceptance) are always current."""

    vehicle: int = 1
    platform: Optional[int] = None
    refused: Counter = field(default_factory=Counter)
    accepted: Counter = field(default_factory=Counter)
    latest: dict = field(default_factory=dict)
    rx: dict = field(default_factory=dict)
    status: dict = field(default_factory=dict)
    texts: deque = field(default_factory=lambda: deque(maxlen=50))
    last_refusal: str = ""
    vehicle_clock: bool = False  # the runtime clock is the vehicle's time_boot_ms (AutopilotClock)

    def __post_init__(self):
        self._align: dict = {}
        self._queue: dict = {"vehicle": [], "platform": []}
        self.last_rx = {"vehicle": -math.inf, "platform": -math.inf}

    def who(self, sysid: int) -> Optional[str]:
        if sysid == self.vehicle:
            return "vehicle"
        if self.platform is not None and sysid == self.platform:
            return "platform"
        return None

    def _time(self, sysid: int, kind: str, t_src: float, t_rx: float) -> float:
        if self.vehicle_clock and kind == "ms" and sysid == self.vehicle:
            return t_src  # the runtime clock is this very time scale
        a = self._align.get((sysid, kind))
        if a is None:
            a = self._align[(sysid, kind)] = TimeAlign()
        return a.observe(t_src, t_rx)

    def _refuse(self, who: str, typ: str, why: str) -> None:
        self.refused[(who, typ, why)] += 1
        self.last_refusal = f"{who} {typ}: {why}"

    def _accept(self, who: str, kind: str, sample, t_rx: float) -> None:
        self.accepted[(who, kind)] += 1
        self.latest[(who, kind)] = sample
        self.rx[(who, kind)] = t_rx
        self.last_rx[who] = t_rx
        self._queue[who].append((kind, sample))

    def take(self, who: str) -> list:
        """[(kind, sample)] accepted for ``who`` since the last call, oldest first."""
        q, self._queue[who] = self._queue[who], []
        return q

    def st(self, who: str) -> SystemStatus:
        s = self.status.get(who)
        if s is None:
            s = self.status[who] = SystemStatus()
        return s

    def handle(self, m, t_rx: float) -> None:
        who = self.who(m.get_srcSystem())
        typ = m.get_type()
        if who is None:
            return
        f = _PARSERS.get(typ)
        if f is None or (t_rx != t_rx and typ not in _UNTIMED):
            return  # not read, or a timed sample before the runtime clock has started
        try:
            out = f(self, who, m, t_rx)
        except (AttributeError, TypeError, ValueError, OverflowError) as exc:  # a malformed field
            self._refuse(who, typ, f"unreadable field: {exc}")
            return
        if isinstance(out, str):
            self._refuse(who, typ, out)

    # ---------------------------------------------------------------- per message
    def _heartbeat(self, who, m, t_rx):
        if m.get_srcComponent() not in (1,) and who == "vehicle":
            return None  # another component of the vehicle (camera, gimbal): not the autopilot
        s = self.st(who)
        s.t_heartbeat, s.custom_mode, s.base_mode = t_rx, int(m.custom_mode), int(m.base_mode)
        s.mav_type, s.autopilot = int(m.type), int(m.autopilot)
        s.heartbeats += 1
        self.accepted[(who, "heartbeat")] += 1
        return None

    def _attitude(self, who, m, t_rx):
        v = (m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed)
        if not _finite(*v):
            return "non-finite angle or rate"
        if abs(m.roll) > math.pi + 1e-6 or abs(m.pitch) > math.pi / 2 + 1e-6 or abs(m.yaw) > 2 * math.pi + 1e-6:
            return f"angle out of range (roll {m.roll:.3g}, pitch {m.pitch:.3g}, yaw {m.yaw:.3g} rad)"
        if max(abs(m.rollspeed), abs(m.pitchspeed), abs(m.yawspeed)) > GYRO_MAX:
            return f"rate beyond {GYRO_MAX} rad/s"
        t = self._time(m.get_srcSystem(), "ms", m.time_boot_ms * 1e-3, t_rx)
        self._accept(who, "attitude", Attitude(t, *v), t_rx)
        return None

    def _global_position(self, who, m, t_rx):
        if m.lat == 0 and m.lon == 0:
            return "no position yet (lat = lon = 0)"
        if not (-900000000 <= m.lat <= 900000000 and -1800000000 <= m.lon <= 1800000000):
            return f"lat/lon out of range ({m.lat}, {m.lon} degE7)"
        alt = m.alt * 1e-3
        if not ALT_MIN_M <= alt <= ALT_MAX_M:
            return f"altitude {alt:g} m outside [{ALT_MIN_M:g}, {ALT_MAX_M:g}]"
        if max(abs(m.vx), abs(m.vy), abs(m.vz)) * 1e-2 > SPEED_MAX:
            return f"velocity beyond {SPEED_MAX:g} m/s ({m.vx}, {m.vy}, {m.vz} cm/s)"
        hdg = None if m.hdg == HDG_UNKNOWN else m.hdg
        if hdg is not None and not 0 <= hdg <= 36000:
            return f"heading {hdg} cdeg out of range"
        t = self._time(m.get_srcSystem(), "ms", m.time_boot_ms * 1e-3, t_rx)
        s = GlobalPosition(t, m.lat * 1e-7, m.lon * 1e-7, alt, m.vx * 1e-2, m.vy * 1e-2, m.vz * 1e-2,
                           None if hdg is None else math.radians(hdg * 1e-2))
        self._accept(who, "position", s, t_rx)
        return None

    def _highres_imu(self, who, m, t_rx):
        if (m.fields_updated & 0x3F) != 0x3F:
            return "accelerometer/gyro fields not updated"
        acc = np.array([m.xacc, m.yacc, m.zacc], float)
        gyro = np.array([m.xgyro, m.ygyro, m.zgyro], float)
        return self._imu(who, m, t_rx, acc, gyro, "us", m.time_usec * 1e-6)

    def _scaled_imu(self, who, m, t_rx):
        if ("vehicle", "imu_highres") in self.rx:
            return None  # HIGHRES_IMU is the source; SCALED_IMU only stands in without it
        g0 = 9.80665e-3  # mg -> m/s^2
        acc = np.array([m.xacc, m.yacc, m.zacc], float) * g0
        gyro = np.array([m.xgyro, m.ygyro, m.zgyro], float) * 1e-3  # mrad/s
        return self._imu(who, m, t_rx, acc, gyro, "ms", m.time_boot_ms * 1e-3)

    def _imu(self, who, m, t_rx, acc, gyro, kind, t_src):
        if not (np.isfinite(acc).all() and np.isfinite(gyro).all()):
            return "non-finite accelerometer or gyro value"
        if float(np.abs(acc).max()) > ACCEL_MAX or float(np.abs(gyro).max()) > GYRO_MAX:
            return f"IMU beyond {ACCEL_MAX:.0f} m/s^2 or {GYRO_MAX:g} rad/s"
        if float(np.linalg.norm(acc)) < 0.5:
            return "accelerometer reads < 0.5 m/s^2 (free fall or a dead sensor)"
        t = self._time(m.get_srcSystem(), kind, t_src, t_rx)
        if m.get_type() == "HIGHRES_IMU":
            self.rx[(who, "imu_highres")] = t_rx
        self._accept(who, "imu", Imu(t, acc, gyro), t_rx)
        return None

    def _gps_raw(self, who, m, t_rx):
        if not 0 <= m.fix_type <= 8:
            return f"fix_type {m.fix_type} unknown"
        h_acc = getattr(m, "h_acc", 0)
        t = self._time(m.get_srcSystem(), "us", m.time_usec * 1e-6, t_rx) if m.time_usec else t_rx
        self._accept(who, "gps", GpsStatus(t, int(m.fix_type), int(m.satellites_visible),
                                           h_acc * 1e-3 if h_acc else None), t_rx)
        return None

    def _extended_sys_state(self, who, m, t_rx):
        if not 0 <= m.landed_state <= 4:
            return f"landed_state {m.landed_state} unknown"
        self.st(who).landed_state = int(m.landed_state)
        self.accepted[(who, "extended_sys_state")] += 1
        return None

    def _ekf_status(self, who, m, t_rx):
        self.st(who).ekf_flags = int(m.flags)
        return None

    def _sys_status(self, who, m, t_rx):
        self.st(who).sensors_health = int(m.onboard_control_sensors_health)
        return None

    def _sim_state(self, who, m, t_rx):
        # simulator truth (SITL's SIM_STATE): logged beside the estimate, never used to fly
        v = (m.lat_int * 1e-7, m.lon_int * 1e-7, m.alt, m.vn, m.ve, m.vd)
        if _finite(*v):
            self.latest[(who, "truth")] = [t_rx, *v]
        return None

    def _statustext(self, who, m, t_rx):
        text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
        self.texts.append((t_rx, who, int(m.severity), text.rstrip("\x00")))
        return None


_UNTIMED = ("HEARTBEAT", "EXTENDED_SYS_STATE", "EKF_STATUS_REPORT", "SYS_STATUS", "STATUSTEXT")
_PARSERS = {
    "HEARTBEAT": Telemetry._heartbeat, "ATTITUDE": Telemetry._attitude,
    "GLOBAL_POSITION_INT": Telemetry._global_position, "HIGHRES_IMU": Telemetry._highres_imu,
    "SCALED_IMU": Telemetry._scaled_imu, "GPS_RAW_INT": Telemetry._gps_raw,
    "EXTENDED_SYS_STATE": Telemetry._extended_sys_state, "EKF_STATUS_REPORT": Telemetry._ekf_status,
    "SYS_STATUS": Telemetry._sys_status, "STATUSTEXT": Telemetry._statustext, "SIM_STATE": Telemetry._sim_state,
}
