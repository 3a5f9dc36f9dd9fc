"""coopland live on replays of the real STR24 (rover) / STR17 (base) logs: the same answers
as coopland post, raw logs that re-run to the same answers, garbage survived, the CLI."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from gnss.rtk import RtkOptions, post_process
from live_helpers import (ROOT, STR17, STR17_ECEF, STR24, Feeder, Proc, assert_same, excerpt,
                          free_port, need, tcp_server)
from tools.live import LiveSession
from tools.live.pacing import ReplayClock

@pytest.fixture(scope="module")
def str_pair():
    from conftest import shared_file
    from gnss.io.reader import read_log

    r, b = shared_file(STR24), shared_file(STR17)
    rl, bl = read_log(r), read_log(b)
    assert bl.station_ecef == pytest.approx(STR17_ECEF)
    return r, b, post_process(rl, bl, RtkOptions())


def test_speed_max_gives_posts_answers_epoch_for_epoch(str_pair):
    """With what post knows from the whole files (the base's 1006 position and the
    ephemerides), a replay at speed=max equals coopland post on every one of the 1134
    epochs: statuses and positions to 1e-6 m."""
    r, b, post = str_pair
    s = LiveSession(f"file:{r}?speed=max", f"file:{b}?speed=max",
                    RtkOptions(base_pos=STR17_ECEF), nav=[r, b])
    with s:
        live = list(s)
    assert not s.error
    assert len(post) == 1134 and sum(p.status == 1 for p in post) == 1125
    assert_same(live, post)
    st = s.status()
    assert st.epochs == 1134 and st.counts.get("base_late", 0) == 0


def test_speed_max_without_priors_differs_only_until_the_base_position(str_pair, tmp_path):
    """Without --base-pos/--nav the session knows only what has arrived: before STR17's
    first 1006 (base epoch 12) it gives single solutions where post, knowing the whole
    file, fixes; from the first fix on every status equals post's, the positions within
    2 mm at first (the filter started from another state) and 2e-5 m 200 epochs later."""
    from gnss.io.reader import read_log

    r, b, _ = str_pair
    rx, bx = excerpt(r, 320, tmp_path / "r.rtcm3"), excerpt(b, 320, tmp_path / "b.rtcm3")
    post = post_process(read_log(rx), read_log(bx), RtkOptions())
    s = LiveSession(f"file:{rx}?speed=max", f"file:{bx}?speed=max", RtkOptions())
    with s:
        live = list(s)
    assert len(live) == len(post) >= 300
    first_fix = next(i for i, a in enumerate(live) if a.status == 1)
    assert 9 < first_fix < 40 and post[first_fix - 1].status == 1
    assert all(a.status == 5 for a in live[:first_fix])
    assert "no base position" in live[first_fix - 1].solution.reason
    for i, (a, p) in enumerate(zip(live[first_fix:], post[first_fix:])):
        assert a.status == p.status
        if a.status == 1:
            d = np.max(np.abs(a.solution.pos - p.pos))
            assert d < (2e-3 if i < 200 else 2e-5)


def test_raw_logs_rerun_by_post_give_the_live_solutions(str_pair, tmp_path):
    """Streams through a real TCP server (str2str tcpsvr) at 20x: --log-raw keeps every
    byte (the raw logs equal what was sent), and coopland post on the raw logs gives the
    live solutions epoch for epoch (except epochs whose base really came late)."""
    from gnss.io.reader import read_log
    from gnss.time import parse_time_hint

    need("str2str")
    # the raw logs' names carry the UTC date of the recording, which post takes as the MSM
    # time hint: right for a live recording, not for this replay of 2018 data
    hint = parse_time_hint("2018-07-14")
    r, b, _ = str_pair
    rx, bx = excerpt(r, 150, tmp_path / "r.rtcm3"), excerpt(b, 150, tmp_path / "b.rtcm3")
    clock = ReplayClock(20, 2)
    fr, fb = Feeder(rx, 20, clock, port=free_port()), Feeder(bx, 20, clock, port=free_port())
    pr, pb = free_port(), free_port()
    procs = [tcp_server(fr.port, pr), tcp_server(fb.port, pb)]
    try:
        fr.wait_clients(1)
        fb.wait_clients(1)
        s = LiveSession(f"tcp://127.0.0.1:{pr}", f"tcp://127.0.0.1:{pb}",
                        RtkOptions(base_pos=STR17_ECEF), nav=[rx, bx], time_hint=hint,
                        log_raw=str(tmp_path / "raw"), outputs=[f"file:{tmp_path}/l.pos"],
                        base_wait_s=2.0)  # the default 0.1 s is exceeded on a loaded machine
        s.start()
        time.sleep(0.5)
        fr.start()
        fb.start()
        live = list(s.solutions(timeout=3.0))  # until 3 s without a solution: the end
        s.close()
    finally:
        fr.close()
        fb.close()
        for p in procs:
            p.stop()
    raws = {role: sorted((tmp_path / "raw").glob(f"{role}_*.raw")) for role in ("rover", "base")}
    for role, src in (("rover", rx), ("base", bx)):
        got = b"".join(p.read_bytes() for p in raws[role])
        assert got == src.read_bytes(), f"{role}: raw log differs from the bytes sent"
    post = post_process(read_log(raws["rover"][0], hint), read_log(raws["base"][0], hint),
                        RtkOptions(base_pos=STR17_ECEF))
    assert len(live) == len(post) >= 140
    late = {i for i, a in enumerate(live) if a.base_late}
    # only rover epochs before the base log starts (9 s after the rover's) may be solved
    # without their base epoch: once the base flows it comes with the rover's (learnt lag)
    assert late <= set(range(9))
    assert_same(live, post, skip=late)
    assert sum(a.status == 1 for a in live) > 120


def test_random_bytes_injected_change_nothing_but_the_rejects(str_pair, tmp_path):
    """200 random bytes before every burst of both streams (TCP at 50x): every epoch is
    still decoded and solved exactly as from the clean files; the garbage is counted."""
    r, b, _ = str_pair
    rx, bx = excerpt(r, 80, tmp_path / "r.rtcm3"), excerpt(b, 80, tmp_path / "b.rtcm3")
    clean = LiveSession(f"file:{rx}?speed=max", f"file:{bx}?speed=max",
                        RtkOptions(base_pos=STR17_ECEF), nav=[rx, bx])
    with clean:
        want = list(clean)
    clock = ReplayClock(50, 2)
    fr = Feeder(rx, 50, clock, port=free_port(), garbage=200, seed=3)
    fb = Feeder(bx, 50, clock, port=free_port(), garbage=200, seed=4)
    s = LiveSession(f"tcp://127.0.0.1:{fr.port}", f"tcp://127.0.0.1:{fb.port}",
                    RtkOptions(base_pos=STR17_ECEF), nav=[rx, bx], base_wait_s=2.0)
    try:
        s.start()
        fr.wait_clients(1)
        fb.wait_clients(1)
        fr.start()
        fb.start()
        got = []
        for sol in s.solutions(timeout=5.0):
            got.append(sol)
            if len(got) == len(want):
                break
        fr.done.wait(10)
        fb.done.wait(10)
        time.sleep(0.5)
        st = s.status()
    finally:
        s.close()
        fr.close()
        fb.close()
    assert len(got) == len(want)
    assert_same(got, [w.solution for w in want])
    injected = fr.garbage_sent + fb.garbage_sent
    assert injected > 30000
    # every injected byte is a reject, but for what the framer still holds at the end
    # (a random 0xD3 claiming a frame length); the logs' own bad bytes (254) count too
    assert 0.98 * injected <= st.rejects <= injected + 1000


def test_cli_sigterm_and_sigint_flush_and_exit_0(str_pair, tmp_path):
    r, b, _ = str_pair
    for sig in (signal.SIGTERM, signal.SIGINT):
        out = tmp_path / f"{sig.name}.pos"
        p = Proc([sys.executable, "-m", "tools.cli", "live", "--rover", f"file:{r}?speed=20",
                  "--base", f"file:{b}?speed=20", "--base-pos", *map(str, STR17_ECEF),
                  "--out", f"file:{out}", "--out", f"json+file:{tmp_path / 'x.json'}"],
                 cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT),
                 stderr=subprocess.PIPE, text=True)
        end = time.monotonic() + 60
        while time.monotonic() < end and (not out.exists() or
                                          out.read_text().count("\n") < 40):
            time.sleep(0.2)
        p.p.send_signal(sig)
        rc = p.p.wait(20)
        err = p.p.stderr.read()
        assert rc == 0, err
        text = out.read_text()
        assert text.endswith("\n") and text.startswith("% program   : coopland live")
        data = [ln for ln in text.splitlines() if not ln.startswith("%")]
        assert len(data) >= 20 and all(len(ln.split()) == 15 for ln in data)
        assert "| lat " in err and "epochs (" in err   # status lines, then the summary


def test_cli_bad_spec_is_a_clear_error(tmp_path):
    p = subprocess.run([sys.executable, "-m", "tools.cli", "live", "--rover", "serail:/dev/x",
                        "--out", f"file:{tmp_path}/o.pos"], cwd=ROOT,
                       env=dict(os.environ, PYTHONPATH=ROOT), capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2
    assert "'serail:/dev/x'" in p.stderr and "serial:DEVICE[:BAUD]" in p.stderr
    assert "Traceback" not in p.stderr
