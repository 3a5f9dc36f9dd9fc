"""coopland live against NTRIP casters: RTKLIB's str2str (ntripc://, NTRIP 1.0 answers) and
a chunked NTRIP 2.0 caster; credentials, GGA upstream, 401, unknown mount, not a caster.
Only loopback addresses; every process is stopped by its PID."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gnss.rtk import RtkOptions
from live_helpers import (ROOT, STR17, STR17_ECEF, STR24, ChunkedCaster, Feeder, assert_same,
                          caster, excerpt, free_port, need, tcp_server)
from tools.live import LiveSession
from tools.live.pacing import ReplayClock

SECRET = "pa55-w0rd"


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    from conftest import shared_file

    d = tmp_path_factory.mktemp("ntrip")
    return (excerpt(shared_file(STR24), 60, d / "r.rtcm3"),
            excerpt(shared_file(STR17), 60, d / "b.rtcm3"))


def _run(session, feeders, n_max, timeout=4.0):
    session.start()
    time.sleep(0.3)
    for f in feeders:
        f.start()
    out = []
    for sol in session.solutions(timeout=timeout):
        out.append(sol)
        if len(out) >= n_max:
            break
    return out


def test_str2str_caster_ntrip1_credentials_and_gga_upstream(logs, caplog, tmp_path):
    need("str2str")
    rx, bx = logs
    clock = ReplayClock(10, 2)
    fr, fb = Feeder(rx, 10, clock, port=free_port()), Feeder(bx, 10, clock, port=free_port())
    pr, pb = free_port(), free_port()
    procs = [caster(fr.port, pr, "ROVER", "alice", SECRET, relay_back=True),
             caster(fb.port, pb, "BASE")]
    caplog.set_level(logging.INFO, logger="coopland.live")
    pos = tmp_path / "o.pos"
    s = LiveSession(f"ntrip://alice:{SECRET}@127.0.0.1:{pr}/ROVER?gga=1",
                    f"ntrip://127.0.0.1:{pb}/BASE", RtkOptions(base_pos=STR17_ECEF),
                    outputs=[f"file:{pos}"])
    try:
        fr.wait_clients(1)
        fb.wait_clients(1)
        sols = _run(s, [fr, fb], 60)
        line = s.status().line()
        versions = [r.source.version_used for r in s._readers.values()]
        gga_sent = s._readers["rover"].source.gga_sent
    finally:
        s.close()
        fr.close()
        fb.close()
        for p in procs:
            p.stop()
    assert len(sols) >= 50 and sum(x.status == 1 for x in sols) >= 30
    assert versions == [1, 1]   # asked in 2.0, str2str answers ICY 200 OK (1.0)
    # GGA went up to the caster, which relays it back to its source (str2str -b 1)
    ggas = [ln for ln in fr.received.decode("ascii", "replace").split("\r\n")
            if ln.startswith("$GPGGA,")]
    assert gga_sent >= 3 and len(ggas) >= 3
    for g in ggas[:3]:
        body, cs = g[1:].split("*")
        x = 0
        for ch in body.encode():
            x ^= ch
        assert f"{x:02X}" == cs and ",3518." in g   # the rover's latitude (-35.3 deg)
    text = caplog.text + line + pos.read_text()
    assert SECRET not in text and "alice:***@127.0.0.1" in pos.read_text()


def test_ntrip2_chunked_caster_gives_the_file_replay_answers(logs):
    rx, bx = logs
    ref = LiveSession(f"file:{rx}?speed=max", f"file:{bx}?speed=max",
                      RtkOptions(base_pos=STR17_ECEF), nav=[rx, bx])
    with ref:
        want = list(ref)
    cr, cb = ChunkedCaster("ROVER", "bob", SECRET), ChunkedCaster("BASE", seed=6)
    clock = ReplayClock(20, 2)
    fr = Feeder(rx, 20, clock, write=cr.send)
    fb = Feeder(bx, 20, clock, write=cb.send)
    cr.start()
    cb.start()
    s = LiveSession(f"ntrip://bob:{SECRET}@127.0.0.1:{cr.port}/ROVER?v=2",
                    f"ntrip://127.0.0.1:{cb.port}/BASE", RtkOptions(base_pos=STR17_ECEF),
                    nav=[rx, bx], base_wait_s=2.0)
    try:
        s.start()
        end = time.monotonic() + 10
        while (not cr.clients or not cb.clients) and time.monotonic() < end:
            time.sleep(0.05)
        fr.start()
        fb.start()
        got = []
        for sol in s.solutions(timeout=4.0):
            got.append(sol)
            if len(got) == len(want):
                break
        versions = [r.source.version_used for r in s._readers.values()]
    finally:
        s.close()
        fr.close()
        fb.close()
        cr.close()
        cb.close()
    assert versions == [2, 2]
    assert_same(got, [w.solution for w in want])


def _fatal(spec: str, timeout: float = 20.0) -> str:
    s = LiveSession(spec, None)
    s.start()
    assert s.wait(timeout), "a fatal NTRIP error must end the session, not retry"
    s.close()
    return s.error


def test_ntrip_errors_are_one_clear_line(logs):
    need("str2str")
    rx, _ = logs
    fr = Feeder(rx, 10, ReplayClock(10, 1), port=free_port())
    pc, pt = free_port(), free_port()
    procs = [caster(fr.port, pc, "ROVER", "alice", SECRET), tcp_server(fr.port, pt)]
    c2 = ChunkedCaster("ROVER", "bob", SECRET)
    c2.start()
    fr.wait_clients(2)
    fr.start()   # the raw TCP server streams RTCM at once
    try:
        e = _fatal(f"ntrip://alice:wrong-{SECRET}@127.0.0.1:{pc}/ROVER")
        assert "401" in e and "user 'alice'" in e and SECRET not in e
        e = _fatal(f"ntrip://127.0.0.1:{pc}/ROVER")   # no credentials at all: say so
        assert "401" in e and "none given" in e and "password" not in e
        e = _fatal(f"ntrip://bob:wrong@127.0.0.1:{c2.port}/ROVER?v=2")
        assert "401" in e and "wrong" not in e.replace("wrong-", "")
        e = _fatal(f"ntrip://alice:{SECRET}@127.0.0.1:{pc}/NOPE")
        assert "'NOPE' is not on this caster" in e and "lists: ROVER" in e and SECRET not in e
        e = _fatal(f"ntrip://bob:{SECRET}@127.0.0.1:{c2.port}/NOPE?v=2")  # 404, sourcetable
        assert "'NOPE' is not on this caster" in e and "lists: ROVER" in e
        e = _fatal(f"ntrip://u:{SECRET}@127.0.0.1:{pt}/ROVER")  # a raw RTCM server
        assert "not an NTRIP caster" in e and SECRET not in e and "u:***@" in e
        for text in (e,):
            assert "\n" not in text
    finally:
        c2.close()
        fr.close()
        for p in procs:
            p.stop()


def test_cli_ntrip_error_exit_2_without_the_password(logs):
    need("str2str")
    rx, _ = logs
    fr = Feeder(rx, 10, ReplayClock(10, 1), port=free_port())
    pc = free_port()
    p = caster(fr.port, pc, "ROVER", "alice", SECRET)
    try:
        r = subprocess.run([sys.executable, "-m", "tools.cli", "live", "--rover",
                            f"ntrip://alice:bad{SECRET}@127.0.0.1:{pc}/ROVER", "--quiet"],
                           cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT),
                           capture_output=True, text=True, timeout=60)
    finally:
        fr.close()
        p.stop()
    assert r.returncode == 2
    assert "error: " in r.stderr and "401" in r.stderr and SECRET not in r.stderr
    assert "Traceback" not in r.stderr
    # the summary of a session that solved nothing has no latency to give, not "nan ms"
    assert "0 epochs (none solved); no latency" in r.stderr and "nan" not in r.stderr


def _without_ephemerides_with_gga(src, out):
    """``src`` (RTCM3) without its ephemeris messages, an NMEA GGA of the receiver after each
    frame: a rover receiver that outputs observations and its own NMEA, not navigation data."""
    from gnss.io.framing import Framer
    from gnss.solution.model import Q_SINGLE, Solution
    from gnss.solution.output import nmea_gga
    from tools.make_sample import BASE_ECEF, T0

    gga = nmea_gga(Solution(time=T0, status=Q_SINGLE, pos=np.asarray(BASE_ECEF) + 30.0, ns=9)).encode() + b"\r\n"
    fr = Framer()
    keep = bytearray()
    for f in fr.feed(src.read_bytes()) + fr.finish():
        if f.kind == "RTCM3" and ((f.data[3] << 4) | (f.data[4] >> 4)) in (1019, 1020, 1042, 1044, 1045, 1046):
            continue
        keep += f.data + gga
    out.write_bytes(bytes(keep))
    return out


def test_network_caster_that_waits_for_a_gga_gets_the_rover_receivers_own(tmp_path, caplog):
    """A VRS caster sends nothing before the client's GGA. A rover stream without ephemerides
    has no solution of ours before the base stream brings them: our GGA never came, nor the
    base, and every epoch stayed unsolved. The rover receiver's own GGA starts it."""
    data = Path(ROOT) / "data"
    rover = _without_ephemerides_with_gga(data / "sample_rover.rtcm3", tmp_path / "r.rtcm3")
    cb = ChunkedCaster("VRS", need_gga=True)
    clock = ReplayClock(10, 1)
    fb = Feeder(data / "sample_base.rtcm3", 10, clock, write=cb.send)
    cb.start()
    s = LiveSession(f"file:{rover}?speed=10", f"ntrip://127.0.0.1:{cb.port}/VRS?v=2&gga=1",
                    RtkOptions())
    try:
        s.start()
        end = time.monotonic() + 10
        while not cb.clients and time.monotonic() < end:
            time.sleep(0.05)
        fb.start()
        got = []
        for sol in s.solutions(timeout=4.0):
            got.append(sol)
            if len(got) >= 60:
                break
    finally:
        s.close()
        fb.close()
        cb.close()
    assert cb.ggas and cb.ggas[0].startswith("$GPGGA,") and ",1,09," in cb.ggas[0], cb.ggas
    assert sum(g.status_name == "fix" for g in got) >= 15, [g.status_name for g in got]
