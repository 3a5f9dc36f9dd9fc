"""`coopland live --rover file:...` replays byte streams: a RINEX or compressed file is refused
at once with the reason, not read as thousands of bytes "outside any frame" giving 0 epochs."""

import gzip

import pytest

from tools.live.spec import parse_input
from tools.live.transports import FileSource, StreamFatal
from tools.cli import main

from conftest import ROOT


def test_rinex_and_compressed_files_are_refused(shared, tmp_path):
    with pytest.raises(StreamFatal, match=r"07590920.05o\?speed=max: a RINEX 2.10 file: live "
                                          r"replays UBX/RTCM3/NMEA byte streams; process RINEX "
                                          r"with `coopland post`"):
        FileSource(parse_input(f"file:{shared('rtklib/rinex/07590920.05o')}?speed=max")).open()
    gz = tmp_path / "rover.rtcm3.gz"
    gz.write_bytes(gzip.compress((ROOT / "data" / "sample_rover.rtcm3").read_bytes()[:5000]))
    with pytest.raises(StreamFatal, match=r"rover.rtcm3.gz\?speed=max: a gzip-compressed file: "
                                          r"unpack it first"):
        FileSource(parse_input(f"file:{gz}?speed=max")).open()
    FileSource(parse_input(f"file:{ROOT / 'data' / 'sample_rover.rtcm3'}?speed=max")).open()


def test_cli_live_says_why(shared, capsys):
    rnx = shared("rtklib/rinex/07590920.05o")
    assert main(["live", "--rover", f"file:{rnx}?speed=max", "--out", "stdout"]) == 2
    err = capsys.readouterr().err
    assert "a RINEX 2.10 file: live replays" in err and "Traceback" not in err


def test_cli_run_leaves_no_log_handler_behind(tmp_path, capsys):
    """Each in-process run logs in its own format to the stderr of its time, and leaves the
    `coopland.live` logger as it found it (a handler left behind kept the first run's format
    and wrote to a stream that had since been closed)."""
    import json
    import logging

    lg = logging.getLogger("coopland.live")
    before = (list(lg.handlers), lg.level, lg.propagate)
    rover = f"file:{ROOT / 'data' / 'sample_rover.rtcm3'}?speed=max"
    assert main(["live", "--rover", rover, "--quiet", "--out", f"file:{tmp_path}/a.pos"]) == 0
    assert (list(lg.handlers), lg.level, lg.propagate) == before
    text = capsys.readouterr().err
    assert "coopland live: rover " in text
    assert main(["live", "--rover", rover, "--quiet", "--json",
                 "--out", f"file:{tmp_path}/b.pos"]) == 0
    assert (list(lg.handlers), lg.level, lg.propagate) == before
    err = capsys.readouterr().err
    logs = [json.loads(x) for x in err.splitlines() if x.startswith("{")]
    assert logs and "coopland live: rover " not in err


def test_live_says_once_that_the_base_is_far(caplog):
    """The first float/fixed solution decides the long-baseline note (gnss.rtk.limits): logged
    as a warning when the rover is over 20 km from the base, and decided either way."""
    import logging

    import numpy as np

    from gnss.solution.model import Solution
    from gnss.time import GPSTime
    from tools.live.notices import tell_long_baseline

    base = np.array([4277853.0, 639329.0, 4672310.0])
    east = np.cross([0.0, 0.0, 1.0], base / np.linalg.norm(base))
    east /= np.linalg.norm(east)
    with caplog.at_level(logging.WARNING, logger="coopland.live"):
        assert tell_long_baseline(Solution(GPSTime(2410, 0.0), status=1, pos=base + 3e4 * east), base)
        assert tell_long_baseline(Solution(GPSTime(2410, 1.0), status=2, pos=base + 5e3 * east), base)
        assert tell_long_baseline(Solution(GPSTime(2410, 2.0), status=1, pos=base), None)  # moving-base
    said = [r.getMessage() for r in caplog.records if r.name == "coopland.live"]
    assert len(said) == 1 and said[0].startswith("baseline  : 30.0 km from the base")


def test_summary_says_a_speed_max_latency_is_queueing(tmp_path, capsys):
    """At speed=max the whole file is in at once: the summary's latency is the epochs' wait in
    the queue (hundreds of ms on the sample), and it says so; a paced replay's does not."""
    rover = ROOT / "data" / "sample_rover.rtcm3"
    assert main(["live", "--rover", f"file:{rover}?speed=max", "--quiet", "--mode", "single",
                 "--out", f"file:{tmp_path}/a.pos"]) == 0
    last = capsys.readouterr().err.strip().splitlines()
    line = next(x for x in last if x.startswith("coopland live: 120 epochs"))
    assert "(a speed=max replay: time queued behind earlier epochs" in line
    from tools.live.cli import summary_text
    from tools.live.reader import StreamStats
    from tools.live.status import LiveStatus

    st = LiveStatus("kinematic", 3, None, 4.0, 9.0,
                    streams=(StreamStats("rover", "file:r.rtcm3?speed=10"),))
    assert summary_text(st).startswith("coopland live: 3 epochs (none solved); latency p50 4.0 ms, "
                                       "max 9.0 ms; rejects")


def test_live_warns_once_of_a_given_base_position_the_stream_contradicts(tmp_path, capsys):
    """--base-pos 1 km from the base stream's RTCM 1005: said once (as coopland post says it),
    not at every 1005; 96 m off (a receiver's own position may be tens of metres off): not."""
    data = ROOT / "data"
    argv = ["live", "--rover", f"file:{data / 'sample_rover.rtcm3'}?speed=max",
            "--base", f"file:{data / 'sample_base.rtcm3'}?speed=max", "--quiet",
            "--out", f"file:{tmp_path}/a.pos", "--base-pos"]
    assert main(argv + ["2812594.9648", "516207.7735", "5683113.4902"]) == 0
    err = capsys.readouterr().err
    assert err.count("the given base position is 1.000 km from the base stream's RTCM 1005 "
                     "(2812594.9648 516207.7735 5682113.4902 m)") == 1
    assert main(argv + ["2812574.0", "516242.5", "5682200.4"]) == 0
    assert "given base position" not in capsys.readouterr().err


def test_live_warns_of_systems_the_rover_stream_does_not_have(tmp_path, capsys):
    """--systems R on a stream without GLONASS: said once at the first epoch (post refuses the
    run; a live stream goes on, as its receiver may be reconfigured)."""
    rover = f"file:{ROOT / 'data' / 'sample_rover.rtcm3'}?speed=max"
    argv = ["live", "--rover", rover, "--quiet", "--mode", "single", "--out", f"file:{tmp_path}/a.pos"]
    assert main(argv + ["--systems", "R"]) == 0
    err = capsys.readouterr().err
    assert err.count("systems R (--systems or the config's systems) selects GLONASS, and the rover "
                     "stream's first epoch has observations of BeiDou, Galileo, GPS only") == 1
    assert main(argv + ["--systems", "R,G"]) == 0
    assert "selects" not in capsys.readouterr().err


def _sample_at(monkeypatch, tmp_path, hour: int, day: int = 15):
    """The bundled sample pair made again by tools.make_sample from 2026-03-DAY ``hour``:00 GPST."""
    import datetime as dt

    import tools.make_sample as ms
    from gnss.time import GPSTime

    monkeypatch.setattr(ms, "T0", GPSTime.from_datetime(dt.datetime(2026, 3, day, hour, 0, 0)))
    for name, data in ms.build_sample().items():
        (tmp_path / f"{day}_{hour}_{name}").write_bytes(data)
    return tmp_path / f"{day}_{hour}_sample_rover.rtcm3", tmp_path / f"{day}_{hour}_sample_base.rtcm3"


@pytest.mark.parametrize("base_hour, says", [
    (13, "its epochs begin at 2026-03-15T13:00:00.000, 03:00:00 later (GPST)"),
    (7, "its newest epoch is 2026-03-15T07:01:59.000, 02:58:01 earlier (GPST)")])
def test_live_says_once_why_a_base_of_another_time_gives_no_fix(monkeypatch, tmp_path, capsys,
                                                                base_hour, says):
    """A base stream of other times than the rover's (another day's log, a wrong --time-hint):
    every epoch single. Post refuses such a pair; live says it once, with both times, and its
    summary counts why the epochs were single, as post's does. The right pair: not a word."""
    _, base = _sample_at(monkeypatch, tmp_path, base_hour)
    rover = ROOT / "data" / "sample_rover.rtcm3"
    argv = ["live", "--rover", f"file:{rover}?speed=max", "--base", f"file:{base}?speed=max",
            "--quiet", "--out", f"file:{tmp_path}/a.pos"]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert err.count("has no base epoch within --max-age 30 s") == 1, err
    assert says in err and "rover and base streams of different times" in err, err
    single = [ln for ln in err.splitlines() if ln.startswith("  single: ")]
    assert single and single[0].startswith("  single: 1"), err
    assert "no base" in single[0], err
    fix = [ln for ln in (tmp_path / "a.pos").read_text().splitlines() if not ln.startswith("%")]
    assert fix and all(ln.split()[5] == "5" for ln in fix)   # all single: nothing to fix from
    _, base = _sample_at(monkeypatch, tmp_path, 10)          # the bundled pair's own time
    assert main(argv[:4] + [f"file:{base}?speed=max"] + argv[5:]) == 0
    assert "no base epoch within" not in capsys.readouterr().err


def test_live_warns_of_nav_files_of_another_time(monkeypatch, tmp_path, capsys):
    """--nav with a log of the day before (its ephemerides a day from the stream's epochs): post
    refuses it; live says so once, at the first epoch, and goes on with the stream's own
    ephemerides (the bundled rover stream carries them: it still solves)."""
    _, other = _sample_at(monkeypatch, tmp_path, 10, day=14)
    rover = ROOT / "data" / "sample_rover.rtcm3"
    argv = ["live", "--rover", f"file:{rover}?speed=max", "--quiet", "--mode", "single",
            "--out", f"file:{tmp_path}/a.pos", "--nav"]
    assert main(argv + [str(other)]) == 0
    err = capsys.readouterr().err
    assert err.count(f"--nav {other}: none of the ") == 1, err
    assert ("ephemerides is within its age limit of the rover stream's first epoch "
            "2026-03-15T10:00:00.000 GPST: their reference times are 2026-03-14T") in err, err
    assert "only the streams' own ephemerides are used" in err
    assert "(single 120)" in err, err
    assert main(argv + [str(rover)]) == 0      # ephemerides of the stream's own time: not a word
    assert "--nav" not in capsys.readouterr().err


def test_a_stream_of_no_frame_at_all_is_said_once(tmp_path, capsys):
    """A serial port at the wrong baud rate gives bytes, never a frame: the status line's
    rejects grew and nothing said why. Said once, naming the likely causes."""
    import random

    junk = tmp_path / "wrong-baud.bin"
    junk.write_bytes(bytes(random.Random(3).randrange(256) for _ in range(20000)))
    argv = ["live", "--mode", "single", "--quiet", "--out", f"file:{tmp_path}/a.pos", "--rover"]
    assert main(argv + [f"file:{junk}?speed=max"]) == 1       # no epoch at all
    err = capsys.readouterr().err
    assert err.count("bytes and not one UBX, RTCM3 or NMEA frame: the wrong baud rate, or not "
                     "a GNSS receiver's output?") == 1, err
    assert main(argv + [f"file:{ROOT / 'data' / 'sample_rover.rtcm3'}?speed=max"]) == 0
    assert "not one UBX" not in capsys.readouterr().err
