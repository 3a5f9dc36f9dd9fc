"""Pieces of the RTK filter against hand-computed facts: the DD covariance from single
differences, reference choice, slip tests, options from TOML, time matching."""

import math

import numpy as np
import pytest

from gnss.obs import LLI_SLIP
from gnss.rtk import RtkOptions, load_options, match_base
from gnss.rtk.dd import SingleDiff, dd_operator, references, zd_variance
from gnss.rtk.slipdetect import SlipDetector
from gnss.rtk.zd import ZdObs
from gnss.time import GPSTime


def _sd(els_deg, groups):
    n = len(els_deg)
    el = np.radians(els_deg)
    sat = np.array([f"G{i + 1:02d}" for i in range(n)])
    var = zd_variance(sat, el, 0.003, 0.003) * 2
    return SingleDiff(np.arange(n), np.arange(n), sat, np.zeros(n, int), np.full(n, 0.19),
                      np.zeros(n), np.zeros(n), var, var * 9e4, el, np.zeros((n, 3)),
                      np.array(groups), sorted(set(groups)))


def test_dd_covariance_shares_the_reference_variance():
    sd = _sd([30.0, 80.0, 45.0, 20.0, 60.0], [0, 0, 0, 1, 1])
    use = np.ones(5, bool)
    ref = references(sd, use)
    assert list(ref) == [1, 4]                       # highest elevation per group
    D, rows = dd_operator(sd, use, ref)
    assert list(rows) == [0, 2, 3]
    R = (D * sd.var_l) @ D.T
    v = sd.var_l
    expect = np.array([[v[0] + v[1], v[1], 0.0],
                       [v[1], v[2] + v[1], 0.0],
                       [0.0, 0.0, v[3] + v[4]]])
    np.testing.assert_allclose(R, expect, rtol=1e-12)
    # RTKLIB's model: a^2 + b^2/sin^2(el), here 2 receivers
    assert math.isclose(v[1], 2 * (0.003 ** 2 + 0.003 ** 2 / math.sin(math.radians(80)) ** 2))


def test_group_with_one_usable_satellite_gives_no_dd():
    sd = _sd([30.0, 80.0, 45.0], [0, 0, 1])
    ref = references(sd, np.ones(3, bool))
    assert ref[1] == -1
    D, rows = dd_operator(sd, np.ones(3, bool), ref)
    assert list(rows) == [0]


def _zd(t, cp, lam=(0.19, 0.244), lli=(0, 0), dop=(math.nan, math.nan), lock=(math.nan,) * 2):
    n = len(cp)
    return ZdObs(GPSTime(2000, t), np.array(["G01", "G01"]), np.array([0, 1]),
                 np.array(["1C", "2W"]), np.full(n, 2e7), np.array(cp, float),
                 np.array(dop, float), np.array(lam), np.array(lli), np.array(lock, float),
                 np.full(n, 45.0), np.zeros((n, 3)), np.zeros(n), {})


def test_geometry_free_jump_flags_both_signals():
    det = SlipDetector(gf_m=0.05)
    assert det.detect(_zd(0.0, [100.0, 80.0])) == set()
    # both phases advance by the same range (no slip): geometry-free unchanged
    assert det.detect(_zd(1.0, [100.0 + 1.0 / 0.19, 80.0 + 1.0 / 0.244])) == set()
    # one L2 cycle (24 cm) slip
    got = det.detect(_zd(2.0, [100.0 + 2.0 / 0.19, 81.0 + 2.0 / 0.244]))
    assert got == {("G01", 0), ("G01", 1)} and det.counts["gf"] == 1


def test_lli_and_lock_time_drop():
    det = SlipDetector()
    det.detect(_zd(0.0, [1.0, 1.0], lock=(100.0, 100.0)))
    got = det.detect(_zd(1.0, [1.0, 1.0], lli=(LLI_SLIP, 0), lock=(101.0, 0.5)))
    assert got == {("G01", 0), ("G01", 1)}
    assert det.counts["lli"] == 1 and det.counts["lock"] == 1


def test_doppler_test_catches_a_slip_the_gf_cannot_see():
    det = SlipDetector(gf_m=0.05, doppler_cycles=2.0)
    lam = (0.19, 0.19)  # same wavelength: a slip on both keeps geometry-free unchanged

    def ep(t, shift):
        d = -100.0
        return ZdObs(GPSTime(2000, t), np.array(["G01", "G02", "G03", "G01"]),
                     np.array([0, 0, 0, 1]), np.array(["1C"] * 3 + ["2W"]), np.full(4, 2e7),
                     np.array([100.0 - d * t + shift, 50.0 - d * t, 70.0 - d * t,
                               80.0 - d * t + shift]),
                     np.full(4, d), np.array([0.19, 0.19, 0.19, 0.19]), np.zeros(4, int),
                     np.full(4, math.nan), np.full(4, 45.0), np.zeros((4, 3)), np.zeros(4), {})

    assert det.detect(ep(0.0, 0.0)) == set()
    assert det.detect(ep(1.0, 0.0)) == set()
    got = det.detect(ep(2.0, 10.0))
    assert ("G01", 0) in got and ("G02", 0) not in got and det.counts["gf"] == 0


def test_options_from_toml(tmp_path):
    p = tmp_path / "rtk.toml"
    p.write_text('[rtk]\nmode = "moving-base"\nratio = 2.5\nbaseline-length-m = 1.2\n'
                 'base_pos = [1.0, 2.0, 6378137.0]\n')
    o = load_options(p)
    assert o.mode == "moving-base" and o.ratio == 2.5 and o.baseline_length_m == 1.2
    assert o.base_pos == (1.0, 2.0, 6378137.0)
    p.write_text('ratoi = 3\n')
    with pytest.raises(ValueError, match="unknown option 'ratoi'"):
        load_options(p)
    p.write_text('mode = "flying"\n')
    with pytest.raises(ValueError, match="key 'mode' = \"flying\": expected one of"):
        load_options(p)
    p.write_text('mode = [\n')
    with pytest.raises(ValueError, match="not valid TOML"):
        load_options(p)
    with pytest.raises(ValueError, match="frequencies"):
        RtkOptions(frequencies=5)


def test_match_base_latest_not_after():
    rover = [10.0, 11.0, 12.0, 13.0, 14.0]
    base = [9.0, 11.002, 14.0]
    assert match_base(rover, base) == [0, 1, 1, 1, 2]
    assert match_base([5.0], base) == [-1]


def test_cli_options_config_then_overrides(tmp_path):
    import argparse

    from tools.cli.post_rtk import add_rtk_args, rtk_options

    cfg = tmp_path / "o.toml"
    cfg.write_text('mode = "static"\nratio = 2.0\nmax_age_s = 10.0\n')
    p = argparse.ArgumentParser()
    add_rtk_args(p)
    o = rtk_options(p.parse_args(["--config", str(cfg), "--ratio", "4", "--ar", "continuous",
                                  "--base-pos", "-4467102.3", "2683039.5", "-3666950"]))
    assert (o.mode, o.ratio, o.ar, o.max_age_s) == ("static", 4.0, "continuous", 10.0)
    assert o.base_pos == (-4467102.3, 2683039.5, -3666950.0)
    o = rtk_options(p.parse_args(["--mode", "moving-base", "--baseline-length", "1.5"]))
    assert o.mode == "moving-base" and o.baseline_length_m == 1.5 and o.ar == "fix-and-hold"
    with pytest.raises(SystemExit):
        p.parse_args(["--mode", "flying"])
