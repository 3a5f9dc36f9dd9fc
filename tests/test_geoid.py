"""Geoid grids for the NMEA altitude above mean sea level (gnss.models.geoid): the .gtx and
GeographicLib .pgm readers on grids written here, the real EGM96 15' grid of Debian's
proj-data against NGA's published EGM96 test values, and the GGA of post and live."""

import math
import struct

import numpy as np
import pytest

from conftest import ROOT
from gnss.geodesy import ecef_to_geodetic, geodetic_to_ecef
from gnss.models import geoid as G
from gnss.solution.model import Q_FIX, Solution
from gnss.solution.output import nmea_gga
from gnss.time import GPSTime

PROJ_EGM96 = "/usr/share/proj/egm96_15.gtx"
# NGA's EGM96 test points (the model's outintpt.dat): latitude, longitude [deg], N [m]
NGA_EGM96 = [(38.6281550, 269.7791550, -31.628), (-14.6212170, 305.0211140, -2.969),
             (46.8743190, 102.4487290, -43.575), (-23.6174460, 133.8747120, 15.871),
             (38.6254730, 359.9995000, 50.066), (-0.4667440, 0.0023000, 17.329)]


def field(lat, lon):
    """A smooth test surface [m] (not linear, so an orientation error cannot cancel)."""
    return 30.0 * np.sin(np.radians(lat)) + 20.0 * np.cos(np.radians(lon)) \
        + 5.0 * np.sin(np.radians(2 * lon))


def write_gtx(path, step=1.0, lon0=-180.0, values=None):
    lats = np.arange(-90.0, 90.0 + 1e-9, step)
    lons = lon0 + np.arange(round(360 / step)) * step
    v = field(lats[:, None], lons[None, :]) if values is None else values
    with open(path, "wb") as f:
        f.write(struct.pack(">4d2i", -90.0, lon0, step, step, len(lats), len(lons)))
        f.write(np.asarray(v, ">f4").tobytes())
    return path


def write_pgm(path, step=1.0, offset=-108.0, scale=0.003):
    """GeographicLib's layout: rows from 90 down to -90, columns eastward from 0."""
    lats = 90.0 - np.arange(round(180 / step) + 1) * step
    lons = np.arange(round(360 / step)) * step
    q = np.rint((field(lats[:, None], lons[None, :]) - offset) / scale).astype(">u2")
    head = (f"P5\n# Geoid file in PGM format for the GeographicLib::Geoid class\n"
            f"# Offset {offset}\n# Scale {scale}\n{len(lons)} {len(lats)}\n65535\n").encode()
    path.write_bytes(head + q.tobytes())
    return path


def test_gtx_reader_interpolates_the_grid_and_wraps_longitude(tmp_path):
    g = G.read_gtx(write_gtx(tmp_path / "t.gtx"))
    assert g.values.shape == (181, 360) and g.lon0 == -180.0
    assert g.undulation(10.0, 20.0) == pytest.approx(float(field(10.0, 20.0)), abs=1e-5)
    # between nodes: within the bilinear error of a 1 deg grid of this surface
    rng = np.random.default_rng(1)
    lat, lon = rng.uniform(-89, 89, 500), rng.uniform(-540, 540, 500)
    assert np.max(np.abs(g.undulation(lat, lon) - field(lat, lon))) < 0.01
    # the cell across the antimeridian: 179.5 E lies between column 359 (179 E) and column 0
    want = 0.5 * (g.values[100, 359] + g.values[100, 0])
    assert g.undulation(10.0, 179.5) == pytest.approx(want, abs=1e-9)
    assert g.undulation(10.0, -180.5) == pytest.approx(g.undulation(10.0, 179.5), abs=1e-9)
    # a grid starting at 0 E (as some .gtx do) reads the same
    g0 = G.read_gtx(write_gtx(tmp_path / "t0.gtx", lon0=0.0))
    assert np.allclose(g0.undulation(lat, lon), g.undulation(lat, lon), atol=1e-5)


def test_pgm_reader_agrees_with_the_gtx_one(tmp_path):
    """GeographicLib's .pgm is north-to-south from 0 E, the .gtx south-to-north from 180 W:
    both readers must put the same surface in the same place."""
    gp = G.read_geoid(write_pgm(tmp_path / "t.pgm"))
    gx = G.read_geoid(write_gtx(tmp_path / "t.gtx"))
    rng = np.random.default_rng(2)
    lat, lon = rng.uniform(-90, 90, 500), rng.uniform(-180, 180, 500)
    assert np.max(np.abs(gp.undulation(lat, lon) - gx.undulation(lat, lon))) < 0.003  # the pgm's quantum
    assert gp.undulation(90.0, 0.0) == pytest.approx(float(field(90.0, 0.0)), abs=0.002)


def test_broken_grids_are_refused_naming_the_file(tmp_path):
    p = write_gtx(tmp_path / "cut.gtx")
    p.write_bytes(p.read_bytes()[:5000])
    with pytest.raises(ValueError, match=r"cut\.gtx: .*truncated"):
        G.read_geoid(p)
    with pytest.raises(ValueError, match=r"short\.gtx: 7 bytes"):
        G.read_geoid(tmp_path.joinpath("short.gtx").write_bytes(b"1234567") and tmp_path / "short.gtx")
    q = write_pgm(tmp_path / "cut.pgm")
    q.write_bytes(q.read_bytes()[:-10])
    with pytest.raises(ValueError, match=r"cut\.pgm: .*truncated"):
        G.read_geoid(q)
    (tmp_path / "plain.pgm").write_bytes(b"P5\n4 3\n65535\n" + bytes(24))
    with pytest.raises(ValueError, match="without GeographicLib's Offset and Scale"):
        G.read_geoid(tmp_path / "plain.pgm")
    with pytest.raises(ValueError, match="GeoTIFF"):
        G.read_geoid(tmp_path.joinpath("g.tif").write_bytes(b"II*\x00") and tmp_path / "g.tif")
    with pytest.raises(ValueError, match=r"nothere\.gtx"):
        G.resolve_geoid(str(tmp_path / "nothere.gtx"))


def test_no_data_points_keep_the_ellipsoidal_height(tmp_path):
    v = field(np.arange(-90.0, 90.5, 1.0)[:, None], -180.0 + np.arange(360.0)[None, :])
    v[100:103, 190:193] = G.GTX_MISSING
    g = G.read_gtx(write_gtx(tmp_path / "hole.gtx", values=v))
    assert G.msl_height(g, math.radians(11.0), math.radians(11.0), 50.0) == (50.0, 0.0)
    h, n = G.msl_height(g, math.radians(20.0), math.radians(30.0), 50.0)
    assert n == pytest.approx(float(field(20.0, 30.0)), abs=1e-5) and h == pytest.approx(50.0 - n)


@pytest.mark.skipif(not G.Path(PROJ_EGM96).is_file(), reason=f"{PROJ_EGM96} not installed "
                    "(Debian/Ubuntu: apt-get install proj-data; .ci/run installs it)")
def test_proj_data_egm96_grid_gives_nga_test_values():
    g = G.read_geoid(PROJ_EGM96)
    got = [g.undulation(la, lo) for la, lo, _ in NGA_EGM96]
    err = np.abs(np.array(got) - [n for *_, n in NGA_EGM96])
    assert err.max() < 0.1, list(zip(got, NGA_EGM96))   # 0.056 m the largest on 2026-12-25
    assert G.find_geoid() is not None   # found without being named


def test_gga_gives_the_height_above_mean_sea_level_and_the_separation(tmp_path):
    g = G.read_gtx(write_gtx(tmp_path / "t.gtx"))
    pos = geodetic_to_ecef([math.radians(63.44), math.radians(10.4), 45.0])
    sol = Solution(time=GPSTime(2400, 3600.0), status=Q_FIX, pos=pos, ns=12)
    n = g.undulation(63.44, 10.4)
    f = nmea_gga(sol, geoid=g).split(",")
    assert float(f[9]) == pytest.approx(45.0 - n, abs=1e-3) and f[10] == "M"
    assert float(f[11]) == pytest.approx(n, abs=1e-3) and f[12] == "M"
    body, cs = nmea_gga(sol, geoid=g)[1:].split("*")
    x = 0
    for ch in body.encode():
        x ^= ch
    assert f"{x:02X}" == cs
    plain = nmea_gga(sol).split(",")   # no grid: ellipsoidal, separation 0 (as before)
    assert float(plain[9]) == pytest.approx(45.0, abs=1e-3) and plain[11] == "0.000"


def _gga_fields(path):
    return [ln.split(",") for ln in path.read_text().splitlines() if "GGA" in ln]


def test_post_nmea_uses_the_given_grid_and_says_when_it_has_none(tmp_path, monkeypatch, capsys):
    from tools.cli import main

    data = ROOT / "data"
    grid = write_gtx(tmp_path / "t.gtx")
    args = ["post", str(data / "sample_rover.rtcm3"), str(data / "sample_base.rtcm3"),
            "-o", str(tmp_path / "a.pos"), "--nmea", str(tmp_path / "a.nmea"), "--no-progress"]
    assert main(args + ["--geoid", str(grid)]) == 0
    gga = _gga_fields(tmp_path / "a.nmea")
    pos = [ln.split() for ln in (tmp_path / "a.pos").read_text().splitlines() if ln[0] != "%"]
    assert len(gga) == len(pos) == 120
    g = G.read_gtx(grid)
    for f, p in zip(gga, pos):
        lat, lon, h = float(p[2]), float(p[3]), float(p[4])
        n = g.undulation(lat, lon)
        assert float(f[11]) == pytest.approx(n, abs=1.5e-3)
        assert float(f[9]) == pytest.approx(h - n, abs=2e-3)
    assert "no geoid grid" not in capsys.readouterr().err

    # auto with no grid anywhere: ellipsoidal heights, and the user is told once
    monkeypatch.setattr(G, "search_dirs", lambda: [tmp_path / "empty"])
    monkeypatch.delenv("COOPLAND_GEOID", raising=False)
    assert main(args) == 0
    err = capsys.readouterr().err
    assert err.count("no geoid grid found") == 1 and "apt-get install proj-data" in err
    assert all(f[11] == "0.000" for f in _gga_fields(tmp_path / "a.nmea"))
    assert main(args + ["--geoid", "none"]) == 0
    assert "no geoid grid" not in capsys.readouterr().err

    assert main(args + ["--geoid", str(tmp_path / "missing.gtx")]) == 2
    assert "--geoid: geoid grid " in capsys.readouterr().err


def test_live_nmea_and_upstream_gga_use_the_grid(tmp_path):
    from gnss.rtk import RtkOptions
    from tools.live.ntrip import upstream_gga
    from tools.live.session import LiveSession

    data = ROOT / "data"
    grid = write_gtx(tmp_path / "t.gtx")
    out = tmp_path / "l.nmea"
    s = LiveSession(f"file:{data / 'sample_rover.rtcm3'}?speed=max",
                    f"file:{data / 'sample_base.rtcm3'}?speed=max", RtkOptions(),
                    [f"nmea+file:{out}"], geoid=str(grid))
    with s:
        sols = [ls.solution for ls in s]
    gga = _gga_fields(out)
    assert len(gga) == len(sols) == 120
    g = s.geoid
    for f, sol in zip(gga, sols):
        lat, lon, h = ecef_to_geodetic(sol.pos)
        n = g.undulation(math.degrees(lat), math.degrees(lon))
        assert float(f[9]) == pytest.approx(h - n, abs=1.5e-3) and float(f[11]) == pytest.approx(n, abs=1e-3)
    up = upstream_gga(sols[-1], None, None, g).split(",")
    assert up[11] == gga[-1][11] and up[9] == gga[-1][9]
    with pytest.raises(ValueError, match=r"missing\.gtx"):
        LiveSession(f"file:{data / 'sample_rover.rtcm3'}", geoid=str(tmp_path / "missing.gtx"))


def test_a_bad_coopland_geoid_is_named(tmp_path, monkeypatch):
    monkeypatch.setenv("COOPLAND_GEOID", str(tmp_path / "gone.gtx"))
    with pytest.raises(ValueError, match=r"COOPLAND_GEOID=.*gone\.gtx: geoid grid .*No such file"):
        G.resolve_geoid("auto")
    assert G.resolve_geoid("none") is None
