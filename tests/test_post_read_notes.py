"""`coopland post` says what reading its inputs left out (bytes not decoded, records skipped),
on stderr and in the .pos header, instead of only `coopland info` knowing it."""

from pathlib import Path

from gnss.io.reader import read_log
from gnss.io.rinex.obs_writer import write_rinex_obs
from tools.cli import main
from tools.cli.post import read_note

DATA = Path(__file__).resolve().parent.parent / "data"
ROVER, BASE = DATA / "sample_rover.rtcm3", DATA / "sample_base.rtcm3"


def _header(p: Path) -> list[str]:
    return [ln for ln in p.read_text().splitlines() if ln.startswith("% read")]


def test_clean_inputs_give_no_note(tmp_path, capsys):
    out = tmp_path / "o.pos"
    assert main(["post", str(ROVER), str(BASE), "--no-progress", "-o", str(out)]) == 0
    assert "note:" not in capsys.readouterr().err
    assert _header(out) == []


def test_garbage_bytes_in_a_binary_log_are_counted(tmp_path, capsys):
    bad = tmp_path / "rover.rtcm3"
    bad.write_bytes(b"\x00garbage!" * 10 + ROVER.read_bytes())
    out = tmp_path / "o.pos"
    assert main(["post", str(bad), str(BASE), "--no-progress", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    line = f"{bad}: 90 bytes not decoded (at offset 0: bytes outside any frame)"
    assert f"note: {line}; `coopland info` lists them" in err
    assert _header(out) == [f"% read      : {line}; `coopland info` lists them"]


def test_skipped_rinex_observations_are_counted(tmp_path, capsys):
    obs = tmp_path / "rover.obs"
    write_rinex_obs(obs, read_log(ROVER).epochs[:30])
    lines = obs.read_text().splitlines(keepends=True)
    end = next(i for i, ln in enumerate(lines) if "END OF HEADER" in ln)
    sat_line = end + 2          # the first satellite record of the first epoch
    lines[sat_line] = lines[sat_line][:3] + "  garbage garbage garbage" + lines[sat_line][28:]
    obs.write_text("".join(lines))
    d = read_log(obs)
    note = read_note(str(obs), d)
    assert note.startswith(f"{obs}: ") and f"(first: line {sat_line + 1}: " in note
    out = tmp_path / "o.pos"
    # the navigation data from the RTCM log itself
    assert main(["post", str(obs), str(BASE), "--nav", str(ROVER), "--no-progress",
                 "-o", str(out)]) == 0
    err = capsys.readouterr().err
    n = len([p for p in d.problems if p.offset >= 0])
    assert n >= 1 and f"{n} problem" in err and f"line {sat_line + 1}" in err
    assert len(_header(out)) == 1


def test_findings_about_the_whole_log_are_not_data_left_out():
    from gnss.io.events import Problem
    from gnss.io.logdata import LogData

    d = LogData("x", "RINEX", problems=[Problem(-1, "two observation sources")])
    assert d.left_out() == "" and read_note("x", d) == ""


def test_live_warns_of_a_damaged_nav_file(tmp_path, caplog):
    from tools.live import LiveSession

    nav = tmp_path / "nav.rtcm3"
    nav.write_bytes(b"\x00junk" * 4 + ROVER.read_bytes())
    s = LiveSession(rover=f"file:{ROVER}?speed=max", nav=[str(nav)])
    with caplog.at_level("WARNING", logger="coopland.live"):
        s.start()
        s.close()
    assert f"--nav {nav}: 20 bytes not decoded (at offset 0: bytes outside any frame)" in caplog.text
