"""--time-format utc (RTKLIB rnx2rtkp -t -u): .pos times in UTC under a UTC column title, read
back by coopland report's reader as the same GPST instants."""

from pathlib import Path

import numpy as np

from gnss.solution.output import format_time
from gnss.time import GPSTime
from tools.cli import main
from tools.report.posfile import read_pos

DATA = Path(__file__).resolve().parent.parent / "data"
ROVER, BASE = DATA / "sample_rover.rtcm3", DATA / "sample_base.rtcm3"


def test_utc_is_gpst_minus_the_leap_seconds():
    t = GPSTime(2410, 36000.0)                      # 2026/03/15 10:00:00 GPST, GPST - UTC = 18 s
    assert format_time(t, "ymd") == "2026/03/15 10:00:00.000"
    assert format_time(t, "utc") == "2026/03/15 09:59:42.000"
    assert format_time(GPSTime(1929, 561600.0), "utc") == "2016/12/31 11:59:43.000"   # 17 s then


def test_post_in_utc_reads_back_as_the_same_instants(tmp_path):
    gps, utc = tmp_path / "g.pos", tmp_path / "u.pos"
    assert main(["post", str(ROVER), str(BASE), "--no-progress", "-o", str(gps)]) == 0
    assert main(["post", str(ROVER), str(BASE), "--time-format", "utc", "--no-progress",
                 "-o", str(utc)]) == 0
    lines = utc.read_text().splitlines()
    assert any(ln.startswith("%  UTC ") for ln in lines)
    assert [ln for ln in lines if not ln.startswith("%")][0].startswith("2026/03/15 09:59:42.000")
    a, b = read_pos(str(gps)), read_pos(str(utc))
    assert b.time_scale == "UTC"
    assert np.array_equal(np.asarray(a.t), np.asarray(b.t))


def test_live_writes_utc_too(tmp_path):
    out = tmp_path / "live.pos"
    assert main(["live", "--rover", f"file:{ROVER}?speed=max", "--base", f"file:{BASE}?speed=max",
                 "--time-format", "utc", "--out", f"file:{out}", "--quiet"]) == 0
    rows = [ln for ln in out.read_text().splitlines() if not ln.startswith("%")]
    assert len(rows) == 120 and rows[0].startswith("2026/03/15 09:59:42.000")
