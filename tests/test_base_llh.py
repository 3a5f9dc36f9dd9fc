"""--base-llh LAT LON HGT (RTKLIB rnx2rtkp -l): the base position as WGS84 latitude, longitude
and ellipsoidal height, in post and live alike."""

import math
from argparse import Namespace
from pathlib import Path

import numpy as np
import pytest

from gnss.geodesy import ecef_to_geodetic
from gnss.io.reader import read_log
from tools.cli import main
from tools.cli.post_options import base_llh_to_ecef

DATA = Path(__file__).resolve().parent.parent / "data"
ROVER, BASE = DATA / "sample_rover.rtcm3", DATA / "sample_base.rtcm3"


def _station_llh():
    st = next(s for s in read_log(BASE).stations.values() if s.ecef is not None)
    lat, lon, h = ecef_to_geodetic(np.array(st.ecef))
    return np.array(st.ecef), [math.degrees(lat), math.degrees(lon), float(h)]


def test_llh_becomes_the_ecef_position():
    ecef, llh = _station_llh()
    a = Namespace(base_llh=llh, base_pos=None)
    base_llh_to_ecef(a)
    assert np.allclose(a.base_pos, ecef, atol=1e-6)
    base_llh_to_ecef(a)   # the checks run again on a batch job: not "given twice"
    assert np.allclose(a.base_pos, ecef, atol=1e-6)


@pytest.mark.parametrize("extra, match", [
    (["--base-llh", "95", "0", "0"], "--base-llh 95 0 0: latitude must be in \\[-90, 90\\] deg"),
    (["--base-llh", "63", "400", "0"], "longitude must be in"),
    (["--base-llh", "63", "10", "nan"], "expected finite numbers"),
    (["--base-llh", "63", "10", "1e6"], "height must be in"),
    (["--base-llh", "63", "10", "0", "--base-pos", "1", "2", "3"], "give the base position once"),
])
def test_bad_values_are_one_line_errors(tmp_path, capsys, extra, match):
    import re

    assert main(["post", str(ROVER), str(BASE), *extra, "--no-progress", "-o", str(tmp_path / "o.pos")]) == 2
    err = capsys.readouterr().err
    assert re.search(match, err) and "Traceback" not in err, err


def test_not_in_the_single_point_mode(tmp_path, capsys):
    assert main(["post", str(ROVER), "--base-llh", "63", "10", "0", "--no-progress",
                 "-o", str(tmp_path / "o.pos")]) == 2
    assert "--base-llh applies to the RTK modes" in capsys.readouterr().err


def _rows(p: Path):
    return [ln.split()[:6] for ln in p.read_text().splitlines() if not ln.startswith("%")]


def test_post_with_llh_solves_as_with_the_log_position(tmp_path):
    _, llh = _station_llh()
    a, b = tmp_path / "a.pos", tmp_path / "b.pos"
    assert main(["post", str(ROVER), str(BASE), "--no-progress", "-o", str(a)]) == 0
    assert main(["post", str(ROVER), str(BASE), "--base-llh", *map(repr, llh), "--no-progress",
                 "-o", str(b)]) == 0
    assert _rows(a) == _rows(b)   # positions to the .pos precision, statuses, satellites
    assert any(ln.startswith("% ref source: given (--base-llh 63.44 10.4 42") for ln in
               b.read_text().splitlines())


def test_live_takes_it_too(tmp_path):
    _, llh = _station_llh()
    out = tmp_path / "live.pos"
    assert main(["live", "--rover", f"file:{ROVER}?speed=max", "--base", f"file:{BASE}?speed=max",
                 "--base-llh", *map(repr, llh), "--out", f"file:{out}", "--quiet"]) == 0
    assert len(_rows(out)) == 120
