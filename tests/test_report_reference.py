"""The five RTKLIB demo5 solutions of ../shared/data/reference reproduce the figures of its
README, and the full report of the STR24/STR17 solution is a valid self-contained page."""

import base64
import io
import json
import math
from html.parser import HTMLParser

import numpy as np
import pytest
from PIL import Image

from tools.report import make_report, read_pos, truth_baseline, truth_ecef

STR24 = [-4467074.3577, 2683011.9038, -3667008.2845]
STR17 = [-4467102.3061, 2683039.5304, -3666949.9820]
SEPT = [-3962108.673, 3381309.574, 3668678.638]
REF = "reference/"


def mm(v):
    return [x * 1e3 for x in v]


def test_all_reference_files_parse(shared):
    expect = {  # file: (epochs, fixed, kind)
        "str24-str17_kinematic_rtklib-demo5_raw.pos": (621, 613, "ecef"),
        "str24-str17_kinematic_rtklib-demo5_patched.pos": (1134, 1126, "ecef"),
        "str24-str17_moving-base-enu_rtklib-demo5_patched.pos": (1126, 1118, "enu"),
        "str24_single_rtklib-demo5.pos": (1134, 0, "ecef"),
        "sept078-3034_kinematic_rtklib-demo5.pos": (60, 52, "ecef"),
    }
    for name, (n, nfix, kind) in expect.items():
        s = read_pos(shared(REF + name))
        assert (len(s), int((s.q == 1).sum()), s.kind) == (n, nfix, kind), name
        assert s.bad_lines == [] and s.time_scale == "GPST"


def test_patched_kinematic_figures(shared):
    rep = make_report(shared(REF + "str24-str17_kinematic_rtklib-demo5_patched.pos"), truth_ecef(STR24))
    s = rep.summary
    assert s["epochs"] == 1134 and round(100 * s["fix_rate"], 1) == 99.3
    assert s["wrong_fix_rate"] == 0.0
    e, n, u = mm(s["rms_enu_m"])
    assert (round(e, 1), round(n, 1), round(u)) == (2.2, 2.8, 44)


def test_raw_kinematic_figures(shared):
    rep = make_report(shared(REF + "str24-str17_kinematic_rtklib-demo5_raw.pos"), truth_ecef(STR24))
    assert rep.stats.epochs == 621 and rep.stats.fix_epochs == 613
    e, n, u = mm(rep.summary["rms_enu_m"])
    assert (round(e, 1), round(n, 1), round(u)) == (2.3, 2.5, 42)


def test_moving_base_enu_length_error(shared):
    rep = make_report(shared(REF + "str24-str17_moving-base-enu_rtklib-demo5_patched.pos"),
                      truth_baseline(STR24, STR17))
    assert rep.stats.fix_epochs == 1118 and rep.stats.epochs == 1126
    assert round(rep.summary["baseline_length_error_m"] * 1e3, 1) == -1.4
    assert rep.stats.baseline.expected_length_m == pytest.approx(70.310, abs=5e-4)
    # Only the length is known (no truth vector): the same figure from --baseline-length.
    rep2 = make_report(shared(REF + "str24-str17_moving-base-enu_rtklib-demo5_patched.pos"), None,
                       baseline_length_m=float(np.linalg.norm(np.subtract(STR24, STR17))))
    assert rep2.summary["baseline_length_error_m"] == pytest.approx(rep.summary["baseline_length_error_m"])


def test_single_point_figures(shared):
    rep = make_report(shared(REF + "str24_single_rtklib-demo5.pos"), truth_ecef(STR24))
    ov = rep.stats.overall
    assert [round(v, 2) for v in ov.rms_enu_m] == [0.20, 0.94, 4.03]
    assert round(ov.rms_3d_m, 2) == 4.14
    assert rep.summary["rms_enu_m"] is None and rep.summary["fix_rate"] == 0.0
    assert rep.summary["ttff_s"] is None


def test_sept_short_baseline_figures(shared):
    rep = make_report(shared(REF + "sept078-3034_kinematic_rtklib-demo5.pos"), truth_ecef(SEPT))
    st = rep.stats
    assert st.fix_epochs == 52 and round(100 * st.fix_rate, 1) == 86.7
    assert st.first_fix_epoch == 9 and st.ttff_s == 8.0
    e, n, u = mm(rep.summary["rms_enu_m"])
    assert (round(e, 1), round(n, 1), round(u, 1)) == (0.8, 1.1, 2.8)


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.stack, self.imgs, self.errors = [], [], []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.imgs.append(dict(attrs))
        elif tag not in ("meta", "br", "link"):
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1:] or 'nothing'}")
        else:
            self.stack.pop()


def _enu_independent(xyz, ref):
    """ENU of ECEF points about ``ref``, written out here rather than taken from gnss.geodesy."""
    x, y, z = ref
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    p = math.hypot(x, y)
    lat = math.atan2(z, p * (1 - e2))
    for _ in range(20):
        nrad = a / math.sqrt(1 - e2 * math.sin(lat) ** 2)
        h = p / math.cos(lat) - nrad
        lat = math.atan2(z, p * (1 - e2 * nrad / (nrad + h)))
    lon = math.atan2(y, x)
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    r = np.array([[-so, co, 0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])
    return (np.asarray(xyz) - ref) @ r.T


def test_full_report_html_and_summary(shared, tmp_path):
    sol_path = shared(REF + "str24-str17_kinematic_rtklib-demo5_patched.pos")
    ref_path = shared(REF + "str24-str17_kinematic_rtklib-demo5_raw.pos")
    out = tmp_path / "rep"
    make_report(sol_path, truth_ecef(STR24), ref_path, out_dir=out)
    page = _Page()
    page.feed((out / "report.html").read_text())
    page.close()
    assert page.errors == [] and page.stack == []
    assert len(page.imgs) == 4
    for img in page.imgs:
        src = img["src"]
        assert src.startswith("data:image/png;base64,")
        im = Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1], validate=True)))
        assert im.format == "PNG" and im.size[0] > 300 and im.size[1] > 200
        im.verify()
    # summary.json against a direct computation from the raw file.
    s = json.loads((out / "summary.json").read_text())
    rows = [ln.split() for ln in sol_path.read_text().splitlines() if not ln.startswith("%")]
    xyz = np.array([[float(v) for v in r[2:5]] for r in rows])
    q = np.array([int(r[5]) for r in rows])
    enu = _enu_independent(xyz, np.array(STR24))
    fixed = q == 1
    d3 = np.linalg.norm(enu, axis=1)
    assert s["epochs"] == len(rows)
    assert s["fix_rate"] == pytest.approx(fixed.mean(), abs=1e-12)
    assert s["wrong_fix_rate"] == pytest.approx(np.mean(d3[fixed] > 0.10), abs=1e-12)
    np.testing.assert_allclose(s["rms_enu_m"], np.sqrt((enu[fixed] ** 2).mean(axis=0)), atol=1e-7)
    assert s["cep95_h_m"] == pytest.approx(np.percentile(np.hypot(enu[:, 0], enu[:, 1]), 95), abs=1e-7)
    assert s["max_3d_m"] == pytest.approx(d3.max(), abs=1e-7)
    assert s["ttff_s"] == float(np.argmax(fixed))   # 1 Hz without gaps
    assert s["ref"]["epochs"] == 621 and s["sol_minus_ref"]["common_epochs"] == 621
    # the per-epoch CSV holds every evaluated epoch
    csv = (out / "errors.csv").read_text().splitlines()
    assert len(csv) == len(rows) + 1 and csv[0].startswith("t_gpst_s,week,tow_s,time_gpst,status")
    assert csv[1].split(",")[3] == "2018-07-14 23:50:09"


def test_partial_file_reported_with_bad_lines(shared, tmp_path):
    text = shared(REF + "sept078-3034_kinematic_rtklib-demo5.pos").read_text().splitlines()
    # Break two data lines (file lines 20 and 30) and cut the last line in half.
    text[19] = text[19][:30]
    text[29] = text[29].replace(" 1  21", " x  21")
    text[-1] = text[-1][:25]
    p = tmp_path / "partial.pos"
    p.write_text("\n".join(text) + "\n")
    rep = make_report(p, truth_ecef(SEPT), out_dir=tmp_path / "out")
    s = rep.summary
    assert s["bad_lines"] == 3 and [b["line"] for b in s["bad_line_list"]] == [20, 30, len(text)]
    assert s["epochs"] == 57
    html = (tmp_path / "out" / "report.html").read_text()
    assert "3 malformed line(s) skipped" in html and f"partial.pos:30" in html
