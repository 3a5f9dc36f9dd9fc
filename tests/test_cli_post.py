"""`coopland post` as a user runs it on the bundled sample: SPP, RTK and moving-base, then report."""

import json

import numpy as np

from tools.cli import main
from tools.report import read_pos

from conftest import ROOT

DATA = ROOT / "data"


def test_rtk_on_the_bundled_sample_is_fixed_and_accurate(tmp_path, capsys):
    out = tmp_path / "sub" / "rtk.pos"          # the folder is created
    rc = main(["post", str(DATA / "sample_rover.rtcm3"), str(DATA / "sample_base.rtcm3"),
               "--no-progress", "-o", str(out)])
    assert rc == 0
    sol = read_pos(out)
    assert len(sol.t) == 120 and np.mean(sol.q == 1) >= 0.95
    rc = main(["report", str(out), "--truth", str(DATA / "sample_truth.pos"),
               "-o", str(tmp_path / "rep")])
    assert rc == 0
    s = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert s["fix_rate"] >= 0.95 and s["wrong_fix_rate"] == 0.0
    assert max(s["rms_enu_m"]) < 0.02


def test_moving_base_enu_baseline_on_the_sample(tmp_path, capsys):
    out = tmp_path / "mb.pos"
    rc = main(["post", str(DATA / "sample_rover.rtcm3"), str(DATA / "sample_base.rtcm3"),
               "--mode", "moving-base", "--enu", "--no-progress", "-o", str(out)])
    assert rc == 0
    sol = read_pos(out)
    assert sol.kind == "enu"
    truth = np.loadtxt(DATA / "sample_truth.csv", delimiter=",", skiprows=1)
    length = np.linalg.norm(truth[:, 2:5] - truth[:, 5:8], axis=1)
    fixed = sol.q == 1
    assert fixed.mean() >= 0.95
    assert np.abs(np.linalg.norm(sol.xyz[fixed], axis=1) - length[fixed]).max() < 0.03


def test_relative_modes_need_a_base(capsys):
    rc = main(["post", str(DATA / "sample_rover.rtcm3"), "--mode", "kinematic", "-o", "x.pos"])
    err = capsys.readouterr().err
    assert rc == 2 and "needs a BASE log" in err


def test_single_mode_is_the_default_without_base(tmp_path, capsys):
    out = tmp_path / "spp.pos"
    assert main(["post", str(DATA / "sample_base.rtcm3"), "--no-progress", "-o", str(out)]) == 0
    sol = read_pos(out)
    assert len(sol.t) == 120 and set(sol.q.tolist()) == {5}
