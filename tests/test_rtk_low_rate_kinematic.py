"""A kinematic rover logged at a low rate (a car every 5 s) or solved without a dynamics model:
the filter follows it (the lost-rover test re-seeds the position from the SPP and keeps the
ambiguities; the Doppler slip test's tolerance grows with the interval; the left-out epochs'
loss-of-lock flags reach the next kept one, gnss.io.window) and never fixes wrong.
Before, the simulated M8P drive at 5 s restarted at 233 of 240 epochs and never fixed, and
without dynamics at 1 Hz fixed 9.6 % of its epochs."""


from dataclasses import replace

import numpy as np
import pytest
from sim_pair_helpers import read_sim_pair

from gnss.io.window import TimeWindow
from gnss.rtk import RtkOptions, RtkSolver, post_process
from gnss.rtk.slipdetect import doppler_threshold
from gnss.solution.model import Q_FIX


def test_the_doppler_tolerance_grows_as_the_cube_of_the_interval_beyond_1_s():
    assert doppler_threshold(5.0, 0.2) == doppler_threshold(5.0, 1.0) == 5.0
    assert doppler_threshold(5.0, 2.0) == 40.0 and doppler_threshold(5.0, 5.0) == 625.0


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    return read_sim_pair(tmp_path_factory.mktemp("drive"), "drive", 600)


def _run(drive, interval=None, **kw):
    p, r, b = drive
    r = replace(r, epochs=TimeWindow(interval_s=interval).apply(r.epochs))   # the fixture's kept
    opt = RtkOptions(base_pos=tuple(float(v) for v in p.base_ecef), **kw)
    solver = RtkSolver(opt)
    sols = post_process(r, b, opt, solver=solver)
    t = np.array([s.time.seconds for s in sols])
    fx = np.array([s.status == Q_FIX for s in sols])
    err = np.linalg.norm(np.array([s.pos for s in sols])[fx] - p.truth_at(t[fx]), axis=1)
    return fx.mean(), err, solver.stats


def test_a_car_logged_every_5_s_fixes_and_never_wrong(drive):
    rate, err, stats = _run(drive, 5.0)
    assert stats["restarts"] > 0          # the lost-rover test does fire at this rate
    assert rate >= 0.6, rate              # 0.0 before; 0.84 now on these 600 s
    assert (err < 0.1).all(), err.max()


def test_without_a_dynamics_model_the_rover_is_followed_at_1_hz(drive):
    rate, err, _ = _run(drive, dynamics=False)
    assert rate >= 0.9, rate              # 0.096 before
    assert (err < 0.1).all(), err.max()
