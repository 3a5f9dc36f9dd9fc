"""A scripted MAVLink peer for the CI tests of `coopland fly` — not a simulator, not an autopilot.

It listens on a loopback TCP port and plays two systems with pymavlink's encoder: a "vehicle"
(sysid 1, an ArduCopter-looking HEARTBEAT, hovering motionless at a fixed point, answering
COMMAND_LONG, PARAM_REQUEST_READ and PARAM_SET) and a "platform" (sysid 17, sailing north in a
straight line at a fixed speed). It records what the client sends. Tests script it: change the
vehicle's mode, stop its telemetry, corrupt a field, drop the connection. Nothing here flies: the
vehicle's telemetry does not respond to the setpoints, which is all the plumbing tests need.
"""
from __future__ import annotations

import math
import os
import socket
import threading
import time
from collections import Counter

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
R_EARTH = 6378137.0
LAT0, LON0, ALT0 = -35.363262, 149.165237, 584.0


class _Out:
    def __init__(self):
        self.buf = bytearray()

    def write(self, b):
        self.buf += b


class MavlinkTestPeer:
    def __init__(self, platform_speed: float = 2.0, drone_offset=(-12.0, 8.0, 10.0), params=None):
        self.srv = socket.socket()
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.srv.bind(("127.0.0.1", 0))
        self.srv.listen(1)
        self.srv.settimeout(0.2)
        self.port = self.srv.getsockname()[1]
        self.url = f"tcp:127.0.0.1:{self.port}"
        self.platform_speed = platform_speed
        self.drone_offset = drone_offset  # north, east, up of the drone from the platform's start (m)
        self.params = {"WPNAV_SPEED_UP": 250.0, "WPNAV_SPEED_DN": 150.0, "GUID_OPTIONS": 0.0,
                       "GUID_TIMEOUT": 3.0, **(params or {})}
        self.custom_mode = 4       # GUIDED
        self.armed = True
        self.landed_state = 2      # IN_AIR
        self.vehicle_silent = False
        self.nan_attitude = False
        self.gps_fix = 6           # GPS_RAW_INT.fix_type (6 = RTK fixed)
        self.received: list = []   # (monotonic, msg)
        self.counts: Counter = Counter()
        self.connections = 0
        self.t0 = time.monotonic()
        self._conn = None
        self._drop = threading.Event()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    # ------------------------------------------------------------------ scripting
    def drop_connection(self) -> None:
        self._drop.set()

    def setpoints(self, since: float = -math.inf) -> list:
        with self._lock:
            return [(t, m) for t, m in self.received if m.get_type() == "SET_ATTITUDE_TARGET" and t >= since]

    def of_type(self, typ: str) -> list:
        with self._lock:
            return [(t, m) for t, m in self.received if m.get_type() == typ]

    def close(self) -> None:
        self._stop.set()
        self._th.join(timeout=5)
        self.srv.close()

    # ------------------------------------------------------------------ machinery
    def _mav(self, sysid: int):
        m = mavlink.MAVLink(_Out(), srcSystem=sysid, srcComponent=1)
        m.robust_parsing = True
        return m

    def _send(self, conn, mav, name, *args) -> None:
        getattr(mav, name + "_send")(*args)
        data, mav.file.buf = bytes(mav.file.buf), bytearray()
        conn.sendall(data)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.srv.accept()
            except socket.timeout:
                continue
            self.connections += 1
            self._drop.clear()
            try:
                self._serve(conn)
            except OSError:
                pass
            finally:
                conn.close()

    def _serve(self, conn) -> None:
        conn.setblocking(False)
        veh, plat = self._mav(1), self._mav(17)
        parser = self._mav(255)
        last = Counter()
        while not self._stop.is_set() and not self._drop.is_set():
            now = time.monotonic()
            tb = int((now - self.t0) * 1e3)
            try:
                data = conn.recv(65536)
                if not data:
                    return
                for m in parser.parse_buffer(data) or []:
                    self._handle(conn, veh, m, now)
            except BlockingIOError:
                pass
            # platform: straight north at platform_speed from (LAT0, LON0)
            north = self.platform_speed * (now - self.t0)
            plat_lat = LAT0 + math.degrees(north / R_EARTH)
            if now - last["p"] >= 0.2:
                last["p"] = now
                self._send(conn, plat, "global_position_int", tb, int(plat_lat * 1e7), int(LON0 * 1e7),
                           int(ALT0 * 1e3), 0, int(self.platform_speed * 100), 0, 0, 0)
                self._send(conn, plat, "attitude", tb, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            if now - last["ph"] >= 1.0:
                last["ph"] = now
                self._send(conn, plat, "heartbeat", mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            if not self.vehicle_silent:
                if now - last["hb"] >= 0.1:
                    last["hb"] = now
                    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (128 if self.armed else 0)
                    self._send(conn, veh, "heartbeat", mavlink.MAV_TYPE_QUADROTOR,
                               mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.custom_mode, 4)
                    self._send(conn, veh, "extended_sys_state", 0, self.landed_state)
                if now - last["att"] >= 0.02:
                    last["att"] = now
                    roll = float("nan") if self.nan_attitude else 0.0
                    self._send(conn, veh, "attitude", tb, roll, 0.0, 0.0, 0.0, 0.0, 0.0)
                    self._send(conn, veh, "highres_imu", tb * 1000, 0.0, 0.0, -9.80665, 0.0, 0.0, 0.0, 0.0, 0.0,
                               0.0, 1000.0, 0.0, 0.0, 20.0, 0x3F)
                if now - last["pos"] >= 0.1:
                    last["pos"] = now
                    n, e, u = self.drone_offset
                    lat = LAT0 + math.degrees(n / R_EARTH)
                    lon = LON0 + math.degrees(e / (R_EARTH * math.cos(math.radians(LAT0))))
                    self._send(conn, veh, "global_position_int", tb, int(lat * 1e7), int(lon * 1e7),
                               int((ALT0 + u) * 1e3), int(u * 1e3), 0, 0, 0, 0)
                if now - last["gps"] >= 0.2:
                    last["gps"] = now
                    self._send(conn, veh, "gps_raw_int", tb * 1000, self.gps_fix, int(LAT0 * 1e7), int(LON0 * 1e7),
                               int(ALT0 * 1e3), 100, 100, 0, 0, 12)
            time.sleep(0.002)

    def _handle(self, conn, veh, m, now) -> None:
        typ = m.get_type()
        if typ == "BAD_DATA":
            return
        with self._lock:
            self.received.append((now, m))
            self.counts[typ] += 1
        if typ == "COMMAND_LONG":
            if m.command == mavlink.MAV_CMD_DO_SET_MODE:
                self.custom_mode = int(m.param2)
            elif m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                self.armed = m.param1 == 1
            self._send(conn, veh, "command_ack", m.command, mavlink.MAV_RESULT_ACCEPTED)
        elif typ == "PARAM_REQUEST_READ":
            name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id.decode().rstrip("\x00")
            if name in self.params:
                self._send(conn, veh, "param_value", name.encode(), self.params[name],
                           mavlink.MAV_PARAM_TYPE_REAL32, len(self.params), 0)
        elif typ == "PARAM_SET":
            name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id.decode().rstrip("\x00")
            self.params[name] = m.param_value
            self._send(conn, veh, "param_value", name.encode(), m.param_value, mavlink.MAV_PARAM_TYPE_REAL32,
                       len(self.params), 0)
