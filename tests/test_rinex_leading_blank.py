"""RINEX files with blank lines before their first header line (RTKLIB reads them): read, the
lines counted, and the header's line numbers those of the file. Made from the bundled sample,
so these run without ../shared."""

from pathlib import Path

from gnss.io.reader import read_log
from gnss.io.rinex.nav_reader import read_rinex_nav
from gnss.io.rinex.nav_writer import write_rinex_nav
from gnss.io.rinex.obs_reader import read_rinex_obs
from gnss.io.rinex.obs_writer import write_rinex_obs
from tools.cli import main

DATA = Path(__file__).resolve().parent.parent / "data"


def _rinex(tmp_path):
    log = read_log(DATA / "sample_rover.rtcm3")
    obs, nav = tmp_path / "rover.obs", tmp_path / "rover.nav"
    write_rinex_obs(obs, log.epochs[:20])
    write_rinex_nav(nav, log.nav)
    return obs, nav


def _prepend(src: Path, dst: Path, text: str) -> Path:
    dst.write_text(text + src.read_text())
    return dst


def test_observation_file_after_blank_lines(tmp_path):
    obs, _ = _rinex(tmp_path)
    ref = read_rinex_obs(obs)
    got = read_rinex_obs(_prepend(obs, tmp_path / "b.obs", "\n   \n\n"))
    assert [e.time.seconds for e in got.epochs] == [e.time.seconds for e in ref.epochs]
    assert [e.sats for e in got.epochs] == [e.sats for e in ref.epochs]
    assert [(r.line, r.reason) for r in got.rejects] == \
        [(1, "3 blank lines before the RINEX VERSION / TYPE line skipped")]
    assert got.header.n_header_lines == ref.header.n_header_lines + 3


def test_header_rejects_keep_the_file_line_numbers(tmp_path):
    obs, _ = _rinex(tmp_path)
    lines = obs.read_text().splitlines(keepends=True)
    # a malformed optional header line right after the version line (file line 2 of the
    # original, line 4 once two blank lines precede it)
    bad = f"{'not a position':<60}{'APPROX POSITION XYZ':<20}\n"
    src = tmp_path / "bad.obs"
    src.write_text(lines[0] + bad + "".join(lines[1:]))
    ref = [r.line for r in read_rinex_obs(src).rejects]
    got = read_rinex_obs(_prepend(src, tmp_path / "bad_b.obs", "\n\n"))
    assert ref == [2]
    assert [r.line for r in got.rejects] == [1, 4]


def test_navigation_file_after_a_blank_line(tmp_path):
    _, nav = _rinex(tmp_path)
    ref = read_rinex_nav(nav)
    got = read_rinex_nav(_prepend(nav, tmp_path / "b.nav", "\n"))
    assert got.records == ref.records and sum(got.records.values()) > 0
    assert [(r.line, r.reason) for r in got.rejects] == \
        [(1, "1 blank line before the RINEX VERSION / TYPE line skipped")]


def test_post_reads_them_and_says_so(tmp_path, capsys):
    obs, nav = _rinex(tmp_path)
    b_obs = _prepend(obs, tmp_path / "b.obs", "\n\n")
    b_nav = _prepend(nav, tmp_path / "b.nav", "\n")
    a, b = tmp_path / "a.pos", tmp_path / "b.pos"
    assert main(["post", str(obs), "--nav", str(nav), "--mode", "single", "--no-progress",
                 "-o", str(a)]) == 0
    capsys.readouterr()
    assert main(["post", str(b_obs), "--nav", str(b_nav), "--mode", "single", "--no-progress",
                 "-o", str(b)]) == 0
    err = capsys.readouterr().err
    assert "2 blank lines before the RINEX VERSION / TYPE line skipped" in err
    data = lambda p: [ln for ln in p.read_text().splitlines() if not ln.startswith("%")]  # noqa: E731
    assert data(a) == data(b) and len(data(a)) == 20
