"""``coopland post`` (tools/cli/post.py) end to end on small real files."""

import argparse

import numpy as np
import pytest

from tools.cli import post as cmd_post


def _run(argv):
    p = argparse.ArgumentParser(prog="coopland")
    sub = p.add_subparsers(dest="command")
    cmd_post.register(sub)
    args = p.parse_args(["post"] + argv)
    return args.func(args)


def test_post_rinex_with_nav_option(shared, tmp_path):
    from tools.report.posfile import read_pos

    out = tmp_path / "sept.pos"
    nmea = tmp_path / "sept.nmea"
    rc = _run([str(shared("cssrlib/SEPT078M1.21O")), "--nav", str(shared("cssrlib/SEPT078M.21P")),
               "--systems", "G,E,J", "--elev-mask", "15", "--no-progress", "--nmea", str(nmea),
               "-o", str(out)])
    assert rc == 0
    pos = read_pos(out)
    assert len(pos) == 60 and set(pos.q) == {5}
    truth = np.array([-3962108.673, 3381309.574, 3668678.638])
    assert np.sqrt(np.mean(np.sum((pos.xyz - truth) ** 2, axis=1))) < 3.0
    text = out.read_text()
    assert "% inp file  : " in text and "elev mask : 15 deg" in text
    assert nmea.read_text().count("$GPGGA") == 60


def test_post_finds_sibling_rinex2_nav(shared, tmp_path):
    out = tmp_path / "r.pos"
    assert _run([str(shared("rtklib/rinex/07590920.05o")), "--pos-format", "xyz",
                 "--time-format", "ymd", "--no-progress", "-o", str(out)]) == 0
    lines = [ln for ln in out.read_text().splitlines() if not ln.startswith("%")]
    assert len(lines) == 120 and lines[0].startswith("2005/04/02 00:00:")


def test_post_errors_are_clear(shared, tmp_path):
    with pytest.raises(ValueError, match="--systems"):
        _run([str(shared("rtklib/rinex/07590920.05o")), "--systems", "G,X", "-o",
              str(tmp_path / "x.pos")])
    with pytest.raises(OSError, match="nope.ubx"):
        _run([str(tmp_path / "nope.ubx"), "-o", str(tmp_path / "x.pos"), "--no-progress"])
    with pytest.raises(ValueError, match="no ephemerides"):
        _run([str(shared("pyubx2/pygpsdata-RXMRAWX.log")), "-o", str(tmp_path / "x.pos"),
              "--no-progress"])


def test_post_baseline_mode(shared, tmp_path, capsys):
    from tools.report.posfile import read_pos

    out = tmp_path / "b.pos"
    assert _run([str(shared("rtklib/rinex/07590920.05o")), "--mode", "baseline", "--base",
                 str(shared("rtklib/rinex/30400920.05o")), "--no-progress", "-o", str(out)]) == 0
    pos = read_pos(out)
    assert pos.kind == "enu" and len(pos) == 120
    length = np.linalg.norm(pos.xyz, axis=1)
    assert abs(length.mean() - 3300.0) < 100.0  # README: 3.3 km baseline
    assert length.std() < 2.0
    assert "Haversine" in capsys.readouterr().err
    with pytest.raises(ValueError, match="--base"):
        _run([str(shared("rtklib/rinex/07590920.05o")), "--mode", "baseline", "-o", str(out)])


def test_post_smoothing_default_and_no_smoothing(shared, tmp_path):
    from tools.report.posfile import read_pos

    truth = np.array([-3962108.673, 3381309.574, 3668678.638])
    args = [str(shared("cssrlib/SEPT078M1.21O")), "--nav", str(shared("cssrlib/SEPT078M.21P")),
            "--no-progress"]
    std = {}
    for name, extra in (("smooth", []), ("raw", ["--no-smoothing"])):
        out = tmp_path / f"{name}.pos"
        assert _run(args + extra + ["-o", str(out)]) == 0
        pos = read_pos(out)
        assert len(pos) == 60
        assert np.sqrt(np.mean(np.sum((pos.xyz - truth) ** 2, axis=1))) < 1.5
        std[name] = np.linalg.norm(pos.xyz.std(axis=0))
        head = out.read_text()
        assert ("smoothing : off" in head) == (name == "raw")
    # measured (ENU std): 3-D scatter 0.59 m raw -> 0.26 m smoothed over this minute
    assert std["smooth"] < 0.6 * std["raw"], std
