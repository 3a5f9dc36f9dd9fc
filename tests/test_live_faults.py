"""Faults on live streams, with real parts: a str2str caster stopped for 5 s and restarted,
a socat serial pty closed and reopened, a base stream that stops for 60 s of data time
(6 s of wall time at 10x: the outage is scaled with the replay speed so the test stays
short; the session sees exactly 60 s without base epochs). Injected garbage is in
test_live_replay.py. Every process is stopped by its PID."""

from __future__ import annotations

import time

import numpy as np
import pytest

from gnss.rtk import RtkOptions
from live_helpers import (STR17, STR17_ECEF, STR24, Feeder, PtyWriter, caster, excerpt,
                          free_port, need, pty_pair)
from tools.live import LiveSession
from tools.live.pacing import ReplayClock

SPEED = 10.0


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    from conftest import shared_file

    d = tmp_path_factory.mktemp("faults")
    return (excerpt(shared_file(STR24), 200, d / "r.rtcm3"),
            excerpt(shared_file(STR17), 200, d / "b.rtcm3"))


def _collect(s, until, timeout=4.0):
    out = []
    for sol in s.solutions(timeout=timeout):
        out.append(sol)
        if until(out):
            break
    return out


def test_caster_stopped_5s_and_restarted(logs):
    """The rover's caster dies 4 s into the replay and comes back 5 s later: the session
    retries (1, 2, 4 s), reconnects, and fixes again; every epoch it received is solved."""
    need("str2str")
    rx, bx = logs
    clock = ReplayClock(SPEED, 2)
    fr, fb = Feeder(rx, SPEED, clock, port=free_port()), Feeder(bx, SPEED, clock, port=free_port())
    pr, pb = free_port(), free_port()
    cr, cb = caster(fr.port, pr, "ROVER"), caster(fb.port, pb, "BASE")
    s = LiveSession(f"ntrip://127.0.0.1:{pr}/ROVER", f"ntrip://127.0.0.1:{pb}/BASE",
                    RtkOptions(base_pos=STR17_ECEF))
    procs = [cr, cb]
    try:
        fr.wait_clients(1)
        fb.wait_clients(1)
        s.start()
        time.sleep(0.5)
        fr.start()
        fb.start()
        sols = _collect(s, lambda o: len(o) >= 35)
        t_stop = sols[-1].time.seconds
        cr.stop()
        time.sleep(5.0)
        procs.append(caster(fr.port, pr, "ROVER"))
        sols += _collect(s, lambda o: fr.done.is_set() and len(o) > 10, timeout=12.0)
        rover = next(x for x in s.stream_stats() if x.role == "rover")
        st = s.status()
    finally:
        s.close()
        fr.close()
        fb.close()
        for p in procs:
            p.stop()
    assert rover.drops >= 1 and rover.reconnects >= 1
    after = [x for x in sols if x.time.seconds > t_stop + 30]
    assert len(after) >= 50, "the solution resumes after the caster returns"
    assert sum(x.status == 1 for x in after) >= 40
    times = [x.time.seconds for x in sols]
    gap = max(np.diff(times))
    assert 40 <= gap <= 120        # ~50-90 s of data lost while the caster was down
    assert st.epochs == rover.epochs == len(sols)   # every received epoch was solved


def test_serial_pty_closed_and_reopened(logs, tmp_path):
    """The rover on a socat pty pair (serial:); socat is killed and restarted 2 s later
    with the same device names: the serial source reopens the device and fixes again."""
    need("socat")
    rx, bx = logs
    sp, w, r = pty_pair(tmp_path, "gnss")
    writer = PtyWriter(w)
    clock = ReplayClock(SPEED, 2)
    fr = Feeder(rx, SPEED, clock, write=writer)
    fb = Feeder(bx, SPEED, clock, port=free_port())
    s = LiveSession(f"serial:{r}:115200", f"tcp://127.0.0.1:{fb.port}",
                    RtkOptions(base_pos=STR17_ECEF))
    procs = [sp]
    try:
        s.start()
        fb.wait_clients(1)
        time.sleep(0.5)
        fr.start()
        fb.start()
        sols = _collect(s, lambda o: len(o) >= 40)
        t_cut = sols[-1].time.seconds
        sp.stop()
        writer.close()
        time.sleep(2.0)
        sp2, _, _ = pty_pair(tmp_path, "gnss")
        procs.append(sp2)
        sols += _collect(s, lambda o: fr.done.is_set() and len(o) > 10, timeout=12.0)
        rover = next(x for x in s.stream_stats() if x.role == "rover")
    finally:
        s.close()
        fr.close()
        fb.close()
        writer.close()
        for p in procs:
            p.stop()
    assert rover.drops >= 1 and rover.reconnects >= 1
    after = [x for x in sols if x.time.seconds > t_cut + 20]
    assert len(after) >= 60 and sum(x.status == 1 for x in after) >= 50


def test_base_stops_for_60s(logs):
    """No base epoch for 60 s of data (the base feeder skips them): rover solutions go on
    every epoch, flagged base_late with the growing age; beyond max-age (30 s) they are
    single, never a stale fix; the session does not wait for the missing base each epoch;
    when the base returns the solution fixes again."""
    rx, bx = logs
    clock = ReplayClock(SPEED, 2)
    fr = Feeder(rx, SPEED, clock, port=free_port())
    fb = Feeder(bx, SPEED, clock, port=free_port(), pause=(50.0, 60.0))
    s = LiveSession(f"tcp://127.0.0.1:{fr.port}", f"tcp://127.0.0.1:{fb.port}",
                    RtkOptions(base_pos=STR17_ECEF, max_age_s=30.0), base_wait_s=0.3)
    try:
        s.start()
        fr.wait_clients(1)
        fb.wait_clients(1)
        fr.start()
        fb.start()
        sols = _collect(s, lambda o: fr.done.is_set() and len(o) > 150, timeout=6.0)
    finally:
        s.close()
        fr.close()
        fb.close()
    t = np.array([x.time.seconds for x in sols])
    assert np.all(np.diff(t) < 1.5), "a rover solution every epoch through the outage"
    age = np.array([x.solution.age_s for x in sols])
    status = np.array([x.status for x in sols])
    stale = age > 30.0
    assert stale.sum() >= 25 and np.all(status[stale] == 5)
    assert np.all([sols[i].base_late for i in np.flatnonzero(age > 2.0)])
    assert age.max() > 55.0
    assert not np.any((status == 1) & (age > 30.0)), "never a stale fix"
    back = np.flatnonzero(stale)[-1] + 1
    assert sum(x.status == 1 for x in sols[back:]) >= 20, "fix again after the base returns"
    lat = np.array([x.latency_s for x in sols])[stale]
    assert np.median(lat) < 0.3, "the base_wait is not paid again each epoch of an outage"
