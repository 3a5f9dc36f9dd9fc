"""`coopland post --start/--end/--interval` (RTKLIB rnx2rtkp -ts/-te/-ti): which rover epochs
are processed, said in the .pos header, and clear errors (gnss.io.window)."""

from pathlib import Path

import pytest

from gnss.io.window import TOLERANCE_S, TimeWindow, parse_gpst
from gnss.time import GPSTime
from tools.cli import main

DATA = Path(__file__).resolve().parent.parent / "data"
ROVER, BASE = DATA / "sample_rover.rtcm3", DATA / "sample_base.rtcm3"   # 2410 36000..36119, 1 Hz


@pytest.mark.parametrize("text", ["2026/03/15 10:00:30", "2026/03/15 10:00:30.0",
                                  "2026-03-15T10:00:30", "2026-03-15 10:00:30.000", "2410:36030",
                                  " 2410:36030.0 "])
def test_the_forms_of_a_time(text):
    assert parse_gpst(text) == GPSTime(2410, 36030.0)


def test_a_date_alone_is_its_midnight():
    assert parse_gpst("2026/03/15") == parse_gpst("2026-03-15T00:00:00") == GPSTime(2410, 0.0)


@pytest.mark.parametrize("text, match", [
    ("garbage", "not a GPST time; use YYYY/MM/DD HH:MM:SS"),
    ("2026/13/15 10:00:00", "not a GPST time"),
    ("2410:604800", "0 <= TOW < 604800"),
    ("2410:x", "WEEK:TOW"),
])
def test_bad_times_name_the_option_and_the_forms(text, match):
    with pytest.raises(ValueError, match=match) as e:
        parse_gpst(text, "--start")
    assert str(e.value).startswith(f"--start {text!r}")


def test_the_interval_keeps_multiples_of_gps_time_within_the_tolerance():
    w = TimeWindow(interval_s=30.0)
    assert w.keeps(GPSTime(2410, 36030.0)) and w.keeps(GPSTime(2410, 36030.0 + 0.9 * TOLERANCE_S))
    assert w.keeps(GPSTime(2410, 36030.0 - 0.9 * TOLERANCE_S))
    assert not w.keeps(GPSTime(2410, 36031.0)) and not w.keeps(GPSTime(2410, 36030.0 + 2 * TOLERANCE_S))
    # start and end both included, to the tolerance
    w = TimeWindow(GPSTime(2410, 10.0), GPSTime(2410, 20.0))
    assert w.keeps(GPSTime(2410, 10.0 - 0.5 * TOLERANCE_S)) and w.keeps(GPSTime(2410, 20.0))
    assert not w.keeps(GPSTime(2410, 9.0)) and not w.keeps(GPSTime(2410, 21.0))
    assert TimeWindow().everything and TimeWindow().describe() == ""


def _epoch_tows(p: Path) -> list[float]:
    return [float(ln.split()[1]) for ln in p.read_text().splitlines() if not ln.startswith("%")]


def test_rtk_from_start_to_end(tmp_path, capsys):
    out = tmp_path / "w.pos"
    assert main(["post", str(ROVER), str(BASE), "--start", "2026/03/15 10:00:30", "--end", "2410:36060",
                 "--no-progress", "-o", str(out)]) == 0
    note = "window    : 2026/03/15 10:00:30.0 .. 2026/03/15 10:01:00.0 GPST: 31 of 120 rover epochs"
    assert note in capsys.readouterr().err
    head = out.read_text().splitlines()
    assert f"% {note}" in head
    assert "% obs start : 2026/03/15 10:00:30.0 GPST (week2410  36030.0s)" in head
    assert _epoch_tows(out) == [36030.0 + k for k in range(31)]


def test_rtk_every_10_s(tmp_path):
    out = tmp_path / "i.pos"
    assert main(["post", str(ROVER), str(BASE), "--interval", "10", "--no-progress", "-o", str(out)]) == 0
    assert _epoch_tows(out) == [36000.0 + 10 * k for k in range(12)]
    # the sample's loss-of-lock flags in left-out epochs are carried (see the last test)
    assert any(ln.startswith("% window    : every 10 s: 12 of 120 rover epochs; ") and
               ln.endswith("loss-of-lock flags of left-out epochs carried to the signal's next "
                           "epoch used") for ln in out.read_text().splitlines())


def test_single_point_and_the_baseline_mode_too(tmp_path):
    out = tmp_path / "s.pos"
    assert main(["post", str(ROVER), "--start", "2410:36100", "--no-progress", "-o", str(out)]) == 0
    assert _epoch_tows(out) == [36100.0 + k for k in range(20)]
    out = tmp_path / "b.pos"
    assert main(["post", str(ROVER), str(BASE), "--mode", "baseline", "--interval", "30",
                 "--no-progress", "-o", str(out)]) == 0
    head = out.read_text().splitlines()
    assert any(ln.startswith("% window    : every 30 s: 4 of 120 rover epochs") for ln in head)
    assert any(ln.startswith("% window    : every 30 s: 4 of 120 base epochs") for ln in head)
    assert _epoch_tows(out) == [36000.0, 36030.0, 36060.0, 36090.0]


@pytest.mark.parametrize("args, match", [
    (["--start", "2030/01/01 00:00:00"], "sample_rover.rtcm3: no epochs in 2030/01/01 00:00:00.0 .. the end "
                                         "GPST \\(the log runs 2026-03-15T10:00:00.000 .. "
                                         "2026-03-15T10:01:59.000 GPST\\)"),
    (["--start", "2410:36100", "--end", "2410:36050"], "--end '2410:36050' is before --start '2410:36100'"),
    (["--interval", "0"], "--interval 0: must be > 0 s"),
    (["--end", "tomorrow"], "--end 'tomorrow': not a GPST time"),
])
def test_errors_are_one_line_naming_the_option(tmp_path, capsys, args, match):
    import re

    out = tmp_path / "e.pos"
    assert main(["post", str(ROVER), str(BASE), *args, "--no-progress", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert re.search(match, err), err
    assert "Traceback" not in err and not out.exists()


def test_a_batch_job_takes_the_window_as_an_option(tmp_path):
    man = tmp_path / "jobs.csv"
    man.write_text(f"name,rover,base,options\nw,{ROVER},{BASE},--interval 20\n")
    assert main(["post", "--batch", str(man), "-o", str(tmp_path / "out")]) == 0
    assert _epoch_tows(tmp_path / "out" / "w.pos") == [36000.0 + 20 * k for k in range(6)]


def test_a_slip_flagged_in_a_left_out_epoch_reaches_the_next_kept_one():
    """The slip tests compare kept epochs only: a loss-of-lock flag of an epoch the interval
    leaves out is set on the signal's next kept epoch (a copy; the log's epochs untouched)."""
    import copy

    from gnss.io.reader import read_log
    from gnss.obs import LLI_SLIP

    eps = copy.deepcopy(read_log(ROVER).epochs[:25])        # 36000 .. 36024
    for ep in eps:                                         # the sample's own flags off
        for so in ep.sats.values():
            for sig in so.signals.values():
                sig.lli &= ~LLI_SLIP
    sat = sorted(eps[13].sats)[0]
    code = sorted(eps[13].sats[sat].signals)[0]
    eps[13].sats[sat].signals[code].lli |= LLI_SLIP        # at 36013, left out by --interval 10
    kept, carried = TimeWindow(interval_s=10.0).select(eps)
    assert [e.time.tow for e in kept] == [36000.0, 36010.0, 36020.0] and carried == 1
    assert kept[2].signal(sat, code).lli & LLI_SLIP        # 36020: the next kept epoch
    assert not eps[20].signal(sat, code).lli & LLI_SLIP    # a copy: the log's epoch untouched
    assert not kept[1].signal(sat, code).lli & LLI_SLIP and kept[0] is eps[0]
    # a flag before the first kept epoch concerns no ambiguity of the run: not carried
    eps[13].sats[sat].signals[code].lli &= ~LLI_SLIP
    eps[7].sats[sat].signals[code].lli |= LLI_SLIP         # 36007, before the first kept 36010
    kept, carried = TimeWindow(start=eps[5].time, interval_s=10.0).select(eps)
    assert [e.time.tow for e in kept] == [36010.0, 36020.0] and carried == 0
    assert not kept[0].signal(sat, code).lli & LLI_SLIP
