"""A base stream that switches stations part-way (an NTRIP nearest-station mount, a VRS made
anew): the STR pair's base stream is STR17 until 00:05:00 GPST and STR24 (the rover itself,
70.310 m away) from then on, both as the stations sent them -- station ID 0 on both, STR24's
1006 following 6 s after its first epoch. Before gnss.rtk.base_check, live gave six fixes
70.3 m off (the old position with the new receiver's observations) and post 881 (it solved the
whole log against the last 1006 it had read)."""

import json
import math

import numpy as np
import pytest

from conftest import shared_file
from gnss.io.crc import crc24q
from gnss.io.rtcm.msm import decode_msm, msm_kind
from gnss.io.sources import TAKEOVER
from gnss.rtk.base_check import BASE_JUMP_M, BaseWatch, code_offset

STR24 = np.array([-4467074.3577, 2683011.9038, -3667008.2845])
STR17 = (-4467102.3061, 2683039.5304, -3666949.9820)
SWITCH_TOW = 300.0   # GPS week 2010


def _frames(data: bytes) -> list[bytes]:
    out, i = [], 0
    while i < len(data) - 6:
        if data[i] == 0xD3 and data[i + 1] & 0xFC == 0:
            n = ((data[i + 1] & 3) << 8) | data[i + 2]
            f = data[i:i + 6 + n]
            if len(f) == 6 + n and crc24q(f[:-3]) == int.from_bytes(f[-3:], "big"):
                out.append(f)
                i += 6 + n
                continue
        i += 1
    return out


def _first_at(frames: list[bytes], tow: float) -> int:
    """Index of the first GPS MSM frame of epoch ``tow`` (week 2010) or later."""
    for i, f in enumerate(frames):
        p = f[3:-3]
        k = msm_kind((p[0] << 4) | (p[1] >> 4))
        if k and k[0] == "G":
            t = decode_msm(p).epoch_raw / 1000.0
            if tow <= t < 302400.0:
                return i
    raise AssertionError("no such epoch")


_WITH_STATION = {1005, 1006, 1007, 1008, 1013, 1033, 1230}


def _restation(f: bytes, sid: int) -> bytes:
    """The frame with station ID (DF003, payload bits 12-23) ``sid`` where it has one."""
    p = bytearray(f[3:-3])
    n = (p[0] << 4) | (p[1] >> 4)
    if not (msm_kind(n) or n in _WITH_STATION):
        return f
    p[1] = (p[1] & 0xF0) | (sid >> 8)
    p[2] = sid & 0xFF
    body = f[:3] + bytes(p)
    return body + crc24q(body).to_bytes(3, "big")


@pytest.fixture(scope="module")
def switched(tmp_path_factory):
    a = _frames(shared_file("swift-gnss-converters/week-rollover-STR17.rtcm3").read_bytes())
    b = _frames(shared_file("swift-gnss-converters/week-rollover-STR24.rtcm3").read_bytes())
    path = tmp_path_factory.mktemp("switch") / "base.rtcm3"
    path.write_bytes(b"".join(a[:_first_at(a, SWITCH_TOW)] + b[_first_at(b, SWITCH_TOW):]))
    # the same with the stations' own IDs (17, then 24), as a network mount sends them
    ids = path.with_name("base_ids.rtcm3")
    ids.write_bytes(b"".join([_restation(f, 17) for f in a[:_first_at(a, SWITCH_TOW)]]
                             + [_restation(f, 24) for f in b[_first_at(b, SWITCH_TOW):]]))
    return shared_file("swift-gnss-converters/week-rollover-STR24.rtcm3"), path, ids


def _pos_rows(path):
    rows = []
    for ln in path.read_text().splitlines():
        if ln.startswith("%"):
            continue
        t = ln.split()
        # seconds of GPS week 2010 (the logs cross the 2009 -> 2010 rollover)
        rows.append(((int(t[0]) - 2010) * 604800.0 + float(t[1]), int(t[5]),
                     np.array([float(v) for v in t[2:5]])))
    return rows


def test_post_solves_each_station_against_its_own_position_and_never_fixes_wrong(switched, tmp_path, capsys):
    from tools.cli import main

    rover, base, _ = switched
    out = tmp_path / "a.pos"
    assert main(["post", str(rover), str(base), "-o", str(out), "--pos-format", "xyz",
                 "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "base moves: the base log's station position changes 1 time(s)" in err and "70.310 m" in err
    assert "base SEPT POLARX5 / TRIMBLE NETR9" in err   # GLONASS "auto" is not told "same receiver"
    rows = _pos_rows(out)
    fixes = [(t, np.linalg.norm(p - STR24)) for t, q, p in rows if q == 1]
    wrong = [(t, e) for t, e in fixes if e > 0.2]
    assert not wrong, wrong[:5]
    assert len(fixes) > 1100   # both stations' parts fix (1117 on 2026-12-25)
    # from the switch until STR24's 1006: no RTK, the reason in the file
    gap = [q for t, q, _ in rows if SWITCH_TOW <= t < SWITCH_TOW + 6]
    assert gap and all(q == 5 for q in gap)
    assert "no base: the base's observations left its position" in out.read_text()


def test_post_with_a_given_base_position_refuses_rtk_after_the_switch(switched, tmp_path, capsys):
    from tools.cli import main

    rover, base, _ = switched
    out = tmp_path / "a.pos"
    assert main(["post", str(rover), str(base), "-o", str(out), "--pos-format", "xyz",
                 "--base-pos", *map(str, STR17), "--no-progress"]) == 0
    rows = _pos_rows(out)
    after = [(q, np.linalg.norm(p - STR24)) for t, q, p in rows if t >= SWITCH_TOW]
    assert after and all(q == 5 for q, _ in after)   # the observations never agree with --base-pos again
    before = [e for t, q, p in rows if t < SWITCH_TOW and q == 1 for e in [np.linalg.norm(p - STR24)]]
    assert len(before) > 400 and max(before) < 0.2


def test_live_waits_for_the_new_station_position_instead_of_fixing_70_m_off(switched, tmp_path):
    from gnss.rtk import RtkOptions
    from tools.live.session import LiveSession

    rover, base, _ = switched
    out = tmp_path / "l.json"
    s = LiveSession(f"file:{rover}?speed=max", f"file:{base}?speed=max", RtkOptions(),
                    [f"json+file:{out}"])
    with s:
        sols = [ls.solution for ls in s]
    assert len(sols) == 1134
    recs = [json.loads(ln) for ln in out.read_text().splitlines()]
    fixes = [(r["tow"], np.linalg.norm(np.array(r["ecef"]) - STR24)) for r in recs if r["status"] == "fix"]
    assert len(fixes) > 1090 and not [f for f in fixes if f[1] > 0.2]
    gap = [r for r in recs if r["week"] == 2010 and SWITCH_TOW <= r["tow"] < SWITCH_TOW + 6]
    assert gap and all(r["status"] == "single" for r in gap)
    assert any("left its position" in k for k in s.reasons()["single"])


def _geometry(n=12, seed=3):
    rng = np.random.default_rng(seed)
    az, el = rng.uniform(0, 2 * math.pi, n), rng.uniform(math.radians(20), math.radians(85), n)
    # an ENU sky turned into ECEF at an arbitrary place: any orthonormal frame will do
    enu = np.c_[np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)]
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    sats = np.array([f"{s}{i:02d}" for i, s in enumerate("GGGGGGEEEEEE"[:n])])
    return sats, np.zeros(n, int), enu @ q.T, el, rng


def test_code_offset_finds_where_the_code_points_with_a_clock_per_system():
    sats, slot, los, el, rng = _geometry()
    dp = np.array([40.0, -25.0, 10.0])
    clk = np.where(np.char.startswith(sats.astype(str), "G"), 3000.0, 3012.5)
    res = -los @ dp + clk + rng.normal(0, 1.0, len(sats))
    assert np.linalg.norm(code_offset(sats, slot, res, los, el) - dp) < 6.0   # 1 m noise, PDOP ~3
    res[4] += 300.0   # one grossly wrong pseudorange is dropped
    assert np.linalg.norm(code_offset(sats, slot, res, los, el) - dp) < 6.0   # 1 m noise, PDOP ~3
    assert code_offset(sats[:6], slot[:6], res[:6], los[:6], el[:6]) is None   # too few rows


def test_base_watch_learns_the_base_own_offset_then_flags_a_jump():
    w = BaseWatch()
    own = np.array([12.0, -3.0, 5.0])   # an approximate base position stays approximate: no alarm
    for k in range(5):
        assert w.check(own + 0.5 * k) is None
    d = w.check(own + np.array([0.0, 0.0, BASE_JUMP_M + 10.0]))
    assert d == pytest.approx(BASE_JUMP_M + 9.0, abs=1.5)
    assert w.check(own + np.array([0.0, 0.0, 45.0])) is not None   # stays flagged: not learnt
    w.reset()   # a new base position
    assert w.check(own + np.array([0.0, 0.0, 45.0])) is None
    # too few epochs to know the base's own: a disagreement starts the learning again
    w2 = BaseWatch()
    assert w2.check(own) is None and w2.check(own + 80.0) is None and w2.check(own + 80.5) is None


@pytest.mark.parametrize("where", ["post", "live"])
def test_a_change_of_station_id_waits_for_the_new_station_position(switched, tmp_path, where):
    """Station IDs 17 then 24: the ID change alone stops RTK until station 24's 1006 (stations
    closer than the code test's 30 m would be caught too), then the filter starts again."""
    rover, _, base = switched
    if where == "post":
        from tools.cli import main

        out = tmp_path / "a.pos"
        assert main(["post", str(rover), str(base), "-o", str(out), "--pos-format", "xyz",
                     "--no-progress"]) == 0
        rows = _pos_rows(out)
        text = out.read_text()
    else:
        from gnss.rtk import RtkOptions
        from tools.live.session import LiveSession

        out = tmp_path / "l.pos"
        s = LiveSession(f"file:{rover}?speed=max", f"file:{base}?speed=max",
                        RtkOptions(), [f"file:{out}"])
        with s:
            got = [ls.solution for ls in s]
        rows = [((sol.time.week - 2010) * 604800.0 + sol.time.tow, sol.status, sol.pos) for sol in got]
        text = " ".join(s.reasons()["single"])
    fixes = [(t, np.linalg.norm(p - STR24)) for t, q, p in rows if q == 1]
    assert len(fixes) > 1090 and not [f for f in fixes if f[1] > 0.2]
    # station 24's first TAKEOVER - 1 epochs are not taken (the rover epochs then use station
    # 17's last, 1-2 s old); from its takeover to its 1006: no RTK
    gap = [q for t, q, _ in rows if SWITCH_TOW + TAKEOVER - 1 <= t < SWITCH_TOW + 6]
    assert gap and all(q == 5 for q in gap)
    assert "changed from station 17 to station 24, whose position has not come yet" in text


def test_station_follower_takes_over_only_from_a_station_gone_quiet():
    from gnss.io.sources import StationFollower

    f = StationFollower("RTCM MSM station 17")
    seq = ["RTCM MSM station 17", "RTCM MSM station 24"] * 5   # two stations interleaved
    assert [f.feed(k, t) for t, k in enumerate(seq)] == [True, False] * 5 and not f.changes
    g = StationFollower("RTCM MSM station 17")
    seq = ["RTCM MSM station 17"] * 3 + ["RTCM MSM station 24"] * 4   # 17 stops, 24 goes on
    got = [g.feed(k, float(t)) for t, k in enumerate(seq)]
    assert got == [True] * 3 + [False] * (TAKEOVER - 1) + [True] * (5 - TAKEOVER)
    assert g.changes == [("RTCM MSM station 17", "RTCM MSM station 24", 2.0 + TAKEOVER)]
    assert g.dropped == TAKEOVER - 1 and g.key == "RTCM MSM station 24"


def test_base_positions_over_a_log():
    """Records before the first epoch make the start's position (the last of them wins);
    later changes are moves at the epoch they followed; a RINEX-like log has one."""
    from gnss.io.logdata import LogData

    lg = LogData("x", "RTCM3")
    lg.station_positions = [(None, 17, (1.0, 2.0, 3.0)), (None, 17, (1.5, 2.0, 3.0)),
                            (300.0, 24, (4.0, 5.0, 6.0))]
    assert lg.base_positions() == [(None, 17, (1.5, 2.0, 3.0)), (300.0, 24, (4.0, 5.0, 6.0))]
    lg.station_positions = [(12.0, 17, (1.0, 2.0, 3.0))]   # first sent after some epochs
    assert lg.base_positions() == [(None, 17, (1.0, 2.0, 3.0))]
    assert LogData("y", "RINEX").base_positions() == []
