"""`coopland fly` on ArduCopter SITL landing on its simulated moving ship (needs COOPLAND_SITL,
see tests/sitl_helpers.py; skipped without it). Each test boots a fresh SITL (at --speedup 10
until armable, then SIM_SPEEDUP = SPEEDUP), takes off from the ship's deck, flies out to a start
beside the ship, runs `coopland fly` as a subprocess on SITL's second port and judges the
outcome from SITL's own truth (SIM_STATE) and the ship's report."""
from __future__ import annotations

import json
import math
import socket
import threading
import time

import pytest

from tests.sitl_helpers import (FLY_PORT, FlyProcess, Sitl, fly_out, hold_until_engaged, ship_params,
                                sim_wait, sitl_dir, sitl_skip_reason, start_watch, watch_until)

pytestmark = pytest.mark.skipif(sitl_dir() is None, reason=sitl_skip_reason())

SPEEDUP = 2.0  # runtime on the autopilot's clock (--clock autopilot)
# ArduCopter SITL's own characteristics, measured once (README, coopland fly): its horizontal drag
# and the lag of its reported position; the copter reports 0.08 m standing on the deck
SITL_ARGS = ["--clock", "autopilot", "--model", "arducopter-sitl", "--nav-latency", "0.03", "--landed-height", "0.08",
             "--truth"]
START = (-12.0, 9.0, 10.0)  # 15 m from the ship (south-west of it), 10 m up


@pytest.fixture
def sitl():
    s = Sitl(speedup=10, params=ship_params())
    try:
        yield s
    finally:
        s.stop()


def _records(path, kind):
    return [r for r in map(json.loads, path.read_text().splitlines()) if r["kind"] == kind]


def _start(w, tmp_path, ship_speed, extra=(), url=None):
    fly_out(w, SPEEDUP, ship_speed, *START)
    log = tmp_path / "flight.jsonl"
    kw = {} if url is None else {"url": url}
    fly = FlyProcess(log, extra=[*SITL_ARGS, "--max-time", "150", *extra], **kw)
    hold_until_engaged(w, fly, SPEEDUP, *START)
    n, e, up = w.rel_truth(w.tel.latest[("vehicle", "truth")])
    return fly, log, (math.hypot(n, e), up)


def test_lands_on_the_moving_deck_first_time_and_rides_it(sitl, tmp_path):
    w = start_watch(SPEEDUP)
    fly, log, (dist0, h0) = _start(w, tmp_path, ship_speed=2.0)
    assert 10.0 <= dist0 <= 25.0 and 8.0 <= h0 <= 12.0, (dist0, h0)
    watch_until(w, SPEEDUP, lambda: fly.proc.poll() is not None, 120.0, fly)
    rc = fly.wait(30)
    assert rc == 0, fly.output()
    td = w.touchdown
    assert td is not None, fly.output()
    assert td.err_m <= 0.3 and td.vz >= -0.5, td
    end = _records(log, "end")[0]
    assert end["attempts"] == 1 and end["aborts"] == 0 and end["result"] == "landed"
    assert not w.tel.st("vehicle").armed
    # the flight's page: its touchdown by the EKF estimate and by SITL's truth agree with the watch's
    from tools.fly.report import flight_report
    s = flight_report(log, tmp_path / "report")
    assert s["touchdown_err_ok"] == 1 and s["touchdown_vz_ok"] == 1, s
    assert s["touchdown_truth"]["err_m"] == pytest.approx(td.err_m, abs=0.1), (s["touchdown_truth"], td)
    assert s["touchdown_truth"]["vz_mps"] == pytest.approx(td.vz, abs=0.15), (s["touchdown_truth"], td)
    assert s["touchdown_err_max_m"] == pytest.approx(td.err_m, abs=0.15) and s["time_to_land_s"] > 0
    # carried by the deck afterwards
    sim_wait(w, 5.0, SPEEDUP)
    n, e, up = w.rel_truth(w.tel.latest[("vehicle", "truth")])
    tr = w.tel.latest[("vehicle", "truth")]
    assert math.hypot(n, e) <= 0.4 and abs(up) < 0.05
    assert math.hypot(tr[4], tr[5]) == pytest.approx(2.0, abs=0.2)  # moving with the ship


def test_hands_back_at_once_when_the_pilot_takes_over_mid_approach(sitl, tmp_path):
    w = start_watch(SPEEDUP)
    fly, log, _ = _start(w, tmp_path, ship_speed=2.0)

    def closer():
        n, e, _ = w.rel_truth(w.tel.latest[("vehicle", "truth")])
        return math.hypot(n, e) < 8.0
    assert watch_until(w, SPEEDUP, closer, 60.0, fly), fly.output()
    t_switch = w.boot_s()
    w.link.command_long(w.ses.sysid, 176, (1, 17))  # MAV_CMD_DO_SET_MODE BRAKE: the "pilot"
    watch_until(w, SPEEDUP, lambda: fly.proc.poll() is not None, 10.0, fly)
    rc = fly.wait(20)
    assert rc == 3, fly.output()
    steps = _records(log, "step")
    assert steps[-1]["t"] <= t_switch + 0.4, (steps[-1]["t"], t_switch)  # no commanding after the switch
    ev = [e for e in _records(log, "event") if e["what"] == "hand-back"]
    assert ev and "BRAKE" in ev[0]["reason"]
    sim_wait(w, 3.0, SPEEDUP)
    assert w.tel.st("vehicle").custom_mode == 17  # coopland left the pilot's mode alone


class PausableProxy:
    """Loopback TCP proxy in front of SITL's FLY_PORT that can drop everything both ways for a
    while: the radio link cut, the TCP connection kept."""

    def __init__(self, target_port: int):
        self.srv = socket.socket()
        self.srv.bind(("127.0.0.1", 0))
        self.srv.listen(1)
        self.port = self.srv.getsockname()[1]
        self.target = target_port
        self.paused_until = 0.0
        self.dropped = 0
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def pause(self, seconds: float) -> None:
        self.paused_until = time.monotonic() + seconds

    def _pipe(self, a, b):
        a.settimeout(0.1)
        while not self._stop.is_set():
            try:
                data = a.recv(65536)
            except socket.timeout:
                continue
            except OSError:
                return
            if not data:
                return
            if time.monotonic() < self.paused_until:
                self.dropped += len(data)
                continue
            try:
                b.sendall(data)
            except OSError:
                return

    def _run(self):
        self.srv.settimeout(0.2)
        while not self._stop.is_set():
            try:
                c, _ = self.srv.accept()
            except socket.timeout:
                continue
            except OSError:
                return  # closed
            s = socket.create_connection(("127.0.0.1", self.target))
            for a, b in ((c, s), (s, c)):
                threading.Thread(target=self._pipe, args=(a, b), daemon=True).start()

    def close(self):
        self._stop.set()
        self.srv.close()


def test_link_cut_for_two_seconds_mid_descent_aborts_climbs_and_never_descends_blind(sitl, tmp_path):
    w = start_watch(SPEEDUP)
    proxy = PausableProxy(FLY_PORT)
    try:
        fly, log, _ = _start(w, tmp_path, ship_speed=2.0, url=f"tcp:127.0.0.1:{proxy.port}")

        def mid_descent():
            n, e, up = w.rel_truth(w.tel.latest[("vehicle", "truth")])
            return math.hypot(n, e) < 1.0 and up < 3.0
        assert watch_until(w, SPEEDUP, mid_descent, 60.0, fly), fly.output()
        tr = w.tel.latest[("vehicle", "truth")]
        h_cut, v0 = w.rel_truth(tr)[2], max(tr[6], 0.0)  # height (m) and descent rate (m/s) at the cut
        proxy.pause(2.0 / SPEEDUP)  # 2 s of simulated time
        heights = []
        t_end = time.monotonic() + 2.0 / SPEEDUP
        while time.monotonic() < t_end:
            sim_wait(w, 0.05, SPEEDUP)
            heights.append(w.rel_truth(w.tel.latest[("vehicle", "truth")])[2])
        assert proxy.dropped > 0
        # the autopilot carries out the last setpoint for GUID_TIMEOUT (0.5 s) and then holds its
        # altitude, braking the climb rate at WPNAV_ACCEL_Z (1 m/s^2): that much height (plus a
        # 0.1 s step and 0.1 m) may go, and no touchdown while blind
        loss = v0 * 0.6 + v0 ** 2 / 2.0 + 0.1
        assert min(heights) >= h_cut - loss and w.touchdown is None, (h_cut, v0, min(heights))
        watch_until(w, SPEEDUP, lambda: fly.proc.poll() is not None, 150.0, fly)
        rc = fly.wait(30)
        ev = _records(log, "event")
        aborts = [e for e in ev if e["what"] == "supervisor mode: abort"]
        assert aborts, fly.output()
        assert rc in (0, 3), fly.output()
        # coopland itself never commanded a descent on stale vehicle data
        blind = [r for r in _records(log, "step") if r["inputs"]["vehicle_age"] > 0.5]
        assert blind and all(r["setpoint"]["thrust"] >= 0.5 for r in blind)
        if rc == 0:  # retried and landed
            assert _records(log, "end")[0]["attempts"] >= 2
            assert w.touchdown is not None and w.touchdown.err_m <= 0.3 and w.touchdown.vz >= -0.5
    finally:
        proxy.close()
