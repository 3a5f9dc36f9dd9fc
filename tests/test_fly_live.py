"""`coopland fly --platform live:SPEC`: the platform through `coopland live`'s moving-baseline JSON
stream (tools.fly.live_platform). The records are written here in coopland live's own format
(tools.live.outputs.solution_record's fields) and sent over loopback UDP, beside the scripted
MAVLink peer of tests/mavlink_peer.py as the vehicle. No GNSS receiver and no autopilot: this
checks the plumbing (record parsing, time alignment, heights, the platform's first state, what
is refused and counted), not a landing."""
from __future__ import annotations

import json
import math
import socket
import threading
import time

import numpy as np
import pytest

from tests.mavlink_peer import MavlinkTestPeer
from tools.cli import main
from tools.fly.live_platform import read_record
from tools.fly.platform import parse_platform

TOW0 = 345600.0  # GPST seconds of week at the peer's start (any value: the runtime aligns it)


def _rec(tow, q=1, enu=(1.0, 2.0, 3.0), sd=(0.01, 0.01, 0.02), week=2300):
    return json.dumps({"time": "x", "week": week, "tow": tow, "status": "fix", "q": q, "ns": 14, "sats": [],
                       "ratio": 9.0, "age_s": 0.1, "latency_ms": 20.0, "base_late": False, "ecef": None,
                       "llh": None, "enu": None if enu is None else list(enu),
                       "sd_enu": None if sd is None else list(sd), "heading_deg": None}).encode()


def test_only_fixed_finite_baselines_are_taken_and_the_rest_named():
    t, q, enu, sd = read_record(_rec(100.5))
    assert t == 2300 * 604800.0 + 100.5 and q == 1
    assert enu.tolist() == [1.0, 2.0, 3.0] and sd.tolist() == [0.01, 0.01, 0.02]
    assert read_record(_rec(100.5, q=2)) == "float solution (not fused)"
    assert read_record(_rec(100.5, q=5)) == "single solution (not fused)"
    assert "without a baseline" in read_record(_rec(100.5, enu=None))
    assert read_record(_rec(100.5, enu=(1.0, float("nan"), 0.0))) == "non-finite baseline or sigma"
    assert "out of range" in read_record(_rec(100.5, sd=(0.01, -1.0, 0.0)))
    assert "time out of range" in read_record(_rec(604800.0))
    assert read_record(b"{not json").startswith("not JSON")
    assert read_record(b"[1, 2]") == "not a JSON object"
    assert read_record(json.dumps({"week": 1, "tow": 2}).encode()) == "no field 'q'"


def test_live_platform_specs():
    s = parse_platform("live:udp://127.0.0.1:5600")
    assert s.kind == "live" and s.rest == "udp://127.0.0.1:5600" and not s.commandable
    with pytest.raises(ValueError, match="coopland live"):
        parse_platform("live:rover")
    with pytest.raises(ValueError, match="cannot carry"):
        parse_platform("live:file:rover.json")


def test_live_needs_the_wall_clock(capsys):
    assert main(["fly", "--vehicle", "tcp:127.0.0.1:9", "--platform", "live:udp://127.0.0.1:5600",
                 "--clock", "autopilot"]) == 2
    assert "--clock wall" in capsys.readouterr().err


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_moving_baseline_stream_becomes_the_platform_state(tmp_path):
    """The peer's drone hovers at N -12, E 8, U 10 m from where its platform started, and the
    platform sails north at 2 m/s: coopland live's baseline (drone minus platform, ENU) is
    (8, -12 - 2 tau, 10 - 0.3) with a 0.3 m antenna offset taken out by --landed-height. The
    estimate must follow it, with the platform's velocity (0, 2) found from the baselines alone;
    float and corrupted records are counted and never used."""
    peer = MavlinkTestPeer()
    port = _free_udp_port()
    stop = threading.Event()
    sent = {"fix": 0, "float": 0, "nan": 0}

    def live():
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        k = 0
        try:
            while not stop.is_set() and k < 2000:
                tau = time.monotonic() - peer.t0
                b = (8.0, -12.0 - peer.platform_speed * tau, 10.0 + 0.3)
                if k % 10 == 3:
                    s.sendto(_rec(TOW0 + tau, q=2, enu=(b[0] + 3, b[1], b[2])) + b"\n", ("127.0.0.1", port))
                    sent["float"] += 1
                elif k % 10 == 7:
                    s.sendto(_rec(TOW0 + tau, enu=(float("nan"), 0.0, 0.0)) + b"\n", ("127.0.0.1", port))
                    sent["nan"] += 1
                else:
                    s.sendto(_rec(TOW0 + tau, enu=b) + b"\n", ("127.0.0.1", port))
                    sent["fix"] += 1
                k += 1
                time.sleep(0.1)
        finally:
            s.close()

    th = threading.Thread(target=live, daemon=True)
    th.start()
    log = tmp_path / "flight.jsonl"
    try:
        rc = main(["fly", "--vehicle", peer.url, "--platform", f"live:udp://127.0.0.1:{port}", "--controller", "pd",
                   "--landed-height", "0.3", "--log", str(log), "--max-time", "4", "-q"])
    finally:
        stop.set()
        th.join(timeout=5)
        peer.close()
    assert rc == 4  # the peer's drone never moves: not landed, handed back at --max-time
    recs = [json.loads(x) for x in log.read_text().splitlines()]
    meta = next(r for r in recs if r["kind"] == "meta")
    assert meta["platform"] == f"live:udp://127.0.0.1:{port}" and meta["predicted"] is True
    steps = [r for r in recs if r["kind"] == "step"]
    assert len(steps) >= 30
    for r in steps[10:]:
        tau = r["t"] - peer.t0
        want = np.array([8.0, -12.0 - peer.platform_speed * tau, 10.0])
        assert np.abs(np.array(r["est"]["rel"]) - want).max() < 0.3, (tau, r["est"]["rel"])
        assert np.abs(np.array(r["est"]["boat_vel"][:2]) - [0.0, 2.0]).max() < 0.3, r["est"]["boat_vel"]
        assert r["inputs"]["platform_age"] < 0.5
    counts = next(r for r in recs if r["kind"] == "end")["counts"]["platform"]
    assert counts["float solution (not fused)"] >= 3 and counts["non-finite baseline or sigma"] >= 3
    assert counts["baselines"] >= 20
    assert counts["baselines"] + counts["float solution (not fused)"] + counts["non-finite baseline or sigma"] \
        <= sum(sent.values())
