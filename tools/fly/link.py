"""One MAVLink connection (pymavlink): any connection string pymavlink takes (``tcp:HOST:PORT``,
``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``/dev/ttyACM0[,BAUD]``, ...), read without blocking
the caller for longer than asked, a 1 Hz GCS HEARTBEAT, commands with their COMMAND_ACK,
parameters, message intervals, and reconnection.

Why not pymavlink's own ``autoreconnect``: it sleeps for whole seconds inside ``recv`` and
prints to stdout, which would stall a 10 Hz control loop; here a lost TCP connection is retried
every ``reconnect_s`` from ``poll`` with a short connect timeout, and every message interval
requested before is asked for again on the new connection (ArduPilot's rates are per link).
"""
from __future__ import annotations

import os
import select
import socket
import time
from collections import Counter
from typing import Callable, Optional

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported: ArduPilot speaks MAVLink 2
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink

GCS_SYSID = 255
GCS_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER  # 190


class LinkError(ConnectionError):
    """The connection could not be opened or is down."""


class MavLink:
    """A MAVLink connection read by ``poll``; every message goes to the handlers
    ``handler(msg, mono)`` with its receipt time (time.monotonic, s)."""

    def __init__(self, url: str, source_system: int = GCS_SYSID, source_component: int = GCS_COMPID,
                 reconnect_s: float = 0.5, connect_timeout_s: float = 1.0, heartbeat_s: float = 1.0):
        if not isinstance(url, str) or not url.strip():
            raise ValueError(f"MAVLink connection string must be non-empty, got {url!r}")
        self.url = url.strip()
        self.source_system, self.source_component = int(source_system), int(source_component)
        self.reconnect_s, self.connect_timeout_s, self.heartbeat_s = reconnect_s, connect_timeout_s, heartbeat_s
        self.handlers: list[Callable] = []
        self.conn = None
        self.stats: Counter = Counter()
        self._hb_t = -1e9
        self._retry_t = -1e9
        self._intervals: dict = {}     # (target system, msg id) -> Hz, re-sent after a reconnect
        self.acks: dict = {}           # (sysid, command) -> last COMMAND_ACK
        self.params: dict = {}         # (sysid, name) -> value
        self._param_seq: Counter = Counter()
        self.handlers.append(self._bookkeeping)

    # ------------------------------------------------------------------ connection
    @property
    def is_tcp(self) -> bool:
        return self.url.startswith("tcp:")

    @property
    def up(self) -> bool:
        return self.conn is not None

    def open(self) -> None:
        """Open the connection; LinkError naming the connection string if it cannot be."""
        old = socket.getdefaulttimeout()
        socket.setdefaulttimeout(self.connect_timeout_s)  # pymavlink's TCP connect blocks otherwise
        try:
            self.conn = mavutil.mavlink_connection(self.url, source_system=self.source_system,
                                                   source_component=self.source_component, autoreconnect=False,
                                                   retries=0, robust_parsing=True)
        except (OSError, ValueError) as exc:
            self.conn = None
            raise LinkError(f"cannot open MAVLink connection {self.url!r}: {exc}") from None
        finally:
            socket.setdefaulttimeout(old)
        self.stats["opened"] += 1

    def close(self) -> None:
        if self.conn is not None:
            try:
                self.conn.close()
            except OSError:
                pass
            self.conn = None

    def _lost(self, why: str) -> None:
        self.stats["link_lost"] += 1
        self.last_loss = why
        self.close()
        self._retry_t = time.monotonic()

    def _try_reconnect(self) -> None:
        now = time.monotonic()
        if now - self._retry_t < self.reconnect_s:
            return
        self._retry_t = now
        try:
            self.open()
        except LinkError:
            self.stats["reconnect_failed"] += 1
            return
        self.stats["reconnects"] += 1
        for (sysid, mid), hz in list(self._intervals.items()):
            self.set_message_interval(sysid, mid, hz, wait_ack=False)

    # ------------------------------------------------------------------ receive
    def _read(self) -> bytes:
        c = self.conn
        if self.is_tcp:
            try:
                data = c.port.recv(65536)
            except (BlockingIOError, InterruptedError):
                return b""
            except OSError as exc:
                self._lost(f"TCP error: {exc}")
                return b""
            if not data:
                self._lost("TCP connection closed by the other end")
            return data
        try:
            return c.recv(65536) or b""
        except OSError as exc:
            self._lost(f"read error: {exc}")
            return b""

    def poll(self, timeout_s: float = 0.0) -> int:
        """Read and dispatch what arrives within timeout_s (s; returns as soon as something was
        read); send the GCS heartbeat when due. Returns the number of messages dispatched."""
        now = time.monotonic()
        if self.conn is None:
            self._try_reconnect()
            if self.conn is None:
                if timeout_s > 0:
                    time.sleep(min(timeout_s, self.reconnect_s))
                return 0
        if now - self._hb_t >= self.heartbeat_s:
            self._hb_t = now
            self.send("heartbeat", mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        n = 0
        try:
            ready, _, _ = select.select([self.conn.fd], [], [], max(0.0, timeout_s))
        except (OSError, ValueError, TypeError):
            ready = [True]  # a file object without fd (e.g. some serial ports): just try to read
        if not ready:
            return 0
        for _ in range(64):  # bounded: a flood cannot hold the caller
            if self.conn is None:
                break
            data = self._read()
            if not data:
                break
            self.stats["bytes"] += len(data)
            try:
                msgs = self.conn.mav.parse_buffer(data) or []
            except Exception as exc:  # pymavlink raises its own MAVError on some corrupt frames
                self.stats["parse_errors"] += 1
                self.last_parse_error = str(exc)
                continue
            t = time.monotonic()
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    self.stats["bad_data"] += 1
                    continue
                n += 1
                for h in self.handlers:
                    h(m, t)
        self.stats["messages"] += n
        return n

    def _bookkeeping(self, m, t: float) -> None:
        typ = m.get_type()
        if typ == "COMMAND_ACK":
            self.acks[(m.get_srcSystem(), m.command)] = m
        elif typ == "PARAM_VALUE":
            name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode(errors="replace")
            name = name.rstrip("\x00")
            self.params[(m.get_srcSystem(), name)] = m.param_value
            self._param_seq[(m.get_srcSystem(), name)] += 1
        elif typ == "TIMESYNC" and m.tc1 == 0:
            # ArduPilot asks every 10 s; answering is cheap and keeps its link statistics honest
            self.send("timesync", time.monotonic_ns(), m.ts1)

    def wait(self, pred: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Poll until pred() (TimeoutError naming ``what`` after timeout_s wall seconds)."""
        t_end = time.monotonic() + timeout_s
        while not pred():
            left = t_end - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"{self.url}: no {what} within {timeout_s:g} s")
            self.poll(min(left, 0.05))

    # ------------------------------------------------------------------ send
    def send(self, name: str, *args) -> bool:
        """conn.mav.<name>_send(*args); False (counted) when the link is down or the write fails."""
        if self.conn is None:
            self.stats["send_while_down"] += 1
            return False
        try:
            getattr(self.conn.mav, name + "_send")(*args)
        except OSError as exc:
            self.stats["send_errors"] += 1
            self._lost(f"write error: {exc}")
            return False
        self.stats["sent_" + name] += 1
        return True

    def command_long(self, target: int, command: int, params=(), timeout_s: float = 3.0,
                     wait_ack: bool = True) -> Optional[int]:
        """COMMAND_LONG to (target, component 1); the MAV_RESULT of its ACK, or None when not
        waited for. TimeoutError when no ACK comes."""
        p = list(params) + [0.0] * (7 - len(params))
        self.acks.pop((target, command), None)
        self.send("command_long", target, 1, command, 0, *p)
        if not wait_ack:
            return None
        self.wait(lambda: (target, command) in self.acks, timeout_s, f"COMMAND_ACK for command {command}")
        return int(self.acks[(target, command)].result)

    def set_message_interval(self, target: int, msg_id: int, hz: float, wait_ack: bool = True) -> Optional[int]:
        """MAV_CMD_SET_MESSAGE_INTERVAL (hz <= 0 stops the message); remembered for reconnects."""
        self._intervals[(target, msg_id)] = hz
        us = -1 if hz <= 0 else int(round(1e6 / hz))
        return self.command_long(target, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, us), wait_ack=wait_ack)

    def get_param(self, target: int, name: str, timeout_s: float = 3.0) -> float:
        key = (target, name)
        n0 = self._param_seq[key]
        self.send("param_request_read", target, 1, name.encode(), -1)
        self.wait(lambda: self._param_seq[key] > n0, timeout_s, f"PARAM_VALUE {name}")
        return float(self.params[key])

    def set_param(self, target: int, name: str, value: float, timeout_s: float = 3.0) -> float:
        """PARAM_SET; returns the value the autopilot echoes (it may clamp it)."""
        key = (target, name)
        n0 = self._param_seq[key]
        self.send("param_set", target, 1, name.encode(), float(value), mavlink.MAV_PARAM_TYPE_REAL32)
        self.wait(lambda: self._param_seq[key] > n0, timeout_s, f"PARAM_VALUE echo of {name}")
        return float(self.params[key])
