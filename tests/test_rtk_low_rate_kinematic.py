"""A kinematic rover logged at a low rate (a car every 5 s) or solved without a dynamics model:
the filter follows it (the lost-rover test re-seeds the position from the SPP and keeps the
ambiguities; the Doppler slip test's tolerance grows with the interval; the left-out epochs'
loss-of-lock flags reach the next kept one, gnss.io.window) and never fixes wrong.
Before, the simulated M8P drive at 5 s restarted at 233 of 240 epochs and never fixed, and
without dynamics at 1 Hz fixed 9.6 % of its epochs."""


import numpy as np
import pytest

from gnss.io.reader import read_log
from gnss.io.window import TimeWindow
from gnss.rtk import RtkOptions, RtkSolver, post_process
from gnss.rtk.slipdetect import doppler_threshold
from gnss.solution.model import Q_FIX


def test_the_doppler_tolerance_grows_as_the_cube_of_the_interval_beyond_1_s():
    assert doppler_threshold(5.0, 0.2) == doppler_threshold(5.0, 1.0) == 5.0
    assert doppler_threshold(5.0, 2.0) == 40.0 and doppler_threshold(5.0, 5.0) == 625.0


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    from gnss.sim.ublox_logs import write_ublox_pair

    p = write_ublox_pair(tmp_path_factory.mktemp("drive"), "drive", 600)
    r, b, n = read_log(p.rover), read_log(p.base), read_log(p.nav)
    r.nav.merge(n.nav)
    b.nav.merge(n.nav)
    return p, r, b


def _run(drive, interval=None, **kw):
    p, r, b = drive
    r = read_log(p.rover)
    r.nav.merge(read_log(p.nav).nav)
    r.epochs = TimeWindow(interval_s=interval).apply(r.epochs)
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
