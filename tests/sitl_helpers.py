"""ArduCopter SITL with its simulated ship, for the tests and benchmarks/sitl_landing.py.

SITL itself is not part of the project: COOPLAND_SITL names a folder holding the `arducopter`
binary and `copter.parm` (ArduPilot's Tools/autotest/default_params/copter.parm); without it the
SITL tests skip. Each SITL runs in a fresh temporary working directory (it writes eeprom.bin,
logs/, terrain/ there), as instance 0 (its ship always dials TCP 5762, so one at a time), and is
stopped by its PID.

Ports of instance 0: 5760 (SERIAL0; SITL waits for a client here before it boots), 5762 (the
ship's), 5763 (SERIAL2: where `coopland fly` connects while the test watches on 5760).
"""
from __future__ import annotations

import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from tools.fly.autopilot import ARDUCOPTER_PROFILE
from tools.fly.clock import AutopilotClock
from tools.fly.link import mavlink
from tools.fly.preflight import takeoff, wait_ready
from tools.fly.session import open_session

HOME = (-35.363262, 149.165237, 584.0, 0.0)
SHIP = 17
R_EARTH = 6378137.0
FLY_PORT = 5763


def sitl_dir() -> Path | None:
    d = os.environ.get("COOPLAND_SITL")
    if not d:
        return None
    p = Path(d)
    return p if (p / "arducopter").is_file() and (p / "copter.parm").is_file() else None


def sitl_skip_reason() -> str:
    d = os.environ.get("COOPLAND_SITL")
    if not d:
        return "COOPLAND_SITL is not set (a folder with ArduCopter SITL's arducopter binary and copter.parm)"
    return f"COOPLAND_SITL={d} has no arducopter and copter.parm"


def _port_open(port: int) -> bool:
    s = socket.socket()
    s.settimeout(0.2)
    try:
        s.connect(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


class Sitl:
    """One arducopter process (instance 0) in its own temporary directory."""

    def __init__(self, speedup: float = 1.0, params: dict | None = None, home=HOME):
        d = sitl_dir()
        if d is None:
            raise RuntimeError(sitl_skip_reason())
        if _port_open(5760):
            raise RuntimeError("TCP 5760 is in use: another SITL is running (the ship needs instance 0)")
        self.workdir = tempfile.mkdtemp(prefix="coopland-sitl-")
        defaults = os.path.join(self.workdir, "defaults.parm")
        with open(d / "copter.parm") as f, open(defaults, "w") as g:
            g.write(f.read() + "\n")
            for k, v in (params or {}).items():
                g.write(f"{k} {v}\n")
        self.log = open(os.path.join(self.workdir, "stdout.log"), "w")
        cmd = [str(d / "arducopter"), "--model", "+", "--speedup", str(speedup), "--defaults", defaults,
               "-I", "0", "--home", ",".join(str(v) for v in home)]
        self.proc = subprocess.Popen(cmd, cwd=self.workdir, stdout=self.log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        t_end = time.monotonic() + 20.0
        while not _port_open(5760):
            if self.proc.poll() is not None or time.monotonic() > t_end:
                self.stop()
                raise RuntimeError("SITL did not open TCP 5760")
            time.sleep(0.05)

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5)
        self.log.close()
        shutil.rmtree(self.workdir, ignore_errors=True)


def ship_params(psize: float = 1000.0) -> dict:
    """The ship enabled but stopped, so that the copter starts on its deck; no DataFlash logs."""
    return {"SIM_SHIP_ENABLE": 1, "SIM_SHIP_SPEED": 0, "SIM_SHIP_PSIZE": psize, "SIM_SHIP_DSIZE": 10,
            "SIM_SHIP_SYSID": SHIP, "LOG_BACKEND_TYPE": 0}


@dataclass
class Touchdown:
    """From SITL truth: t (sim s, time_boot of the vehicle), err_m (drone to ship centre,
    horizontal), vz (m/s, up, relative to the deck, the sample before contact)."""

    t: float
    err_m: float
    vz: float


@dataclass
class Watch:
    """The test's own view of SITL on 5760: truth, the ship, touchdown."""

    ses: object
    rest_alt: float | None = None
    touchdown: Touchdown | None = None
    min_height: float = math.inf
    armed_watch: bool = False  # touchdown detection on (set once the copter has flown)
    ship_boot_s: float = math.nan
    descents_while_stale: list = field(default_factory=list)
    _prev: tuple | None = None

    @property
    def link(self):
        return self.ses.link

    @property
    def tel(self):
        return self.ses.tel

    def boot_s(self) -> float:
        a = self.tel.latest.get(("vehicle", "attitude"))
        return math.nan if a is None else a.t

    def ship(self):
        return self.tel.latest.get(("platform", "position"))

    def rel_truth(self, truth) -> tuple[float, float, float]:
        """(north, east, up) of the drone's truth minus the ship's reported position, the ship
        carried to now by its velocity (ship and vehicle stamp their messages with the same
        simulated clock: the ship's own time_boot_ms is used, not an alignment)."""
        s = self.ship()
        dt = self.boot_s() - self.ship_boot_s
        slat = s.lat + math.degrees(s.vn * dt / R_EARTH)
        slon = s.lon + math.degrees(s.ve * dt / (R_EARTH * math.cos(math.radians(s.lat))))
        n = math.radians(truth[1] - slat) * R_EARTH
        e = math.radians(truth[2] - slon) * R_EARTH * math.cos(math.radians(slat))
        return n, e, truth[3] - (self.rest_alt if self.rest_alt is not None else s.alt)

    def on_message(self, m, mono) -> None:
        if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == SHIP:
            self.ship_boot_s = m.time_boot_ms * 1e-3
        if m.get_type() != "SIM_STATE" or self.ship() is None or self.rest_alt is None:
            return
        truth = [0.0, m.lat_int * 1e-7, m.lon_int * 1e-7, m.alt, m.vn, m.ve, m.vd]
        n, e, up = self.rel_truth(truth)
        if up > 2.0:
            self.armed_watch = True
        if not self.armed_watch:
            return
        self.min_height = min(self.min_height, up)
        if self.touchdown is None and self._prev is not None and up <= 0.015:
            pn, pe, pvd = self._prev
            self.touchdown = Touchdown(self.boot_s(), math.hypot(pn, pe), -pvd)
        self._prev = (n, e, m.vd)


def start_watch(speedup: float, boot_speedup: float = 10.0) -> Watch:
    """Connect to SITL's 5760 (it boots now), streams incl. 50 Hz SIM_STATE truth, wait until
    armable (started with --speedup boot_speedup), then run at ``speedup`` (SIM_SPEEDUP is live)."""
    ses = open_session("tcp:127.0.0.1:5760", AutopilotClock(), SHIP, truth=False, timeout_s=30.0)
    ses.link.set_message_interval(ses.sysid, mavlink.MAVLINK_MSG_ID_SIM_STATE, 50.0)
    w = Watch(ses)
    ses.link.handlers.append(w.on_message)
    wait_ready(ses.link, ses.tel, 120.0 / boot_speedup + 60.0)
    ses.link.wait(lambda: w.ship() is not None, 20.0, "ship position")
    if speedup != boot_speedup:
        ses.link.set_param(ses.sysid, "SIM_SPEEDUP", speedup)
    return w


def sim_wait(w: Watch, sim_s: float, speedup: float, send=None, hz: float = 10.0) -> None:
    """Pump for sim_s simulated seconds (bounded in wall time), calling send() at hz (sim)."""
    t0 = w.boot_s()
    last = -math.inf
    t_end = time.monotonic() + sim_s / max(speedup, 0.5) * 4 + 10
    while w.boot_s() - t0 < sim_s:
        if time.monotonic() > t_end:
            raise TimeoutError("SITL clock stalled")
        if send is not None and w.boot_s() - last >= 1.0 / hz:
            last = w.boot_s()
            send()
        w.link.poll(0.005)


def rest_on_deck(w: Watch, speedup: float) -> None:
    """Remember the truth height of the copter standing on the deck (before take-off)."""
    sim_wait(w, 0.5, speedup)
    st = w.tel.latest.get(("vehicle", "truth"))
    t_end = time.monotonic() + 10
    while st is None and time.monotonic() < t_end:
        w.link.poll(0.05)
        st = w.tel.latest.get(("vehicle", "truth"))
    w.rest_alt = st[3]


def station(w: Watch, dn: float, de: float, alt: float):
    """A GUIDED position + velocity target dn north / de east of the ship at alt m above home."""
    def send():
        s = w.ship()
        lat = s.lat + math.degrees(dn / R_EARTH)
        lon = s.lon + math.degrees(de / (R_EARTH * math.cos(math.radians(s.lat))))
        w.link.send("set_position_target_global_int", 0, w.ses.sysid, 1,
                    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b0000_1101_1100_0000,
                    int(round(lat * 1e7)), int(round(lon * 1e7)), alt, s.vn, s.ve, 0.0, 0, 0, 0, 0, 0)
    return send


def fly_out(w: Watch, speedup: float, ship_speed: float, dn: float, de: float, alt: float,
            timeout_sim_s: float = 90.0) -> None:
    """Ship sailing at ship_speed; copter takes off from its deck and holds (dn, de) from the
    ship at alt (within 1 m for 3 s)."""
    w.link.set_param(w.ses.sysid, "SIM_SHIP_SPEED", ship_speed)
    sim_wait(w, 3.0, speedup)
    rest_on_deck(w, speedup)
    takeoff(w.link, w.tel, w.ses.sysid, ARDUCOPTER_PROFILE, alt, timeout_s=60.0 / speedup + 30)
    send = station(w, dn, de, alt)
    t0 = w.boot_s()
    good = None
    while True:
        sim_wait(w, 0.2, speedup, send)
        tr = w.tel.latest[("vehicle", "truth")]
        n, e, up = w.rel_truth(tr)
        ok = math.hypot(n - dn, e - de) < 1.0 and abs(up - alt) < 1.0
        good = (good or w.boot_s()) if ok else None
        if good is not None and w.boot_s() - good > 3.0:
            return
        if w.boot_s() - t0 > timeout_sim_s:
            raise TimeoutError(f"fly-out to ({dn}, {de}, {alt}) not reached (at {n:.1f}, {e:.1f}, {up:.1f})")


class FlyProcess:
    """`coopland fly` as a subprocess (this worktree's code) on SITL's 5763 or another URL."""

    def __init__(self, log_path: Path, url: str = f"tcp:127.0.0.1:{FLY_PORT}", extra=()):
        cmd = [sys.executable, "-m", "tools.cli", "fly", "--vehicle", url, "--platform", f"mavlink:{SHIP}",
               "--log", str(log_path), *extra]
        env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                                     start_new_session=True)
        self.lines: list[str] = []
        self.engaged = threading.Event()
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())
            if "engaged" in line:
                self.engaged.set()

    def wait(self, timeout_s: float) -> int:
        try:
            return self.proc.wait(timeout=timeout_s)
        finally:
            self.stop()
            self._t.join(timeout=2)

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5)

    def output(self) -> str:
        return "\n".join(self.lines)


def hold_until_engaged(w: Watch, fly: FlyProcess, speedup: float, dn: float, de: float, alt: float,
                       timeout_s: float = 120.0) -> None:
    """Keep station until coopland fly has engaged (its start-up, numba warm-up included)."""
    send = station(w, dn, de, alt)
    t_end = time.monotonic() + timeout_s
    while not fly.engaged.is_set():
        if fly.proc.poll() is not None or time.monotonic() > t_end:
            raise RuntimeError("coopland fly did not engage:\n" + fly.output())
        sim_wait(w, 0.1, speedup, send)


def watch_until(w: Watch, speedup: float, pred, timeout_sim_s: float, fly: FlyProcess | None = None) -> bool:
    t0 = w.boot_s()
    while not pred():
        if w.boot_s() - t0 > timeout_sim_s or (fly is not None and fly.proc.poll() is not None and not pred()):
            return pred()
        sim_wait(w, 0.1, speedup)
    return True


def follow_params() -> dict:
    """ArduCopter FOLLOW on the ship (the peers of benchmarks/sitl_landing.py): NED offsets, the
    target's relative altitude (the deck), yaw left alone."""
    return {"FOLL_ENABLE": 1, "FOLL_SYSID": SHIP, "FOLL_OFS_TYPE": 0, "FOLL_ALT_TYPE": 1, "FOLL_YAW_BEHAVE": 0}


def set_mode_num(w: Watch, num: int) -> None:
    """MAV_CMD_DO_SET_MODE with an ArduCopter mode number; RuntimeError when refused."""
    r = w.link.command_long(w.ses.sysid, mavlink.MAV_CMD_DO_SET_MODE, (1, num))
    if r != mavlink.MAV_RESULT_ACCEPTED:
        raise RuntimeError(f"mode {num} refused: {r}")
    w.link.wait(lambda: w.tel.st("vehicle").custom_mode == num, 5.0, f"mode {num}")


def follow_then(w: Watch, speedup: float, alt: float, then: str, timeout_sim_s: float = 120.0) -> float:
    """FOLLOW 0 m from the ship at alt above the deck until within 1 m of it, then either 'land'
    (LAND mode) or 'descend' (stay in FOLLOW with FOLL_OFS_Z = +0.5: a target below the deck);
    returns the simulated time FOLLOW was entered. The touchdown lands in w.touchdown."""
    for k, v in (("FOLL_OFS_X", 0.0), ("FOLL_OFS_Y", 0.0), ("FOLL_OFS_Z", -alt)):
        w.link.set_param(w.ses.sysid, k, v)
    t0 = w.boot_s()
    set_mode_num(w, 23)  # FOLLOW

    def over():
        n, e, _ = w.rel_truth(w.tel.latest[("vehicle", "truth")])
        return math.hypot(n, e) < 1.0
    if not watch_until(w, speedup, over, timeout_sim_s):
        raise TimeoutError("FOLLOW never got over the ship")
    if then == "land":
        set_mode_num(w, 9)  # LAND
    else:
        w.link.set_param(w.ses.sysid, "FOLL_OFS_Z", 0.5)
    watch_until(w, speedup, lambda: w.touchdown is not None, timeout_sim_s)
    return t0
