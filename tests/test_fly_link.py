"""`coopland fly` plumbing against the scripted MAVLink peer (tests/mavlink_peer.py): setpoint
encoding on the wire, hand-back on a mode change, stale telemetry, reconnection, refusals,
untrusted fields. No autopilot and no SITL here; the landing itself is proven on SITL
(test_fly_sitl.py) and by benchmarks/sitl_landing.py."""
from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest

from tests.mavlink_peer import MavlinkTestPeer, mavlink
from tools.cli import main


def _fly(peer, tmp_path, *extra, max_time=12.0):
    """`coopland fly` against the peer in a thread; returns (thread, result dict, log path)."""
    log = tmp_path / "flight.jsonl"
    res = {}

    def run():
        res["rc"] = main(["fly", "--vehicle", peer.url, "--platform", "mavlink:17", "--controller", "pd",
                          "--log", str(log), "--max-time", str(max_time), "-q", *extra])

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th, res, log


def _wait(pred, timeout, what):
    t_end = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < t_end, f"timed out waiting for {what}"
        time.sleep(0.02)


def _records(log, kind):
    return [r for r in map(json.loads, log.read_text().splitlines()) if r["kind"] == kind]


def _euler_of(q):
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


@pytest.fixture
def peer():
    p = MavlinkTestPeer()
    yield p
    p.close()


def test_arducopter_mapping_thrust_is_climb_rate_and_attitude_is_frd():
    from control.quadboat.vehicle import DroneCommand
    from tools.fly.mapping import ArduCopterMapping

    m = ArduCopterMapping(speed_up=2.5, speed_dn=1.5)
    assert m.thrust(0.0) == (0.5, False)
    assert m.thrust(2.5) == (1.0, False) and m.thrust(1.25) == (0.75, False)
    assert m.thrust(-1.5) == (0.0, False) and m.thrust(-0.75) == (0.25, False)
    assert m.thrust(3.0) == (1.0, True) and m.thrust(-2.0) == (0.0, True)
    sp = m.setpoint(DroneCommand(0.1, 0.2, 0.3, -0.3), yaw_target_ned=0.7)
    roll, pitch, yaw = _euler_of(sp.q)
    # FLU theta > 0 is nose down = FRD pitch < 0; the yaw rate changes sign (CCW up vs CW down)
    assert roll == pytest.approx(0.1) and pitch == pytest.approx(-0.2) and yaw == pytest.approx(0.7)
    assert sp.yaw_rate == pytest.approx(-0.3) and sp.type_mask == 0 and sp.thrust == pytest.approx(0.4)


def test_setpoints_on_the_wire_match_the_commands_and_the_autopilot_limits(peer, tmp_path):
    peer.params["WPNAV_SPEED_DN"] = 100.0  # 1 m/s: the mapping must read it from the autopilot
    th, res, log = _fly(peer, tmp_path, max_time=4.0)
    th.join(timeout=60)
    assert res.get("rc") == 4, res  # not landed (the peer's drone never moves): timeout, handed back
    steps = _records(log, "step")
    sps = peer.setpoints()
    assert len(sps) >= 20
    meta = _records(log, "meta")[0]
    assert meta["params"]["WPNAV_SPEED_DN"] == 100.0 and meta["params"]["GUID_TIMEOUT"] == 0.5
    assert peer.params["GUID_TIMEOUT"] == 3.0  # restored after the flight
    # every setpoint: a unit quaternion, all body rates given, thrust in [0, 1]
    for _, m in sps:
        assert abs(np.linalg.norm(m.q) - 1.0) < 1e-6 and m.type_mask == 0 and 0.0 <= m.thrust <= 1.0
    # the logged command and the logged setpoint agree (climb-rate thrust with WPNAV 2.5 / 1.0 m/s)
    for r in steps:
        if r["cmd"] is None or r["setpoint"] is None or r["cmd"][4]:
            continue
        phi, theta, psidot, vz, _ = r["cmd"]
        roll, pitch, _ = _euler_of(r["setpoint"]["q"])
        assert roll == pytest.approx(phi, abs=1e-9) and pitch == pytest.approx(-theta, abs=1e-9)
        want = 0.5 + 0.5 * vz / 2.5 if vz >= 0 else 0.5 + 0.5 * vz / 1.0
        assert r["setpoint"]["thrust"] == pytest.approx(min(max(want, 0.0), 1.0))
    # the last one sent equals the last one the peer received
    last = steps[-1]["setpoint"]
    assert list(sps[-1][1].q) == pytest.approx(last["q"], abs=1e-6)


def test_mode_change_hands_back_at_once_and_nothing_more_is_sent(peer, tmp_path):
    th, res, log = _fly(peer, tmp_path, max_time=30.0)
    _wait(lambda: len(peer.setpoints()) > 15, 60, "setpoints")
    t_switch = time.monotonic()
    peer.custom_mode = 5  # LOITER: the pilot took over
    th.join(timeout=30)
    assert res.get("rc") == 3, res
    late = peer.setpoints(since=t_switch + 0.35)  # next 10 Hz heartbeat + one control period + slack
    assert late == [], f"{len(late)} setpoints after the pilot took over"
    modes = [m for t, m in peer.of_type("COMMAND_LONG") if m.command == mavlink.MAV_CMD_DO_SET_MODE and t >= t_switch]
    assert modes == [], "coopland changed the mode after the pilot took over"
    ev = [e for e in _records(log, "event") if e["what"] == "hand-back"]
    assert ev and "LOITER" in ev[0]["reason"]
    assert _records(log, "end")[0]["result"] == "handed_back"


def test_stale_vehicle_telemetry_aborts_and_never_descends_on_it(peer, tmp_path):
    th, res, log = _fly(peer, tmp_path, max_time=8.0)
    _wait(lambda: len(peer.setpoints()) > 15, 60, "setpoints")
    peer.vehicle_silent = True
    t_silent = time.monotonic()
    time.sleep(1.2)
    peer.vehicle_silent = False
    th.join(timeout=60)
    ev = _records(log, "event")
    aborts = [e for e in ev if e["what"] == "supervisor mode: abort"]
    assert aborts and "vehicle telemetry" in aborts[0]["reason"], [e["reason"] for e in ev if "reason" in e]
    # from 0.6 s into the outage (0.5 s limit + one control period) every setpoint climbs or holds
    stale = [m for t, m in peer.setpoints() if t_silent + 0.6 <= t <= t_silent + 1.2]
    assert stale and all(m.thrust >= 0.5 for m in stale)


def test_reconnects_and_asks_for_its_streams_again(peer, tmp_path):
    th, res, log = _fly(peer, tmp_path, max_time=8.0)
    _wait(lambda: len(peer.setpoints()) > 10, 60, "setpoints")
    n_intervals = sum(1 for _, m in peer.of_type("COMMAND_LONG") if m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)
    peer.drop_connection()
    t_drop = time.monotonic()
    _wait(lambda: peer.connections >= 2, 10, "reconnection")
    _wait(lambda: len(peer.setpoints(since=t_drop + 0.1)) > 5, 10, "setpoints after reconnecting")
    th.join(timeout=60)
    again = sum(1 for _, m in peer.of_type("COMMAND_LONG") if m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert again >= 2 * n_intervals
    end = _records(log, "end")[0]
    assert end["counts"]["link"]["reconnects"] >= 1 and end["counts"]["link"]["link_lost"] >= 1


def test_refuses_a_vehicle_not_in_guided_naming_the_mode(peer, tmp_path, capsys):
    peer.custom_mode = 5
    rc = main(["fly", "--vehicle", peer.url, "--platform", "mavlink:17", "--controller", "pd", "-q"])
    assert rc == 2
    assert "LOITER, not GUIDED" in capsys.readouterr().err


def test_refuses_a_vehicle_that_is_not_flying(peer, capsys):
    peer.landed_state = 1
    rc = main(["fly", "--vehicle", peer.url, "--platform", "mavlink:17", "--controller", "pd", "-q"])
    assert rc == 2
    assert "not flying" in capsys.readouterr().err


def test_bad_platform_spec_is_a_clear_error(capsys):
    assert main(["fly", "--vehicle", "tcp:127.0.0.1:9", "--platform", "mavlink:x"]) == 2
    assert "SYSID must be an integer" in capsys.readouterr().err
    assert main(["fly", "--vehicle", "tcp:127.0.0.1:9", "--platform", "live:rover"]) == 2
    assert "coopland live" in capsys.readouterr().err


def test_unreachable_vehicle_is_a_clear_error(capsys):
    s = __import__("socket").socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there
    assert main(["fly", "--vehicle", f"tcp:127.0.0.1:{port}", "--platform", "mavlink:17"]) == 2
    assert f"tcp:127.0.0.1:{port}" in capsys.readouterr().err


def test_nan_attitude_is_refused_and_counted_not_flown_on(peer, tmp_path):
    th, res, log = _fly(peer, tmp_path, max_time=4.0)
    _wait(lambda: len(peer.setpoints()) > 10, 60, "setpoints")
    peer.nan_attitude = True
    time.sleep(0.5)
    peer.nan_attitude = False
    th.join(timeout=60)
    end = _records(log, "end")[0]
    refused = end["counts"]["telemetry_refused"]
    assert refused.get("vehicle/ATTITUDE/non-finite angle or rate", 0) >= 10, refused
    for r in _records(log, "step"):
        assert all(math.isfinite(v) for v in r["x_h"]) and all(math.isfinite(v) for v in r["setpoint"]["q"])


def test_flight_log_makes_the_landing_report(peer, tmp_path, capsys):
    th, res, log = _fly(peer, tmp_path, max_time=3.0)
    th.join(timeout=60)
    out = tmp_path / "rep"
    assert main(["report", str(log), "-o", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["result"] == "timeout" and s["steps"] == len(_records(log, "step")) and s["controller"] == "pd"
    assert s["traces"].startswith("estimate") and (out / "index.html").stat().st_size > 10000
    # the flight's own page: titled by coopland fly, times from the engaged event (no warm-up shift)
    html = (out / "index.html").read_text()
    engaged = next(e for e in _records(log, "event") if e["what"] == "engaged")
    assert s["t_engaged"] == engaged["t"] and "<h1>Landing flight: coopland fly, arducopter" in html
    assert "Landing simulation" not in html and "<th class='l'>outcome</th><td>timeout: no landing" in html
    t0 = _records(log, "step")[0]["t"] - engaged["t"]
    assert 0 < t0 < 0.5 and f'replay-data\'>{{"t":[{round(t0, 2)},' in html
    assert "flight: timeout" in capsys.readouterr().out
    assert main(["report", str(log), "--truth", "1", "2", "3", "-o", str(out)]) == 2
    assert "flight log" in capsys.readouterr().err


def test_takeoff_refuses_without_a_gps_fix_naming_the_reasons(peer, capsys):
    peer.landed_state, peer.armed, peer.gps_fix = 1, False, 1
    rc = main(["fly", "--vehicle", peer.url, "--platform", "mavlink:17", "--controller", "pd", "--takeoff", "10", "-q"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "not arming" in err and "GPS has no 3-D fix" in err and "no SYS_STATUS received" in err
    assert not peer.armed and not [m for _, m in peer.of_type("COMMAND_LONG")
                                   if m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]


def test_px4_mapping_is_a_collective_thrust_around_hover():
    from control.quadboat.vehicle import DroneCommand
    from tools.fly.mapping import RATES_IGNORE, Px4Mapping

    m = Px4Mapping(hover_thrust=0.45, thrust_gain=0.1)
    sp = m.setpoint(DroneCommand(0.0, 0.1, 0.0, -0.5), yaw_target_ned=0.2, vz_meas=0.0)
    assert sp.type_mask == RATES_IGNORE and sp.thrust == pytest.approx(0.4)
    assert _euler_of(sp.q)[1] == pytest.approx(-0.1) and _euler_of(sp.q)[2] == pytest.approx(0.2)
    assert m.thrust(20.0, 0.0) == (0.95, True)  # clipped, never full throttle from a rate error
