"""ANTEX receiver antenna models (gnss.models.antex) and their use in the RTK range model."""

import argparse
import math

import numpy as np
import pytest

from gnss.geodesy import ecef_to_enu, ecef_to_geodetic, enu_rotation
from gnss.models.antex import GPS_FALLBACK, antenna_key, load_antex, read_antex
from gnss.rtk import RtkOptions, load_options
from gnss.rtk.zd import ZdObs, model

ZEN = np.arange(0.0, 90.1, 5.0)  # 19 nodes


def rec(content: str, label: str) -> str:
    return f"{content:<60}{label}\n"


def header() -> str:
    return (rec(f"{'1.4':>8}{'':12}M", "ANTEX VERSION / SYST")
            + rec("A", "PCV TYPE / REFANT")
            + rec("synthetic file written by tests/test_antex.py", "COMMENT")
            + rec("", "END OF HEADER"))


def antenna(typ: str, radome: str, freqs: dict, serial: str = "", dazi: float = 0.0,
            zen=(0.0, 90.0, 5.0), extra: str = "", rms: bool = False) -> str:
    """One antenna: freqs code -> (neu mm, noazi mm (k,), azimuth table mm (j,k) or None)."""
    out = rec("", "START OF ANTENNA")
    out += rec(f"{typ:<16}{radome:<4}{serial:<20}", "TYPE / SERIAL NO")
    out += rec(f"{'ROBOT':<20}{'test':<20}{0:>6}{'01-JAN-26':>10}", "METH / BY / # / DATE")
    out += rec(f"  {dazi:6.1f}", "DAZI")
    out += rec(f"  {zen[0]:6.1f}{zen[1]:6.1f}{zen[2]:6.1f}", "ZEN1 / ZEN2 / DZEN")
    out += rec(f"{len(freqs):6d}", "# OF FREQUENCIES")
    out += extra
    for code, (neu, noazi, table) in freqs.items():
        out += rec(f"   {code}", "START OF FREQUENCY")
        out += rec("".join(f"{v:10.2f}" for v in neu), "NORTH / EAST / UP")
        out += "   NOAZI" + "".join(f"{v:8.2f}" for v in noazi) + "\n"
        if table is not None:
            for az, row in zip(np.arange(0.0, 360.1, dazi), table):
                out += f"{az:8.1f}" + "".join(f"{v:8.2f}" for v in row) + "\n"
        out += rec(f"   {code}", "END OF FREQUENCY")
        if rms:  # RMS blocks repeat the records: they must not overwrite the values
            out += rec(f"   {code}", "START OF FREQ RMS")
            out += rec("".join(f"{v:10.2f}" for v in (9.0, 9.0, 9.0)), "NORTH / EAST / UP")
            out += "   NOAZI" + "".join(f"{9.0:8.2f}" for _ in noazi) + "\n"
            out += rec(f"   {code}", "END OF FREQ RMS")
    return out + rec("", "END OF ANTENNA")


def satellite() -> str:
    return antenna("BLOCK IIF", "", {"G01": ((279.0, 0.0, 1023.0), [0.0] * 18, None)},
                   serial="G01", zen=(0.0, 17.0, 1.0),
                   extra=rec("  2014     5    17     0     0    0.0000000", "VALID FROM"))


LEIAR_NOAZI = [0.5 * i for i in range(19)]           # mm, 0 .. 9 mm over 0..90 deg zenith


def two_antenna_file() -> str:
    table = [[float(j) + 0.1 * i for i in range(19)] for j in range(5)]  # dazi 90: 0..360
    return (header() + satellite()
            + antenna("LEIAR25.R3", "NONE", {
                "G01": ((1.0, 2.0, 160.0), LEIAR_NOAZI, None),
                "G02": ((-0.5, 0.25, 158.0), [0.0] * 19, None),
                "C07": ((0.0, 0.0, 150.0), [0.0] * 19, None)}, rms=True)
            + antenna("ASH701945C_M", "SCIS", {
                "G01": ((0.0, 0.0, 90.0), [0.0] * 19, table)}, dazi=90.0))


@pytest.fixture
def atx(tmp_path):
    p = tmp_path / "two.atx"
    p.write_text(two_antenna_file())
    return p


def test_parse_two_receivers_skip_satellite(atx):
    f = load_antex(atx)
    assert sorted(f.receivers) == ["ASH701945C_M SCIS", "LEIAR25.R3 NONE"]
    assert f.skipped == {"satellite antenna": 1}
    a = f.receivers["LEIAR25.R3 NONE"]
    assert sorted(a.freqs) == ["C07", "G01", "G02"]
    np.testing.assert_allclose(a.freqs["G01"].pco_neu_m, [0.001, 0.002, 0.160])   # not RMS 9
    np.testing.assert_allclose(a.freqs["G01"].noazi_m, np.array(LEIAR_NOAZI) * 1e-3)
    np.testing.assert_allclose(a.freqs["G01"].zen_deg, ZEN)
    b = read_antex(atx)["ASH701945C_M SCIS"]
    assert b.freqs["G01"].pcv_m.shape == (5, 19)
    np.testing.assert_allclose(b.freqs["G01"].azi_deg, [0, 90, 180, 270, 360])


def test_names_normalised_and_unknown_lists_close(atx):
    f = load_antex(atx)
    assert f.find("LEIAR25.R3").name == "LEIAR25.R3 NONE"          # no radome = NONE
    assert f.find("leiar25.r3      NONE").name == "LEIAR25.R3 NONE"  # 20-column form
    assert antenna_key("ASH701945C_M    SCIS") == "ASH701945C_M SCIS"
    with pytest.raises(ValueError, match=r"ASH701945C_M NONE.*closest: ASH701945C_M SCIS"):
        f.find("ASH701945C_M")
    with pytest.raises(ValueError, match="LEIAR25.R3 NONE"):
        f.find("LEIAR25.R4 NONE")


@pytest.mark.parametrize("mutate, line_of, msg", [
    (lambda t: t.replace("      1.00      2.00    160.00", "      1.00      x.xx    160.00"),
     "      1.00      x.xx", "NORTH/EAST/UP: not a number"),
    (lambda t: t.replace("   NOAZI    0.00    0.50", "   NOAZI    0.00", 1).replace(
        "   NOAZI    0.00    1.00", "   NOAZI    0.00", 1), "   NOAZI    0.00    1.50",
     "19 PCV values expected"),
    (lambda t: t.replace(rec("   G02", "END OF FREQUENCY"), "", 1), None,
     "START OF FREQUENCY inside a frequency"),
])
def test_bad_file_names_file_and_line(tmp_path, mutate, line_of, msg):
    text = mutate(two_antenna_file())
    assert text != two_antenna_file()
    p = tmp_path / "bad.atx"
    p.write_text(text)
    with pytest.raises(ValueError, match=msg) as e:
        load_antex(p)
    lines = text.splitlines()
    if line_of is not None:
        n = next(i for i, s in enumerate(lines, 1) if s.startswith(line_of))
    else:
        n = next(i for i, s in enumerate(lines, 1)
                 if s.startswith("   C07") and s.endswith("START OF FREQUENCY"))
    assert str(e.value).startswith(f"{p}:{n}: ")


def test_truncated_and_not_antex(tmp_path):
    p = tmp_path / "cut.atx"
    text = two_antenna_file()
    p.write_text(text[:text.rindex("END OF ANTENNA")])
    with pytest.raises(ValueError, match="no END OF ANTENNA"):
        load_antex(p)
    q = tmp_path / "x.atx"
    q.write_text("hello\n")
    with pytest.raises(ValueError, match="no END OF HEADER"):
        load_antex(q)
    with pytest.raises(OSError, match="missing.atx"):
        load_antex(tmp_path / "missing.atx")


def test_correction_zenith_and_horizon(atx):
    a = load_antex(atx).find("LEIAR25.R3 NONE")
    # zenith: the offset along e = up is U; pcv at zenith 0 is 0.0 mm
    assert a.correction_m("G01", math.pi / 2, 0.3) == pytest.approx(-0.160 + 0.0, abs=1e-12)
    # horizon due north: e = north -> -N + pcv(90) = -0.001 + 0.009
    assert a.correction_m("G01", 0.0, 0.0) == pytest.approx(-0.001 + 0.009, abs=1e-12)
    # horizon due east: -E + pcv(90)
    assert a.correction_m("G01", 0.0, math.pi / 2) == pytest.approx(-0.002 + 0.009, abs=1e-12)
    # 30 deg elevation, azimuth 45 deg: hand-computed projection, pcv at zenith 60 = 6 mm
    el, az = math.radians(30), math.radians(45)
    proj = (0.001 * math.cos(az) + 0.002 * math.sin(az)) * math.cos(el) + 0.160 * 0.5
    assert a.correction_m("G01", el, az) == pytest.approx(-proj + 0.006, abs=1e-12)


def test_pcv_interpolation_between_nodes(atx):
    f = load_antex(atx)
    a = f.find("LEIAR25.R3")
    p = a.pattern("G01")
    # zenith 7.5 deg: halfway between 0.5 mm (5 deg) and 1.0 mm (10 deg)
    assert p.pcv(7.5, 0.0) == pytest.approx(0.75e-3, abs=1e-12)
    assert p.pcv(95.0, 0.0) == pytest.approx(9.0e-3)  # clamped at the grid end
    # azimuth table: value j + 0.1 i mm at azimuth node j (90 deg steps), zenith node i
    b = f.find("ASH701945C_M SCIS").pattern("G01")
    assert b.pcv(12.5, 45.0) == pytest.approx((0.5 + 0.25) * 1e-3, abs=1e-12)
    assert b.pcv(0.0, 315.0) == pytest.approx(3.5e-3, abs=1e-12)
    assert b.pcv(0.0, -45.0) == pytest.approx(3.5e-3, abs=1e-12)


def test_frequency_fallback(atx):
    a = load_antex(atx).find("LEIAR25.R3")
    assert a.pattern("C07") is a.freqs["C07"]           # own calibration first
    assert a.pattern("E07") is a.freqs["G02"]           # E5b -> L2
    assert a.pattern("R01") is a.freqs["G01"]
    assert a.pattern("C02") is a.freqs["G01"]           # B1I -> L1
    assert GPS_FALLBACK["C06"] == "G02" and GPS_FALLBACK["E05"] == "G05"
    with pytest.raises(ValueError, match="no E05 pattern"):
        a.pattern("E05")                                # no G05 either


def test_zd_model_adds_correction_per_row(atx):
    a = load_antex(atx).find("LEIAR25.R3")
    rcv = np.array([-4467074.3577, 2683011.9038, -3667008.2845])
    lat, lon, _ = ecef_to_geodetic(rcv)
    R = enu_rotation(lat, lon)
    # satellites at known ENU directions 20 000 km away
    dirs = [(90, 0), (30, 45), (20, 200), (60, 300)]
    pos = []
    for el, az in dirs:
        e, z = math.radians(el), math.radians(az)
        enu = np.array([math.sin(z) * math.cos(e), math.cos(z) * math.cos(e), math.sin(e)])
        pos.append(rcv + 2.0e7 * (R.T @ enu))
    n = len(dirs)
    sats = np.array(["G05", "E11", "C21", "R07"])
    codes = np.array(["1C", "7Q", "7I", "2C"])
    zd = ZdObs(None, sats, np.array([0, 1, 1, 1]), codes, np.full(n, 2.1e7), np.full(n, 1e8),
               np.zeros(n), np.full(n, 0.2), np.zeros(n, int), np.zeros(n), np.zeros(n),
               np.array(pos), np.zeros(n), {})
    m0 = model(zd, rcv)
    m_none = model(zd, rcv, True, None)
    assert np.array_equal(m0.model, m_none.model)
    m1 = model(zd, rcv, True, a)
    enu = ecef_to_enu(np.array(pos), rcv)
    enu /= np.linalg.norm(enu, axis=1)[:, None]
    want = []
    for (el, az), u, fc in zip(dirs, enu, ["G01", "G02", "C07", "G02"]):  # E07, R02 -> G02
        p = a.freqs[fc]
        pco_enu = np.array([p.pco_neu_m[1], p.pco_neu_m[0], p.pco_neu_m[2]])
        want.append(-pco_enu @ u + np.interp(90.0 - el, ZEN, p.noazi_m))
    np.testing.assert_allclose(m1.model - m0.model, want, atol=1e-9)
    np.testing.assert_allclose(m0.res_l - m1.res_l, want, atol=1e-9)


def test_options_and_cli(tmp_path, atx):
    with pytest.raises(ValueError, match="without antex_path"):
        RtkOptions(rover_antenna="LEIAR25.R3")
    cfg = tmp_path / "rtk.toml"
    cfg.write_text(f'antex-path = "{atx}"\nbase_antenna = "ASH701945C_M SCIS"\n')
    opt = load_options(cfg)
    assert opt.antex_path == str(atx) and opt.base_antenna == "ASH701945C_M SCIS"
    from tools.cli.post_rtk import add_rtk_args, rtk_options

    p = argparse.ArgumentParser()
    add_rtk_args(p)
    args = p.parse_args(["--atx", str(atx), "--rover-antenna", "LEIAR25.R3 NONE"])
    o = rtk_options(args)
    assert (o.antex_path, o.rover_antenna, o.base_antenna) == (str(atx), "LEIAR25.R3 NONE", None)
    from gnss.rtk import RtkSolver

    s = RtkSolver(o)
    assert s.antennas["rover"].name == "LEIAR25.R3 NONE" and s.antennas["base"] is None
    with pytest.raises(ValueError, match="no antenna type for the base"):
        s._check_antennas()
    with pytest.raises(ValueError, match="closest"):
        RtkSolver(o.with_(base_antenna="ASH701945C_M"))


# ---------------------------------------------------------------- end to end (shared data)
N_E2E = 120
ALL_CODES = ["G01", "G02", "G05", "R01", "R02", "E01", "E05", "E07", "C02", "C07", "C06",
             "J01", "J02", "J05"]


@pytest.fixture(scope="module")
def str_logs():
    from tests.conftest import read_str_pair

    return read_str_pair(N_E2E)


def _mean_fixed_enu(rover, base, opt):
    from gnss.rtk import post_process
    from gnss.solution.model import Q_FIX

    sols = post_process(rover, base, opt)
    fixed = [s for s in sols if s.status == Q_FIX]
    assert len(fixed) >= 100
    ref = np.array([-4467074.3577, 2683011.9038, -3667008.2845])
    return np.mean([ecef_to_enu(s.pos, ref) for s in fixed], axis=0), {
        s.time.seconds for s in fixed}


def _offset_file(tmp_path, name, rover_codes, neu_mm, noazi_mm=(0.0,) * 19):
    text = (header()
            + antenna("LEIAR25.R3", "NONE",
                      {c: (neu_mm, list(noazi_mm), None) for c in rover_codes})
            + antenna("ASH701945C_M", "NONE",
                      {c: ((0.0, 0.0, 0.0), [0.0] * 19, None) for c in ("G01", "G02", "G05")}))
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_str_pair_up_and_north_offsets_move_the_arp(str_logs, tmp_path):
    rover, base = str_logs
    assert rover.stations[0].antenna.split() == ["LEIAR25.R3", "NONE"]
    e0, t0 = _mean_fixed_enu(rover, base, RtkOptions())
    # +100 mm up on GPS codes only (other systems through the GPS fallback); antenna names
    # come from the logs' RTCM 1033
    up = _offset_file(tmp_path, "up.atx", ["G01", "G02", "G05"], (0.0, 0.0, 100.0))
    e1, t1 = _mean_fixed_enu(rover, base, RtkOptions(antex_path=up))
    # +10 mm north on every code, names given explicitly
    north = _offset_file(tmp_path, "north.atx", ALL_CODES, (10.0, 0.0, 0.0))
    e2, t2 = _mean_fixed_enu(rover, base, RtkOptions(
        antex_path=north, rover_antenna="LEIAR25.R3", base_antenna="ASH701945C_M NONE"))
    assert len(t0 & t1) >= 100 and len(t0 & t2) >= 100
    np.testing.assert_allclose(e1 - e0, [0.0, 0.0, -0.100], atol=0.002)
    np.testing.assert_allclose(e2 - e0, [0.0, -0.010, 0.0], atol=0.002)
    # a PCV of -100 mm cos(zenith) is the same range change as +100 mm up (linear
    # interpolation between the 5-degree nodes errs by < 0.1 mm)
    pcv = _offset_file(tmp_path, "pcv.atx", ALL_CODES, (0.0, 0.0, 0.0),
                       np.round(-100.0 * np.cos(np.radians(ZEN)), 2))
    e3, _ = _mean_fixed_enu(rover, base, RtkOptions(antex_path=pcv))
    np.testing.assert_allclose(e3 - e1, [0.0, 0.0, 0.0], atol=0.001)


def test_cli_post_atx_on_the_bundled_sample(tmp_path, capsys):
    """`coopland post --atx`: the bundled sample logs carry no antenna descriptor, so the
    names must be given; +50 mm up on the rover antenna lowers every fixed ARP by 50 mm."""
    from tools.cli import main
    from tools.report import read_pos
    from tests.conftest import ROOT

    rover, base = str(ROOT / "data" / "sample_rover.rtcm3"), str(ROOT / "data" /
                                                                 "sample_base.rtcm3")
    up = _offset_file(tmp_path, "up.atx", ["G01", "G02", "G05"], (0.0, 0.0, 50.0))
    assert main(["post", rover, base, "--no-progress", "--atx", up,
                 "-o", str(tmp_path / "x.pos")]) == 2
    assert "no antenna type for the rover and base" in capsys.readouterr().err
    out0, out1 = tmp_path / "plain.pos", tmp_path / "atx.pos"
    assert main(["post", rover, base, "--no-progress", "-o", str(out0)]) == 0
    assert main(["post", rover, base, "--no-progress", "--atx", up,
                 "--rover-antenna", "LEIAR25.R3 NONE", "--base-antenna", "ASH701945C_M",
                 "-o", str(out1)]) == 0
    a, b = read_pos(out0), read_pos(out1)
    assert any("antex" in h for h in b.header)
    both = (a.q == 1) & (b.q == 1)
    assert both.sum() >= 100 and np.array_equal(a.t, b.t)
    ref = a.xyz[both][0]
    d = ecef_to_enu(b.xyz[both], ref) - ecef_to_enu(a.xyz[both], ref)
    np.testing.assert_allclose(d.mean(axis=0), [0.0, 0.0, -0.050], atol=0.002)
