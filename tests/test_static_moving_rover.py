"""Static mode on a rover that moves: `coopland post` says so (gnss.rtk.static_check)
instead of leaving the user with a float solution and thousands of ambiguity resets."""

from pathlib import Path

import pytest

from gnss.io.reader import read_log
from gnss.rtk.post import merged_nav
from gnss.rtk.static_check import DISPLACEMENT_M, MOVING_EPOCHS, RoverMotion, rover_motion
from tools.cli import main

DATA = Path(__file__).resolve().parent.parent / "data"
ROVER, BASE = DATA / "sample_rover.rtcm3", DATA / "sample_base.rtcm3"   # a rover walking ~1 m/s
SHARED = (Path(__file__).resolve().parent.parent / ".." / "shared" / "data").resolve()


def _note(p: Path) -> list[str]:
    return [ln for ln in p.read_text().splitlines() if ln.startswith("% static")]


def test_static_mode_on_the_walking_sample_says_the_rover_moves(tmp_path, capsys):
    out = tmp_path / "s.pos"
    assert main(["post", str(ROVER), str(BASE), "--mode", "static", "--no-progress",
                 "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "static    : the rover moves: its Doppler speed is above 0.3 m/s at 60 of 60 epochs" in err
    assert "use --mode kinematic" in err
    [line] = _note(out)
    assert "ambiguity resets per epoch" in line


def test_kinematic_mode_on_the_same_pair_has_no_such_note(tmp_path, capsys):
    out = tmp_path / "k.pos"
    assert main(["post", str(ROVER), str(BASE), "--no-progress", "-o", str(out)]) == 0
    assert "the rover moves" not in capsys.readouterr().err
    assert _note(out) == []


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    from sim_pair_helpers import read_sim_pair

    return {kind: read_sim_pair(tmp_path_factory.mktemp(kind), kind, 120)
            for kind in ("static", "drive")}


def test_a_receiver_at_rest_does_not_move_and_a_car_does(sim):
    _, r, b = sim["static"]
    still = rover_motion(r.epochs, merged_nav(r, b))
    assert still.checked == still.with_speed == 60 and still.moving == 0
    assert still.max_speed_mps < 0.1 and not still.moves and still.describe() == ""
    _, r, b = sim["drive"]
    car = rover_motion(r.epochs, merged_nav(r, b))
    assert car.moves and car.moving >= 30 and car.max_speed_mps > 15   # it stops at lights


def test_a_good_static_run_is_not_checked(sim, tmp_path, capsys, monkeypatch):
    """The check runs only when the static run is poor: a sound one pays nothing for it."""
    import gnss.rtk.static_check as sc

    def boom(*a, **k):
        raise AssertionError("rover_motion called on a good static run")

    monkeypatch.setattr(sc, "rover_motion", boom)
    p, _, _ = sim["static"]
    out = tmp_path / "st.pos"
    assert main(["post", str(p.rover), str(p.base), "--mode", "static", "--nav", str(p.nav),
                 "--base-pos", *map(repr, map(float, p.base_ecef)), "--no-progress",
                 "-o", str(out)]) == 0
    assert _note(out) == []


def test_the_verdict():
    assert not RoverMotion(60, 0, 0, float("nan"), DISPLACEMENT_M - 1).moves   # no Doppler, metres
    assert RoverMotion(60, 0, 0, float("nan"), DISPLACEMENT_M + 1).moves
    assert not RoverMotion(60, 60, MOVING_EPOCHS - 1, 2.0, 1.0).moves         # a bump or two
    assert RoverMotion(60, 60, MOVING_EPOCHS, 2.0, 1.0).moves
    empty = rover_motion([], None)
    assert empty.checked == 0 and not empty.moves


@pytest.mark.skipif(not SHARED.is_dir(), reason="needs ../shared/data")
@pytest.mark.parametrize("rover, base", [
    ("swift-gnss-converters/week-rollover-STR17.rtcm3", "swift-gnss-converters/week-rollover-STR24.rtcm3"),
    ("geofis-ppk/rover_2022-02-25_13-26-06_GNSS-1.obs", "geofis-ppk/base_2022-02-25_00-00-00_GNSS-1.obs"),
])
def test_real_receivers_at_rest_do_not_move(rover, base):
    """A reference station with Doppler (STR17, 0.03 m/s at most) and a static u-blox rover
    without Doppler whose single-point positions wander 10.5 m over 4 hours (geofis-ppk)."""
    r, b = read_log(SHARED / rover), read_log(SHARED / base)
    if "geofis" in rover:
        r.nav.merge(read_log(SHARED / "geofis-ppk/base_2022-02-25_00-00-00_GNSS-1.nav").nav)
    m = rover_motion(r.epochs, merged_nav(r, b))
    assert m.checked >= 50 and not m.moves, m
