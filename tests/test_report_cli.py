"""``coopland report`` argument handling: outputs written, bad input a clear message."""

import argparse
import json

import pytest

from tools.cli import report as cmd_report

STR24 = ["-4467074.3577", "2683011.9038", "-3667008.2845"]
STR17 = ["-4467102.3061", "2683039.5304", "-3666949.9820"]
REF = "reference/"


def run(argv):
    p = argparse.ArgumentParser(prog="coopland")
    sub = p.add_subparsers(dest="command")
    cmd_report.register(sub)
    a = p.parse_args(["report", *argv])
    return a.func(a)


def test_cli_report_with_truth_and_ref(shared, tmp_path, capsys):
    sol = shared(REF + "str24-str17_kinematic_rtklib-demo5_patched.pos")
    ref = shared(REF + "str24-str17_kinematic_rtklib-demo5_raw.pos")
    out = tmp_path / "r"
    assert run([str(sol), "--truth", *STR24, "--ref", str(ref), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "solution: 1134 epochs, fix 99.3%" in text and "reference: 621 epochs" in text
    s = json.loads((out / "summary.json").read_text())
    assert s["ref"]["epochs"] == 621
    for f in ("summary.json", "errors.csv", "errors_ref.csv", "report.html"):
        assert (out / f).stat().st_size > 0


def test_cli_enu_baseline_with_base(shared, tmp_path):
    sol = shared(REF + "str24-str17_moving-base-enu_rtklib-demo5_patched.pos")
    out = tmp_path / "r"
    run([str(sol), "--truth", *STR24, "--base", *STR17, "-o", str(out)])
    s = json.loads((out / "summary.json").read_text())
    assert round(s["baseline_length_error_m"] * 1e3, 1) == -1.4
    with pytest.raises(ValueError, match="ENU baseline solution"):
        run([str(sol), "--truth", *STR24, "-o", str(out)])


def test_cli_trajectory_truth_and_llh(shared, tmp_path):
    sol = shared(REF + "str24-str17_kinematic_rtklib-demo5_raw.pos")
    truth = shared(REF + "str24-str17_kinematic_rtklib-demo5_patched.pos")
    out = tmp_path / "r"
    run([str(sol), "--truth", str(truth), "-o", str(out)])
    s = json.loads((out / "summary.json").read_text())
    assert s["truth"]["mode"] == "trajectory" and s["epochs"] == 621
    # STR24 as latitude/longitude/height (from its ECEF) gives the same statistics as ECEF.
    run([str(truth), "--truth-llh", "-35.31616643073", "149.01015212819", "802.57905", "-o", str(out)])
    s2 = json.loads((out / "summary.json").read_text())
    assert s2["truth"]["mode"] == "static" and abs(s2["rms_enu_m"][0] - 0.0021888) < 1e-6


def test_cli_bad_inputs(tmp_path, shared):
    empty = tmp_path / "empty.pos"
    empty.write_text("")
    with pytest.raises(ValueError, match="empty.pos: empty file"):
        run([str(empty), "-o", str(tmp_path / "o")])
    with pytest.raises(OSError, match="nothere.pos"):
        run([str(tmp_path / "nothere.pos"), "-o", str(tmp_path / "o")])
    sol = shared(REF + "str24_single_rtklib-demo5.pos")
    with pytest.raises(ValueError, match=r"X Y Z \(ECEF m\) or one trajectory"):
        run([str(sol), "--truth", "1", "2", "-o", str(tmp_path / "o")])
    with pytest.raises(ValueError, match="must be numbers"):
        run([str(sol), "--truth", "a", "b", "c", "-o", str(tmp_path / "o")])
    with pytest.raises(ValueError, match="only one of"):
        run([str(sol), "--truth", *STR24, "--truth-llh", "1", "2", "3", "-o", str(tmp_path / "o")])
    # Latitude and longitude swapped: latitude out of range.
    with pytest.raises(ValueError, match="out of range"):
        run([str(sol), "--truth-llh", "149.0", "-35.3", "802.6", "-o", str(tmp_path / "o")])
    # Latitude sign lost: thousands of km away.
    with pytest.raises(ValueError, match=r"truth is 73\d\d\.\d km from the solution"):
        run([str(sol), "--truth-llh", "35.316", "149.010", "802.6", "-o", str(tmp_path / "o")])


def test_cli_mixed_kinds_each_get_their_truth(shared, tmp_path):
    # ECEF solution next to an ENU-baseline reference: --truth with --base serves both.
    sol = shared(REF + "str24-str17_kinematic_rtklib-demo5_patched.pos")
    ref = shared(REF + "str24-str17_moving-base-enu_rtklib-demo5_patched.pos")
    out = tmp_path / "r"
    run([str(sol), "--truth", *STR24, "--base", *STR17, "--ref", str(ref), "-o", str(out)])
    s = json.loads((out / "summary.json").read_text())
    assert s["truth"]["mode"] == "static" and s["ref"]["truth"]["frame"] == "enu"
    assert round(s["ref"]["baseline_length_error_m"] * 1e3, 1) == -1.4
    assert s["sol_minus_ref"]["stats"] is None and "not compared" in s["sol_minus_ref"]["note"]
