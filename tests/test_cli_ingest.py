"""`coopland info` / `convert` as a user runs them: real logs, bad input, machine-readable output."""

import json
import os
import subprocess
import sys

import pytest

from tools.cli import main

SW = "swift-gnss-converters/"


def run_cli(args, capsys):
    rc = main(args)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_info_json_keys_and_values(shared, capsys):
    p = shared(SW + "week-rollover-STR24.rtcm3")
    rc, out, err = run_cli(["info", str(p), "--json"], capsys)
    assert rc == 0
    s = json.loads(out)
    for k in ("epochs", "first_epoch", "last_epoch", "messages", "ephemerides", "station_ecef_m",
              "rejected_bytes", "rejects"):
        assert k in s
    assert s["epochs"] == 1134
    assert s["first_epoch"] == "2018-07-14T23:50:09.000"
    assert s["last_epoch"] == "2018-07-15T00:09:02.000"
    assert s["messages"]["RTCM 1074"] == 1133
    assert s["station_ecef_m"] == pytest.approx([-4467074.3577, 2683011.9038, -3667008.2845])
    assert s["rejected_bytes"] == sum(r["length"] for r in s["rejects"]) > 0
    assert set(s["systems"]) == set("GRECJ")


def test_info_text_lists_rejects(shared, capsys):
    p = shared("rtklib/rcvraw/GMSD7_20121014.rtcm3")
    rc, out, _ = run_cli(["info", str(p)], capsys)
    assert rc == 0
    assert "truncated frame at end of data" in out and "observation epochs: 257" in out


@pytest.mark.parametrize("content,needle", [
    (None, "no such file"),
    ("dir", "is a directory"),
])
def test_bad_paths_give_clear_errors(tmp_path, capsys, content, needle):
    p = tmp_path / "x.rtcm3"
    if content == "dir":
        p.mkdir()
    rc, out, err = run_cli(["info", str(p)], capsys)
    assert rc == 2 and needle in err and str(p) in err and "Traceback" not in err


def test_empty_and_garbage_files_are_reported_not_raised(tmp_path, capsys):
    e = tmp_path / "empty.ubx"
    e.write_bytes(b"")
    rc, out, _ = run_cli(["info", str(e), "--json"], capsys)
    assert rc == 0 and json.loads(out)["epochs"] == 0
    g = tmp_path / "garbage.bin"
    g.write_bytes(os.urandom(5000))
    rc, out, _ = run_cli(["info", str(g), "--json"], capsys)
    s = json.loads(out)
    assert rc == 0 and s["rejected_bytes"] >= 4900


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_unreadable_file(tmp_path, capsys):
    p = tmp_path / "locked.ubx"
    p.write_bytes(b"\xb5\x62")
    p.chmod(0)
    rc, _, err = run_cli(["info", str(p)], capsys)
    assert rc == 2 and "not readable" in err


def test_bad_time_hint(shared, capsys):
    p = shared(SW + "trimble.rtcm")
    rc, _, err = run_cli(["info", str(p), "--time-hint", "14/07/2018"], capsys)
    assert rc == 2 and "time hint" in err


def test_flipped_bits_and_truncation_in_a_real_log(shared, tmp_path, capsys):
    """Damage in the middle of STR24: the damaged frames are rejected with offsets, every other
    message is still decoded (counts drop only by the damaged frames)."""
    data = bytearray(shared(SW + "week-rollover-STR24.rtcm3").read_bytes())
    clean = len(data)
    for off in (100_000, 400_000, 800_000):
        data[off] ^= 0x10
    data = data[:clean - 5000]
    p = tmp_path / "damaged.rtcm3"
    p.write_bytes(bytes(data))
    rc, out, _ = run_cli(["info", str(p), "--json", "--time-hint", "2018-07-14"], capsys)
    s = json.loads(out)
    rc0, out0, _ = run_cli(["info", str(shared(SW + "week-rollover-STR24.rtcm3")), "--json"], capsys)
    s0 = json.loads(out0)
    lost = sum(s0["messages"].values()) - sum(s["messages"].values())
    assert 3 <= lost <= 3 + 40            # 3 damaged frames + the cut-off tail
    offs = [r["offset"] for r in s["rejects"]]
    for off in (100_000, 400_000, 800_000):
        assert any(o <= off < o + r["length"] for o, r in zip(offs, s["rejects"]))
    assert s["epochs"] >= s0["epochs"] - 10


def test_convert_writes_rinex_that_reads_back(shared, tmp_path, capsys):
    p = shared(SW + "week-rollover-STR24.rtcm3")
    rc, out, _ = run_cli(["convert", str(p), "-o", str(tmp_path)], capsys)
    assert rc == 0
    obs = tmp_path / "week-rollover-STR24_MO.rnx"
    nav = tmp_path / "week-rollover-STR24_MN.rnx"
    assert obs.exists() and "wrote" in out
    from gnss.io.reader import read_log
    a, b = read_log(p), read_log(obs)
    assert len(a.epochs) == len(b.epochs)
    assert b.station_ecef == pytest.approx(a.station_ecef, abs=1e-3)
    for ea, eb in zip(a.epochs[::97], b.epochs[::97]):
        assert ea.time == eb.time
        for sat, so in ea.sats.items():
            for code, s in so.signals.items():
                t = eb.signal(sat, code)
                assert t is not None, (ea.time, sat, code)
                if s.pr == s.pr:
                    assert t.pr == pytest.approx(s.pr, abs=1e-3)
                if s.cp == s.cp:
                    assert t.cp == pytest.approx(s.cp, abs=1e-3)
    if nav.exists():
        assert len(read_log(nav).nav) == len(a.nav)


def test_every_subcommand_has_help():
    out = subprocess.run([sys.executable, "-m", "tools.cli", "--help"], capture_output=True,
                         text=True, check=True).stdout
    cmds = [c for c in ("info", "convert", "post", "report") if c in out]
    assert {"info", "convert"} <= set(cmds)
    for c in cmds:
        r = subprocess.run([sys.executable, "-m", "tools.cli", c, "--help"], capture_output=True,
                           text=True)
        assert r.returncode == 0 and "usage" in r.stdout


def test_gnss_does_not_import_higher_layers():
    code = ("import sys, gnss.io.reader, gnss.io.rinex, gnss.io.ubx, gnss.io.rtcm.decoder, gnss.io.framing;"
            "import pkgutil, importlib, gnss;"
            "[importlib.import_module(m.name) for m in pkgutil.walk_packages(gnss.__path__, 'gnss.')];"
            "bad=[m for m in sys.modules if m.split('.')[0] in ('control','estimation','tools')];"
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
