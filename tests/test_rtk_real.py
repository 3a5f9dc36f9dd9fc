"""RTK on real receiver logs against surveyed truth (shared data; skipped where absent)."""

import numpy as np
import pytest

from gnss.geodesy import ecef_to_enu
from gnss.io.reader import read_log
from gnss.rtk import RtkOptions, post_process
from gnss.solution.model import Q_FIX, Q_FLOAT

STR24 = np.array([-4467074.3577, 2683011.9038, -3667008.2845])  # 1006 ARP
STR17 = np.array([-4467102.3061, 2683039.5304, -3666949.9820])
SEPT = np.array([-3962108.673, 3381309.574, 3668678.638])
SEPT_BASE = (-3959400.631, 3385704.533, 3667523.111)
N_STR = 300


@pytest.fixture(scope="module")
def str_pair():
    from tests.conftest import read_str_pair

    return read_str_pair(N_STR)


def _with_base(sols, base):
    t0 = base.epochs[0].time.seconds
    return [s for s in sols if s.time.seconds >= t0 - 0.01]


def test_str_kinematic_fixes_and_is_centimetric(str_pair):
    rover, base = str_pair
    assert np.allclose(base.station_ecef, STR17, atol=1e-3)  # base position from RTCM 1006
    sols = _with_base(post_process(rover, base, RtkOptions()), base)
    assert len(sols) >= 280
    fixed = [s for s in sols if s.status == Q_FIX]
    assert len(fixed) >= 0.99 * len(sols)
    enu = np.array([ecef_to_enu(s.pos, STR24) for s in fixed])
    assert np.all(np.linalg.norm(enu, axis=1) < 0.10)             # no wrong fix
    assert np.sqrt(np.mean(enu[:, 0] ** 2 + enu[:, 1] ** 2)) < 0.01
    # antenna phase-centre offsets are not modelled: a few cm up, as in RTKLIB (44 mm)
    assert 0.0 < np.mean(enu[:, 2]) < 0.07


def test_str_moving_base_length(str_pair):
    rover, base = str_pair
    sols = _with_base(post_process(rover, base, RtkOptions(mode="moving-base")), base)
    fixed = [s for s in sols if s.status == Q_FIX]
    assert len(fixed) >= 0.99 * len(sols)
    lengths = np.array([np.linalg.norm(s.pos - s.base_pos) for s in fixed])
    assert abs(lengths.mean() - 70.310) < 0.003
    # the base really is its own SPP, metres from its surveyed position
    assert max(np.linalg.norm(s.base_pos - STR17) for s in fixed) > 0.3


def test_str_instantaneous_ar(str_pair):
    rover, base = str_pair
    rover = type(rover)(**{**rover.__dict__, "epochs": rover.epochs[:60]})
    sols = _with_base(post_process(rover, base, RtkOptions(ar="instantaneous")), base)
    fixed = [s for s in sols if s.status == Q_FIX]
    assert len(fixed) >= 0.9 * len(sols)
    assert all(np.linalg.norm(s.pos - STR24) < 0.10 for s in fixed)


def test_sept078_fix_rate(shared):
    d = "cssrlib/"
    rover = read_log(shared(d + "SEPT078M1.21O"))
    base = read_log(shared(d + "3034078M1.21O"))
    rover.nav.merge(read_log(shared(d + "SEPT078M.21P")).nav)
    sols = post_process(rover, base, RtkOptions(base_pos=SEPT_BASE))
    assert len(sols) == 60
    fixed = [s for s in sols if s.status == Q_FIX]
    assert len(fixed) >= 0.87 * 60
    assert all(np.linalg.norm(s.pos - SEPT) < 0.10 for s in fixed)
    # 5.3 km baseline between the two truths
    assert abs(np.linalg.norm(np.array(SEPT_BASE) - SEPT) - 5290.0) < 1.0


def test_cli_writes_rtklib_pos(shared, tmp_path):
    from tools.cli.post_rtk import main

    d = "cssrlib/"
    out = tmp_path / "sept.pos"
    rc = main([str(shared(d + "SEPT078M1.21O")), str(shared(d + "3034078M1.21O")),
               "--nav", str(shared(d + "SEPT078M.21P")), "--base-pos", *map(str, SEPT_BASE),
               "--ar", "continuous", "--ratio", "3", "--enu", "--no-progress", "-o", str(out)])
    assert rc == 0
    rows = [ln.split() for ln in out.read_text().splitlines() if not ln.startswith("%")]
    assert len(rows) == 60
    enu = np.array([[float(v) for v in r[2:5]] for r in rows])
    truth = ecef_to_enu(SEPT, np.array(SEPT_BASE))
    q = np.array([int(r[5]) for r in rows])
    assert set(q) <= {Q_FIX, Q_FLOAT}
    assert np.all(np.linalg.norm(enu[q == Q_FIX] - truth, axis=1) < 0.10)


def test_missing_base_position_is_a_clear_error(shared):
    d = "cssrlib/"
    rover = read_log(shared(d + "SEPT078M1.21O"))
    base = read_log(shared(d + "3034078M1.21O"))
    base.stations.clear()
    with pytest.raises(ValueError, match="no base position"):
        post_process(rover, base, RtkOptions())


def test_logs_from_different_days_are_refused(shared):
    d = "swift-gnss-converters/"
    rover = read_log(shared(d + "dropped-packets-STR24.rtcm3"))
    base = read_log(shared(d + "missing-beidou-STR17.rtcm3"))
    with pytest.raises(ValueError, match="do not overlap in time"):
        post_process(rover, base, RtkOptions())


def test_four_satellites_are_never_fixed(str_pair):
    """STR with Galileo only: 4 common satellites above 15 deg. A wrong integer set fits
    four satellites' phases exactly; it was once fixed and held 1.4 m off. Now: float."""
    rover, base = str_pair
    sols = _with_base(post_process(rover, base, RtkOptions(systems="E")), base)
    assert all(s.status == Q_FLOAT for s in sols)
    assert all("fewer than 5" in s.reason for s in sols)
    assert np.linalg.norm(sols[-1].pos - STR24) < 2.0


def test_str_first_200_fixed_solutions_are_pinned(str_pair):
    """Speed work must not move results: the fixed solutions of the first 200 STR epochs,
    kinematic and moving-base, equal (1e-6 m) those recorded in tests/data before it."""
    from pathlib import Path

    rover, base = str_pair
    rover = type(rover)(**{**rover.__dict__, "epochs": rover.epochs[:200]})
    ref: dict[str, dict[float, np.ndarray]] = {}
    path = Path(__file__).parent / "data" / "rtk_str200_fixed.csv"
    for ln in path.read_text().splitlines():
        if ln.startswith("#"):
            continue
        mode, *vals = ln.split(",")
        v = np.array([float(x) for x in vals])
        ref.setdefault(mode, {})[round(v[0], 3)] = v[1:]
    assert set(ref) == {"kinematic", "moving-base"}
    for mode, want in ref.items():
        # recorded before GLONASS AR existed: the GLONASS-float model is what stays pinned
        sols = post_process(rover, base, RtkOptions(mode=mode, glonass_ar="off"))
        got = {round(s.time.seconds, 3): np.concatenate([s.pos, s.base_pos])
               for s in sols if s.status == Q_FIX}
        assert sorted(got) == sorted(want), mode
        err = max(float(np.max(np.abs(got[t] - want[t]))) for t in want)
        assert err < 1e-6, f"{mode}: fixed solutions moved by {err:.3g} m"


def test_batched_base_rows_equal_per_epoch_rows(str_pair):
    """build_zd_many (one orbit evaluation for many epochs) gives the rows build_zd gives."""
    from gnss.rtk.zd import build_zd, build_zd_many

    _, base = str_pair
    eps = base.epochs[:40]
    many = build_zd_many(eps, base.nav, "GRECJ", 2)
    for e, z in zip(eps, many):
        one = build_zd(e, base.nav, "GRECJ", 2)
        assert one.keys() == z.keys() and one.excluded == z.excluded
        assert np.max(np.abs(one.sat_pos - z.sat_pos)) < 1e-6           # m
        assert np.max(np.abs(one.sat_clk - z.sat_clk)) * 299792458.0 < 1e-6
        assert np.array_equal(one.cp, z.cp) and np.array_equal(one.pr, z.pr)


def test_cached_ephemeris_selection_matches_the_store(str_pair):
    """The interval cache of gnss.rtk.zd picks what EphemerisStore.select picks, on a sweep
    of times across ephemeris changes (every 97 s over 6 h)."""
    from gnss.rtk.zd import _select_ephemerides

    _, base = str_pair
    nav = base.nav
    sats = nav.satellites()
    t0 = base.epochs[0].time
    changes = 0
    prev = None
    for k in range(-120, 120):
        t = t0 + 97.0 * k
        got, _ = _select_ephemerides(nav, sats, t)
        want = [nav.select(s, t) for s in sats]
        assert all(g is w for g, w in zip(got, want)), t.iso()
        changes += prev is not None and any(a is not b for a, b in zip(got, prev))
        prev = got
    assert changes >= 3  # the sweep really crossed ephemeris boundaries
