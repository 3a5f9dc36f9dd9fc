"""``coopland live`` option checks (before any stream is opened: the rover file named here does
not exist, so a check that let a bad value through would fail on the missing file instead) and
the base-wait rule of :class:`tools.live.matching.BaseLag`."""

from __future__ import annotations

import pytest

from tools.cli import main
from tools.live.matching import BaseLag

ROVER = ["live", "--rover", "file:/nonexistent/rover.rtcm3?speed=max"]
BASE = ["--base", "file:/nonexistent/base.rtcm3?speed=max"]


@pytest.mark.parametrize("extra, why", [
    (["--base-wait", "-1"], "--base-wait -1"),
    (["--base-wait", "nan"], "--base-wait nan"),
    (["--max-retries", "-2"], "--max-retries -2"),
    (["--systems", "G,X"], "--systems 'G,X': expected comma-separated letters from G,R,E,C,J"),
    (["--elev-mask", "95"], "--elev-mask"),
    (["--ratio", "0.5"], "--ratio"),
    (["--iono", "off"], "--iono applies to --mode single"),
    (["--no-smoothing"], "--no-smoothing applies to --mode single"),
    (["--mode", "single"], "--mode single takes no --base"),
])
def test_bad_rtk_option_is_refused_naming_it(extra, why, capsys):
    assert main(ROVER + BASE + extra) == 2
    err = capsys.readouterr().err
    assert why in err, err
    assert "nonexistent" not in err and "Traceback" not in err


@pytest.mark.parametrize("extra, why", [
    (["--ar", "off"], "--ar applies to the RTK modes"),
    (["--base-pos", "-4467102.3", "2683039.5", "-3666950.0"], "--base-pos applies to the RTK modes"),
    (["--mode", "kinematic"], "--mode kinematic needs --base SPEC"),
])
def test_bad_single_option_is_refused_naming_it(extra, why, capsys):
    assert main(ROVER + extra) == 2
    err = capsys.readouterr().err
    assert why in err, err


def test_base_lag_waits_the_bound_unless_the_base_is_typically_later():
    lag = BaseLag(0.1)
    assert lag.wait_s() == 0.1                    # nothing learnt yet: the bound
    for k in range(10):                           # base 30 ms after the rover: wait (bound)
        lag.rover(float(k), 100.0 + k)
        lag.base(float(k), 100.03 + k)
    assert lag.typical == pytest.approx(0.03) and lag.wait_s() == 0.1
    for k in range(10, 60):                       # the base now 0.4 s late: solve at once
        lag.base(float(k), 100.4 + k)             # (arrival order does not matter)
        lag.rover(float(k), 100.0 + k)
    assert lag.typical == pytest.approx(0.4) and lag.wait_s() == 0.0
    for k in range(60, 100):                      # early again: the bound once more
        lag.base(float(k), 99.9 + k)
        lag.rover(float(k), 100.0 + k)
    assert lag.typical == pytest.approx(-0.1) and lag.wait_s() == 0.1
