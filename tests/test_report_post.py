"""A solution made by `coopland post` on ../shared/data reads and reports like RTKLIB's."""

import argparse
import json

import numpy as np

from tools.cli import post as cmd_post, report as cmd_report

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


def test_report_of_our_str_rtk_solution_against_the_1006_truth(shared, tmp_path):
    """The STR24/STR17 RTK solution made by `coopland post` from the raw RTCM files, reported
    with --truth from STR24's 1006 position beside RTKLIB's: valid HTML with every plot, and
    summary.json figures equal to a direct computation from the .pos text."""
    import base64
    import io
    import json
    import math

    import numpy as np
    import pytest
    from PIL import Image

    from test_report_reference import _enu_independent, _Page

    rover = shared("swift-gnss-converters/week-rollover-STR24.rtcm3")
    base = shared("swift-gnss-converters/week-rollover-STR17.rtcm3")
    ref = shared("reference/str24-str17_kinematic_rtklib-demo5_patched.pos")
    truth = (-4467074.3577, 2683011.9038, -3667008.2845)
    pos, out = tmp_path / "str.pos", tmp_path / "rep"
    _cli(cmd_post, ["post", str(rover), str(base), "--no-progress", "-o", str(pos)])
    _cli(cmd_report, ["report", str(pos), "--truth", *map(str, truth), "--ref", str(ref),
                      "-o", str(out)])
    page = _Page()
    page.feed((out / "report.html").read_text())
    page.close()
    assert page.errors == [] and page.stack == [] and len(page.imgs) == 4
    for img in page.imgs:
        im = Image.open(io.BytesIO(base64.b64decode(img["src"].split(",", 1)[1], validate=True)))
        assert im.format == "PNG"
        im.verify()
    rows = [ln.split() for ln in pos.read_text().splitlines() if not ln.startswith("%")]
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    xyz = []
    for r in rows:
        lat, lon, h = math.radians(float(r[2])), math.radians(float(r[3])), float(r[4])
        n = a / math.sqrt(1 - e2 * math.sin(lat) ** 2)
        xyz.append(((n + h) * math.cos(lat) * math.cos(lon), (n + h) * math.cos(lat) * math.sin(lon),
                    (n * (1 - e2) + h) * math.sin(lat)))
    enu = _enu_independent(np.array(xyz), np.array(truth))
    q = np.array([int(r[5]) for r in rows])
    fixed = q == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["epochs"] == len(rows) == 1134
    assert s["fix_rate"] == pytest.approx(fixed.mean(), abs=1e-12) and s["fix_rate"] >= 0.99
    assert s["wrong_fix_rate"] == 0.0
    np.testing.assert_allclose(s["rms_enu_m"], np.sqrt((enu[fixed] ** 2).mean(axis=0)), atol=2e-4)
    assert np.hypot(*s["rms_enu_m"][:2]) <= 0.01          # issue 4: horizontal <= 1 cm RMS
    assert s["ref"]["fix_rate"] == pytest.approx(1126 / 1134, abs=1e-9)
