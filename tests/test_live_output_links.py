"""Outputs of `coopland live` whose peer is away or stops reading never hold the session:
a TCP peer behind a firewall that drops packets (a listener whose backlog is full: connection
attempts hang), a TCP peer that comes later (it gets the header, then whole lines), a serial
port whose reader stopped (the tty buffer fills). Lines that cannot go are dropped whole,
counted and said once, not a part of a line and not a warning per epoch. Real sockets and a
real pty on this machine; the bundled sample pair replayed."""

from __future__ import annotations

import json
import logging
import os
import select
import socket
import statistics
import threading
import time

from conftest import ROOT
from live_helpers import excerpt, free_port
from tools.live import LiveSession

SAMPLE = ROOT / "data"


def _pair(tmp_path, seconds: float):
    return (excerpt(SAMPLE / "sample_rover.rtcm3", seconds, tmp_path / "r.rtcm3"),
            excerpt(SAMPLE / "sample_base.rtcm3", seconds, tmp_path / "b.rtcm3"))


def _run(rover, base, outputs, speed: str = "10"):
    s = LiveSession(f"file:{rover}?speed={speed}", f"file:{base}?speed={speed}", outputs=outputs)
    st = s.run()
    return s, st


def _pos_lines(path):
    return [ln for ln in open(path) if not ln.startswith("%")]


def test_tcp_output_to_a_peer_that_never_answers_does_not_hold_the_session(tmp_path, caplog):
    """Before: each connection attempt blocked the engine for 1 s, once a second, and the
    latency grew to tens of seconds (p50 47 s over the sample at 10x). Now the attempt is
    non-blocking: every epoch still goes out to the file at its usual latency."""
    rover, base = _pair(tmp_path, 40)
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(0)
    port = srv.getsockname()[1]
    filler = socket.create_connection(("127.0.0.1", port))   # the backlog is full: SYNs are dropped
    try:
        with caplog.at_level(logging.INFO, logger="coopland.live"):
            s, st = _run(rover, base, [f"tcp://127.0.0.1:{port}", f"file:{tmp_path}/a.pos"])
    finally:
        filler.close()
        srv.close()
    n = st.epochs
    assert n >= 35 and len(_pos_lines(tmp_path / "a.pos")) == n
    assert statistics.median(s.latencies_s()) < 0.5, statistics.median(s.latencies_s())
    assert st.counts.get("output_errors", 0) == 0
    assert f"output tcp://127.0.0.1:{port}: {n} of {n} lines dropped (peer away or not reading)" \
        in caplog.text, caplog.text


def test_tcp_output_peer_that_comes_later_gets_the_header_then_whole_lines(tmp_path, caplog):
    rover, base = _pair(tmp_path, 60)
    port = free_port()
    got = bytearray()

    def listen_later():
        time.sleep(1.5)   # 15 epochs at 10x while nobody listens: refused, dropped
        with socket.create_server(("127.0.0.1", port)) as srv:
            srv.settimeout(30)
            c, _ = srv.accept()
            with c:
                c.settimeout(30)
                while chunk := c.recv(65536):
                    got.extend(chunk)

    t = threading.Thread(target=listen_later, daemon=True)
    t.start()
    with caplog.at_level(logging.INFO, logger="coopland.live"):
        s, st = _run(rover, base, [f"tcp://127.0.0.1:{port}", f"file:{tmp_path}/a.pos"])
    t.join(10)
    text = got.decode()
    assert text.startswith("% program   : coopland live"), text[:200]
    assert text.endswith("\n")
    lines = [ln for ln in text.splitlines() if not ln.startswith("%")]
    assert all(len(ln.split()) == 15 for ln in lines), lines[:3]
    mine = [ln.rstrip("\n") for ln in _pos_lines(tmp_path / "a.pos")]
    assert lines == mine[len(mine) - len(lines):]     # the last epochs, as the file has them
    dropped = st.epochs - len(lines)
    assert 5 <= dropped <= st.epochs - 20, (dropped, st.epochs)
    log = caplog.text
    assert f"output tcp://127.0.0.1:{port}: Connection refused; its lines are dropped until it is " \
           "back (retried each second)" in log
    assert log.count("Connection refused") == 1          # said once for the outage
    assert f"output tcp://127.0.0.1:{port}: connected" in log
    assert f"{dropped} of {st.epochs} lines dropped" in log


def test_serial_output_whose_reader_stalls_gets_whole_lines_and_never_holds_the_session(tmp_path, caplog):
    """The pty's reader stalls until 110 epochs are out: its buffer takes ~20 kB, then every write would
    block. Before: 0.5 s per epoch (50 s for the sample at speed=max), a warning each time,
    and a line cut in the middle by the write timeout, glued to the next. Now no write waits,
    the reader gets whole JSON lines only (the newest kept while it stalls), and the lines
    it lost are counted and said once."""
    m, sl = os.openpty()
    data = bytearray()
    s = LiveSession(f"file:{SAMPLE / 'sample_rover.rtcm3'}?speed=max",
                    f"file:{SAMPLE / 'sample_base.rtcm3'}?speed=max",
                    outputs=[f"json+serial:{os.ttyname(sl)}:115200"])

    def read_late():
        t_end = time.monotonic() + 60
        while s.status().epochs < 110 and time.monotonic() < t_end:   # stalled meanwhile
            time.sleep(0.01)
        quiet = 0
        while quiet < 30:   # until 3 s without a byte (the session ends long before)
            r = select.select([m], [], [], 0.1)[0]
            if r:
                data.extend(os.read(m, 65536))
                quiet = 0
            else:
                quiet += 1

    t = threading.Thread(target=read_late, daemon=True)
    t.start()
    try:
        with caplog.at_level(logging.INFO, logger="coopland.live"):
            st = s.run()
        t.join(30)
    finally:
        os.close(m)
        os.close(sl)
    assert st.epochs == 120 and st.counts.get("output_errors", 0) == 0
    assert data.endswith(b"\n")
    recs = [json.loads(ln) for ln in data.decode().splitlines()]   # whole lines: each parses
    assert recs and all("status" in r for r in recs)
    tows = [r["tow"] for r in recs]
    assert tows == sorted(tows) and tows[-1] == 36119.0          # in order, the newest kept
    dropped = s.outputs[0].transport.dropped
    assert dropped == 120 - len(recs) and dropped > 20      # 110 epochs out while it stalled
    assert f"{dropped} of 120 lines dropped (peer away or not reading)" in caplog.text


def test_an_output_host_that_does_not_resolve_is_an_error_at_start(tmp_path, capsys):
    """Resolved once, at start: a udp:// output used to ask the resolver at every datagram
    (a slow DNS held every epoch; a name that does not resolve warned at every epoch)."""
    from tools.cli import main

    for spec in ("json+udp://no-such-host.invalid:5600", "tcp://no-such-host.invalid:5000"):
        argv = ["live", "--rover", f"file:{SAMPLE / 'sample_rover.rtcm3'}?speed=max", "--mode",
                "single", "--quiet", "--out", spec]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert f"error: output {spec.split('+')[-1]}: " in err, err


def test_a_raw_log_that_cannot_be_written_is_said_and_the_stream_goes_on(tmp_path):
    """The raw log's files may not grow past 40 kB (RLIMIT_FSIZE: the write fails with EFBIG,
    as a full disk fails with ENOSPC). Before, the error reached the stream's reader as if
    the receiver had gone: the stream was dropped and reopened at every chunk. Now the session
    solves every epoch, says once that the log stopped, and counts what it could not log
    (the old code never ended: the file replay was reopened for ever)."""
    import resource
    import signal
    import subprocess
    import sys

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # the write fails instead of killing us
        resource.setrlimit(resource.RLIMIT_FSIZE, (40_000, 40_000))

    out = tmp_path / "a.pos"
    p = subprocess.run([sys.executable, "-m", "tools.cli", "live", "--rover",
                        f"file:{SAMPLE / 'sample_rover.rtcm3'}?speed=max", "--base",
                        f"file:{SAMPLE / 'sample_base.rtcm3'}?speed=max", "--quiet",
                        "--log-raw", str(tmp_path / "raw"), "--out", f"file:{out}"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120, preexec_fn=limit)
    assert p.returncode == 0, p.stderr
    assert "(fix 120)" in p.stderr and "reconnects 0" in p.stderr, p.stderr
    assert "stream lost" not in p.stderr
    for role in ("rover", "base"):
        assert p.stderr.count(f"raw log {tmp_path / 'raw'}/{role}_") == 1, p.stderr   # said once
        assert f"raw log of the {role}: " in p.stderr and "bytes received could not be logged" in p.stderr
    assert "File too large" in p.stderr
    assert len(_pos_lines(out)) == 120
