"""Backward and combined RTK solutions (``coopland post --solution``, RtkOptions.solution;
RTKLIB's pos1-soltype): the backward run takes the forward run's slips one epoch later
(gnss.rtk.slip_record), the combination follows RTKLIB's combres (gnss.rtk.combine)."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from conftest import read_str_pair
from gnss.obs import Epoch
from gnss.rtk import RtkOptions, post_process
from gnss.rtk.combine import VALID_MIN_M, combine, combine_one, fixes_agree, smoothed
from gnss.rtk.slip_record import SlipRecord
from gnss.solution.model import Q_FIX, Q_FLOAT, Q_SINGLE, Solution
from gnss.time import GPSTime
from tools.cli import main

DATA = Path(__file__).resolve().parent.parent / "data"
T = GPSTime(2410, 36000.0)


def _sol(status, pos, sigma=0.01, ratio=5.0, t=T):
    return Solution(time=t, status=status, pos=np.asarray(pos, float),
                    cov=np.eye(3) * sigma ** 2, ratio=ratio)


# ---------------------------------------------------------------------------- the rules
def test_a_fix_wins_over_a_float_and_a_solution_over_none():
    fix, flt = _sol(Q_FIX, [1, 2, 3]), _sol(Q_FLOAT, [1.2, 2, 3])
    assert combine_one(flt, fix) is fix and combine_one(fix, flt) is fix
    none = Solution(time=T)
    assert combine_one(none, flt) is flt and combine_one(flt, none) is flt


def test_two_fixes_that_agree_are_smoothed():
    f, b = _sol(Q_FIX, [0.0, 0, 0], 0.01, ratio=9), _sol(Q_FIX, [0.02, 0, 0], 0.02, ratio=4)
    c = combine_one(f, b)
    assert c.status == Q_FIX and c.ratio == 4
    # inverse-variance weights 4:1
    assert c.pos[0] == pytest.approx(0.004) and c.cov[0, 0] == pytest.approx(0.0001 * 0.8)


def test_two_fixes_that_disagree_make_a_float_with_the_reason():
    f, b = _sol(Q_FIX, [0.0, 0, 0], 0.005), _sol(Q_FIX, [0.19, 0, 0], 0.005)
    c = combine_one(f, b)
    assert c.status == Q_FLOAT
    assert c.reason.startswith("combined: the forward and backward fixes differ by 0.190 m")
    assert fixes_agree(f, b) == c.reason


def test_a_small_difference_of_held_fixes_is_not_a_disagreement():
    # beyond 4 sigma of the held fixes' formal sigma, but within VALID_MIN_M
    f, b = _sol(Q_FIX, [0.0, 0, 0], 0.0005), _sol(Q_FIX, [0.015, 0, 0], 0.0005)
    assert 0.015 < VALID_MIN_M and fixes_agree(f, b) == ""
    assert combine_one(f, b).status == Q_FIX


def test_single_point_solutions_are_not_averaged_with_themselves():
    f, b = _sol(Q_SINGLE, [0.0, 0, 0], 3.0), _sol(Q_SINGLE, [0.0, 0, 0], 3.0)
    assert combine_one(f, b) is f


def test_smoothed_refuses_a_covariance_that_is_not_positive_definite():
    assert smoothed(np.zeros(3), np.zeros((3, 3)), np.zeros(3), np.eye(3)) is None
    assert smoothed(np.zeros(3), np.full((3, 3), np.nan), np.zeros(3), np.eye(3)) is None
    f = _sol(Q_FLOAT, [0, 0, 0])
    assert combine_one(f, replace(f, cov=np.full((3, 3), np.nan))) is f


def test_combine_needs_one_solution_of_each_per_epoch():
    with pytest.raises(ValueError, match="2 forward and 1 backward"):
        combine([Solution(time=T)] * 2, [Solution(time=T)])


def test_the_backward_run_gets_the_slips_of_the_next_later_epoch():
    r = [Epoch(T + k) for k in range(4)]
    b = [Epoch(T + k) for k in range(0, 4, 2)]
    rec = SlipRecord()
    for k, e in enumerate(r):
        rec.note_rover(e, {("G01", k)} if k in (1, 3) else set())
    rec.note_base(b[0], set())
    rec.note_base(b[1], {("R02", 0)})
    back = rec.backward(r)
    assert [back.rover(e) for e in r] == [{("G01", 1)}, set(), {("G01", 3)}, set()]
    assert back.base(b[0]) == {("R02", 0)} and back.base(b[1]) == set()


def test_solution_option_is_checked():
    with pytest.raises(ValueError, match="solution"):
        RtkOptions(solution="smoothed")
    with pytest.raises(ValueError, match="moving-base mode is solved forward only"):
        RtkOptions(solution="combined", mode="moving-base")


# ---------------------------------------------------------------------------- whole runs
@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """A simulated u-blox M8P car drive (bridges, streets, slips, half cycles), 400 s."""
    from sim_pair_helpers import read_sim_pair

    return read_sim_pair(tmp_path_factory.mktemp("drive"), "drive", 400)


def _runs(r, b, **kw):
    return {sol: post_process(r, b, RtkOptions(solution=sol, **kw))
            for sol in ("forward", "backward", "combined")}


def test_drive_combined_fixes_where_either_direction_did_and_none_wrong(drive):
    p, r, b = drive
    fixed = {}
    for sol, sols in _runs(r, b, base_pos=p.base_ecef).items():
        assert len(sols) == len(r.epochs)
        t = np.array([s.time.seconds for s in sols])
        fx = np.array([s.status == Q_FIX for s in sols])
        err = np.linalg.norm(np.array([s.pos for s in sols])[fx] - p.truth_at(t[fx]), axis=1)
        assert (err < 0.1).all(), (sol, err.max())
        fixed[sol] = fx
    either = fixed["forward"] | fixed["backward"]
    assert (fixed["combined"] == either).all()
    assert fixed["combined"].sum() > fixed["forward"].sum()
    # the drive's cycle slips: the backward run resets at those the forward run found (one
    # epoch later); without them it kept ambiguities across the slips and fixed 313 epochs
    # (385 with them, forward 387), its fixes up to 5 cm off
    assert fixed["backward"].sum() >= 0.95 * fixed["forward"].sum()


def test_combined_on_str_fixes_the_epochs_before_the_first_base_epoch():
    r, b = read_str_pair(120)
    truth = np.array([-4467074.3577, 2683011.9038, -3667008.2845])
    fwd = post_process(r, b, RtkOptions())
    com = post_process(r, b, RtkOptions(solution="combined"))
    assert [s.status for s in fwd[:9]] == [Q_SINGLE] * 9   # no base epoch yet
    assert all(s.status == Q_FIX for s in com)
    assert max(np.linalg.norm(s.pos - truth) for s in com) < 0.06


# ---------------------------------------------------------------------------- commands
def test_post_writes_the_solution_type_in_the_header(tmp_path, capsys):
    out = tmp_path / "c.pos"
    assert main(["post", str(DATA / "sample_rover.rtcm3"), str(DATA / "sample_base.rtcm3"),
                 "--solution", "combined", "--no-progress", "-o", str(out)]) == 0
    head = [ln for ln in out.read_text().splitlines() if ln.startswith("% solution")]
    assert len(head) == 1 and head[0].startswith("% solution  : combined (forward and backward")
    rows = [ln for ln in out.read_text().splitlines() if not ln.startswith("%")]
    assert len(rows) == 120


@pytest.mark.parametrize("extra, why", [
    (["--mode", "single"], "--solution applies to the RTK modes"),
    (["--mode", "moving-base"], "moving-base mode is solved forward only"),
])
def test_post_refuses_a_solution_type_the_mode_cannot_take(extra, why, tmp_path, capsys):
    args = ["post", str(DATA / "sample_rover.rtcm3")]
    if extra[1] != "single":
        args.append(str(DATA / "sample_base.rtcm3"))
    assert main(args + extra + ["--solution", "backward", "-o", str(tmp_path / "o.pos")]) == 2
    assert why in capsys.readouterr().err


def test_live_refuses_a_config_asking_for_a_combined_solution(tmp_path, capsys):
    cfg = tmp_path / "rtk.toml"
    cfg.write_text('solution = "combined"\n')
    assert main(["live", "--rover", "file:/nonexistent/r.rtcm3?speed=max", "--base",
                 "file:/nonexistent/b.rtcm3?speed=max", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "coopland live solves forward in time" in err and "nonexistent" not in err
