"""A solution made by `coopland post` on ../shared/data reads and reports like RTKLIB's."""

import argparse
import json

import numpy as np

from tools import cmd_post, cmd_report

SEPT = ["-3962108.673", "3381309.574", "3668678.638"]   # surveyed rover position (data README)


def _cli(module, argv):
    p = argparse.ArgumentParser(prog="coopland")
    module.register(p.add_subparsers(dest="command"))
    a = p.parse_args(argv)
    return a.func(a)


def test_report_of_our_spp_solution_next_to_rtklib(shared, tmp_path):
    obs = shared("cssrlib/SEPT078M1.21O")
    nav = shared("cssrlib/SEPT078M.21P")
    rtk = shared("reference/sept078-3034_kinematic_rtklib-demo5.pos")
    pos = tmp_path / "spp.pos"
    _cli(cmd_post, ["post", str(obs), "--nav", str(nav), "--no-progress", "-o", str(pos)])
    out = tmp_path / "rep"
    _cli(cmd_report, ["report", str(pos), "--truth", *SEPT, "--ref", str(rtk), "-o", str(out)])
    s = json.loads((out / "summary.json").read_text())
    assert s["bad_lines"] == 0 and s["epochs"] == 60 and s["format"] == "llh"
    assert set(s["stats"]["by_status"]) == {"single"} and s["fix_rate"] == 0.0
    # A dual-frequency SPP lands within metres of the surveyed point; the RTK reference within cm.
    assert 0.05 < s["stats"]["overall"]["rms_3d_m"] < 5.0
    assert s["ref"]["stats"]["by_status"]["fix"]["rms_3d_m"] < 0.01
    d = s["sol_minus_ref"]
    assert d["common_epochs"] == 60
    # sol - ref at common epochs equals (sol - truth) - (ref - truth): the two error series agree.
    csv_sol = np.genfromtxt(out / "errors.csv", delimiter=",", names=True, dtype=None, encoding=None)
    csv_ref = np.genfromtxt(out / "errors_ref.csv", delimiter=",", names=True, dtype=None, encoding=None)
    diff_e = csv_sol["e_m"] - csv_ref["e_m"]
    assert abs(d["stats"]["mean_enu_m"][0] - diff_e.mean()) < 1e-4
