"""The bundled sample in data/: reproducible byte for byte, read back completely, consistent
with its truth file."""

import csv
from pathlib import Path

import numpy as np
import pytest

from gnss.geodesy import ecef_to_enu
from gnss.io.reader import read_log
from gnss.spp.solver import SppSolver
from gnss.time import GPSTime
from tools import make_sample

DATA = Path(__file__).resolve().parent.parent / "data"


@pytest.fixture(scope="module")
def built():
    return make_sample.build_sample()


@pytest.fixture(scope="module")
def logs():
    # no time hint: the streams' 1013 dates them
    return {n: read_log(DATA / n) for n in ("sample_base.rtcm3", "sample_rover.rtcm3")}


@pytest.fixture(scope="module")
def truth():
    with open(DATA / "sample_truth.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return rows


def test_generator_reproduces_committed_files(built):
    assert set(built) == set(make_sample.FILES)
    for name, content in built.items():
        assert (DATA / name).read_bytes() == content, f"{name} differs from a fresh run"
    assert sum(len(c) for c in built.values()) <= 300_000


def test_main_writes_the_files(tmp_path, built):
    assert make_sample.main(["--out", str(tmp_path)]) == 0
    for name, content in built.items():
        assert (tmp_path / name).read_bytes() == content


@pytest.mark.parametrize("name", ["sample_base.rtcm3", "sample_rover.rtcm3"])
def test_sample_decodes_completely(name, truth, logs):
    d = logs[name]
    assert d.rejects == [] and d.problems == []
    assert len(d.epochs) == make_sample.N_EPOCHS == len(truth)
    for ep, row in zip(d.epochs, truth):
        assert ep.time == GPSTime(int(row["gpst_week"]), float(row["gpst_tow"]))
        assert ep.systems == set(make_sample.SYSTEMS)
        assert len(ep.sats) >= 20
    observed = {s for ep in d.epochs for s in ep.sats}
    assert observed <= set(d.nav.satellites())
    assert d.messages["RTCM 1077"] == d.messages["RTCM 1097"] == d.messages["RTCM 1127"] == 120
    if "base" in name:
        assert np.allclose(d.station_ecef, make_sample.BASE_ECEF, atol=1e-4)
        assert d.messages["RTCM 1005"] == 12
    else:
        assert "RTCM 1005" not in d.messages


def test_sample_truth_geometry_and_spp(truth, logs):
    base = np.array([[float(r[f"base_{k}_m"]) for k in "xyz"] for r in truth])
    rover = np.array([[float(r[f"rover_{k}_m"]) for k in "xyz"] for r in truth])
    assert np.allclose(base, make_sample.BASE_ECEF, atol=1e-4)
    dist = np.linalg.norm(ecef_to_enu(rover, make_sample.BASE_ECEF), axis=1)
    assert 20.0 <= dist.min() and dist.max() <= 50.0
    speed = np.linalg.norm(np.diff(rover, axis=0), axis=1)
    assert 0.5 < np.median(speed) < 3.0       # a slow boat, 1 Hz
    for name, pos in (("sample_base.rtcm3", base), ("sample_rover.rtcm3", rover)):
        d = logs[name]
        solver = SppSolver(d.nav)
        err = np.array([np.linalg.norm(solver.solve(ep).pos - p) for ep, p in zip(d.epochs, pos)])
        assert err.max() < 5.0, name


def test_rover_carries_injected_slips_base_none(logs):
    slips = {}
    for name, d in logs.items():
        slips[name] = sum(1 for ep in d.epochs for _, s in ep.iter_signals() if s.slip)
    assert slips["sample_base.rtcm3"] == 0
    assert slips["sample_rover.rtcm3"] >= 2


def test_sample_double_differences_are_integers(truth, logs):
    """Through the whole encode/decode path and with the solver's own range model
    (transmit_states + geometric_range, not the simulator's light-time code), the base-rover
    double-differenced phase minus geometry is an integer number of cycles plus millimetres."""
    from gnss.obs import CLIGHT, carrier_frequency
    from gnss.models.orbit import geometric_range, transmit_states

    logs = {n: logs[f"sample_{n}.rtcm3"] for n in ("base", "rover")}
    pos = {n: np.array([[float(r[f"{n}_{k}_m"]) for k in "xyz"] for r in truth])
           for n in ("base", "rover")}
    resid = []
    for k in range(len(truth)):
        sd = {}
        for n, d in logs.items():
            ep = d.epochs[k]
            sats = sorted(s for s in ep.sats if s[0] == "G" and ep.signal(s, "1C") is not None)
            ephs = [d.nav.select(s, ep.time) for s in sats]
            pr = np.array([ep.signal(s, "1C").pr for s in sats])
            st = transmit_states(ephs, ep.time, pr)
            rho, _ = geometric_range(st.pos, pos[n][k])
            lam = CLIGHT / carrier_frequency("G01", "1C")
            sd[n] = {s: ep.signal(s, "1C").cp * lam - rho[i] + CLIGHT * st.clk[i]
                     for i, s in enumerate(sats)}
        common = sorted(set(sd["base"]) & set(sd["rover"]))
        ref = common[0]
        for s in common[1:]:
            dd = (sd["rover"][s] - sd["rover"][ref]) - (sd["base"][s] - sd["base"][ref])
            resid.append(dd / lam - round(dd / lam))
    resid = np.array(resid) * lam
    assert len(resid) > 1000
    assert np.abs(resid).max() < 0.05 and resid.std() < 0.01


@pytest.mark.parametrize("mode", ["kinematic", "moving-base"])
def test_sample_is_fixed_by_the_rtk_pipeline(truth, logs, mode):
    """The bundled default is what `coopland post` runs on: the project's RTK pipeline fixes it
    and lands on the truth (kinematic: rover position; moving base: baseline length)."""
    from gnss.rtk.options import RtkOptions
    from gnss.rtk.post import post_process
    from gnss.solution.model import Q_FIX

    base = np.array([[float(r[f"base_{k}_m"]) for k in "xyz"] for r in truth])
    rover = np.array([[float(r[f"rover_{k}_m"]) for k in "xyz"] for r in truth])
    sols = post_process(logs["sample_rover.rtcm3"], logs["sample_base.rtcm3"],
                        RtkOptions(mode=mode))
    fixed = [k for k, s in enumerate(sols) if s.status == Q_FIX]
    assert len(fixed) >= 0.95 * len(sols)
    if mode == "kinematic":
        err = np.linalg.norm(np.array([sols[k].pos for k in fixed]) - rover[fixed], axis=1)
    else:
        length = np.array([np.linalg.norm(sols[k].pos - sols[k].base_pos) for k in fixed])
        err = np.abs(length - np.linalg.norm(rover - base, axis=1)[fixed])
    assert np.max(err) < 0.03
