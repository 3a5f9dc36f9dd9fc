"""coopland live on a u-blox base stream that carries the receiver's UBX RXM-RAWX *and* the
RTCM3 MSM7 it sends (issue 18's trap, simulated by gnss.sim.ublox_logs): one observation
source is used (RAWX, as coopland post picks it), the other's epochs are dropped and counted,
and the status reports both; replayed from a file and through a TCP server."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from gnss.io.framing import UBX, Framer
from gnss.io.reader import read_log
from gnss.rtk import RtkOptions, post_process
from gnss.sim.ublox_logs import write_ublox_pair
from live_helpers import ROOT, Feeder, assert_same, free_port
from tools.live import LiveSession
from tools.live.pacing import ReplayClock

DAMAGED = (60, 61, 150)  # base epochs whose RAWX frame is corrupted: only the MSM7 is left
MSM = "RTCM MSM station 0"


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("ublox-live")
    p = write_ublox_pair(d, "static", seconds=240)
    data = bytearray(p.base.read_bytes())
    rawx = [f for f in Framer().feed(bytes(data)) if f.kind == UBX and f.data[2:4] == b"\x02\x15"]
    assert len(rawx) == 240
    for k in DAMAGED:
        data[rawx[k].offset + 20] ^= 0xFF  # checksum fails: the frame is rejected
    base = d / "base-damaged.ubx"
    base.write_bytes(bytes(data))
    opts = RtkOptions(systems="GR")
    r, b = read_log(p.rover), read_log(base)
    r.nav.merge(read_log(p.nav).nav)
    assert b.source.name == "UBX RXM-RAWX" and len(b.epochs) == 237
    post = post_process(r, b, opts)
    return p, base, opts.with_(base_pos=b.station_ecef), post


def test_file_replay_uses_rawx_only_and_equals_post(pair):
    """At speed=max the session equals coopland post epoch for epoch: at the three epochs
    without RAWX the base's MSM7 epoch is not taken (its phases have other integer offsets
    and its Doppler the wrong sign), so those rover epochs use the previous RAWX epoch, as
    in post."""
    p, base, opts, post = pair
    s = LiveSession(f"file:{p.rover}?speed=max", f"file:{base}?speed=max", opts, nav=[p.nav])
    with s:
        live = list(s)
    assert not s.error
    assert_same(live, post)
    assert sum(a.status == 1 for a in live) >= 230
    for k in DAMAGED:   # matched with the previous (RAWX) base epoch: age 1 s
        assert live[k].base_time == live[k - 1].base_time and live[k].solution.age_s > 0.9
    st = {x.role: x for x in s.stream_stats()}
    assert st["base"].source == "UBX RXM-RAWX" and st["base"].epochs == 237
    assert st["base"].dropped == {MSM: 240}
    assert st["rover"].source == "UBX RXM-RAWX" and st["rover"].dropped == {}
    assert st["base"].rejected_bytes > 0
    line = s.status().line()
    assert f"base 198kB [UBX RXM-RAWX; not used: {MSM} 240 epochs]" in line


def test_tcp_server_replay_uses_rawx_only(pair):
    """The same streams through TCP servers at 20x real time: the base source is RAWX from
    the first epoch, every MSM7 epoch is dropped, and the solutions equal post's except
    rover epochs whose base epoch really came late."""
    p, base, opts, post = pair
    clock = ReplayClock(20, 2)
    fr = Feeder(p.rover, 20, clock, port=free_port())
    fb = Feeder(base, 20, clock, port=free_port())
    s = LiveSession(f"tcp://127.0.0.1:{fr.port}", f"tcp://127.0.0.1:{fb.port}", opts,
                    nav=[p.nav])
    try:
        s.start()
        fr.wait_clients(1)
        fb.wait_clients(1)
        fr.start()
        fb.start()
        live = []
        for sol in s.solutions(timeout=4.0):
            live.append(sol)
            if len(live) == len(post):
                break
        end = time.monotonic() + 5.0  # the last burst's MSM7 is decoded after the solve
        while time.monotonic() < end and s.stream_stats()[1].dropped.get(MSM, 0) < 240:
            time.sleep(0.05)
        st = {x.role: x for x in s.stream_stats()}
    finally:
        s.close()
        fr.close()
        fb.close()
    assert len(live) == len(post)
    late = {i for i, a in enumerate(live) if a.base_late}
    assert len(late) <= 5
    assert_same(live, post, skip=late)
    assert st["base"].source == "UBX RXM-RAWX" and st["base"].dropped == {MSM: 240}


def test_cli_json_status_names_the_sources(pair, tmp_path):
    """--json: the status and the final summary on stderr are JSON objects, one a line
    (log messages included), with each stream's source and the epochs left out."""
    p, base, opts, _ = pair
    out = tmp_path / "o.pos"
    r = subprocess.run([sys.executable, "-m", "tools.cli", "live", "--rover",
                        f"file:{p.rover}?speed=max", "--base", f"file:{base}?speed=max",
                        "--systems", "G,R", "--nav", str(p.nav), "--json", "--out",
                        f"file:{out}"], cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    objs = [json.loads(ln) for ln in r.stderr.splitlines() if ln.strip()]
    summary = objs[-1]
    assert summary["summary"] and summary["epochs"] == 240
    base_st = next(x for x in summary["streams"] if x["role"] == "base")
    assert base_st["source"] == "UBX RXM-RAWX" and base_st["dropped_epochs"] == {MSM: 240}
    assert any(o.get("log") == "info" and "connected" in o["message"] for o in objs)
    assert len([ln for ln in out.read_text().splitlines() if not ln.startswith("%")]) == 240


def test_code_only_epochs_pass_the_selector():
    """A stream without carrier phases (single point positioning from a code-only receiver)
    is not swallowed while the selector waits for phases."""
    from gnss.io.sources import SourceSelector
    from gnss.obs import Epoch, SatObs, SignalObs
    from gnss.time import GPSTime

    sel = SourceSelector()
    for k in range(3):
        ep = Epoch(GPSTime(2000, float(k)), source="RTCM MSM4", station_id=1)
        ep.sats["G01"] = SatObs("G01", {"1C": SignalObs("1C", pr=2.1e7)})
        assert sel.feed(ep) is ep
    assert sel.source is None and sel.dropped == {}


def test_idle_gc_same_solutions_and_gc_restored(pair):
    """idle_gc (what coopland live runs with): the same solutions, automatic collection off
    while the session runs and back on (nothing left frozen) after it."""
    import gc

    p, base, opts, post = pair
    seen = []
    s = LiveSession(f"file:{p.rover}?speed=max", f"file:{base}?speed=max", opts, nav=[p.nav],
                    idle_gc=True, on_solution=lambda sol: seen.append(gc.isenabled()))
    assert gc.isenabled()
    with s:
        live = list(s)
    assert not s.error
    assert_same(live, post)
    assert seen and not any(seen)
    assert gc.isenabled() and gc.get_freeze_count() == 0
