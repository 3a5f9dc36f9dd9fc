"""Closed-loop landings on the nonlinear quadcopter and boat models (Algorithm 2)."""
import numpy as np
import pytest

from control.mpc.safety import SafetyZone
from control.quadboat.controller import QuadBoatLandingController, QuadBoatSetup
from control.quadboat.model import SineHeave
from control.quadboat.sim import simulate_landing

VZ_TD = -0.5


def start(dx=-15.0, dy=3.0, h=10.0, v=2.0):
    drone = np.zeros(12)
    drone[0], drone[1], drone[2], drone[3] = dx, dy, h, v
    return drone, np.array([0.0, 0.0, v, 0.0])


def check_safe_landing(ctrl, log):
    assert not log.aborted and log.touchdown_time is not None, log.status[-5:]
    zone = ctrl.vertical.cfg.zone
    # the danger zone is never entered (1 cm for the nonlinear-vs-linear model mismatch)
    assert zone.violation(log.dx, log.dy, log.h_rel).max() <= 0.01
    assert log.touchdown_rel_vz >= VZ_TD - 0.02
    assert np.hypot(*log.touchdown_offset) < zone.dl
    bad = [c for c in log.commands if not c.motors_off and not ctrl.command_within_limits(c)]
    assert not bad


@pytest.mark.parametrize("shape", ["square", "circle"])
def test_landing_from_offset_is_safe_and_soft(shape):
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=50, zone=SafetyZone(shape=shape)))
    log = simulate_landing(ctrl, *start(), T=40.0)
    check_safe_landing(ctrl, log)
    assert log.failures == 0
    assert "lqr" in log.status  # the terminal-set hand-over is used near the end


def test_mpc2_descends_only_when_landing_is_reachable():
    logs = {}
    for b1 in (True, False):
        ctrl = QuadBoatLandingController(QuadBoatSetup(N=50, b1_scaling=b1))
        log = simulate_landing(ctrl, *start(dx=-40.0, dy=0.0), T=60.0)
        check_safe_landing(ctrl, log)
        logs[b1] = log
    mpc2, mpc1 = logs[True], logs[False]
    i2 = int(round(2.0 / 0.1))
    # MPC1 (altitude always penalised) drops towards the safety altitude at once (Fig 4.7a);
    # MPC2 keeps its altitude until the horizontal plan reaches the landing area.
    assert mpc1.drone[i2, 2] < 7.5
    assert mpc2.drone[i2, 2] > 9.9
    assert abs(mpc2.touchdown_time - mpc1.touchdown_time) < 2.0  # similar rendezvous time


def test_mpc2_altitude_is_held_while_the_plan_cannot_land():
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=30, b1_scaling=True))
    drone, boat = start(dx=-40.0, dy=0.0)
    from control.quadboat.sim import measure
    step = ctrl.step(measure(ctrl, drone, boat))
    assert step.ok and np.all(step.vertical.extra["b1"] == 0)
    assert abs(step.command.vz) < 1e-3


def test_wind_gust_mid_descent_is_absorbed_without_entering_danger_zone():
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=50))

    def gust(t):  # strong gust from behind during the final approach (Fig 4.8)
        return np.array([4.0, 1.5, 0.0]) if 7.0 <= t < 8.0 else np.zeros(3)

    log = simulate_landing(ctrl, *start(dx=-40.0, dy=0.0), T=60.0, accel_ext=gust)
    check_safe_landing(ctrl, log)
    assert log.dx.max() > 1.5  # the gust pushed the drone past the deck ...
    i = np.argmax(log.dx)
    assert log.h_rel[i] >= ctrl.vertical.cfg.zone.h_min(log.dx[i], log.dy[i]) - 0.01  # ... while it stayed high


def test_landing_on_heaving_deck_uses_the_heave_prediction():
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=50))
    heave = SineHeave(amplitude=0.8, frequency_hz=0.1)  # thesis 4.5.2: 10 s period, 0.8 m
    log = simulate_landing(ctrl, *start(dx=-10.0, dy=1.0, h=8.0), T=60.0, heave=heave)
    check_safe_landing(ctrl, log)
    assert np.all(log.h_rel >= -0.01)
    # planning for a flat deck instead hits the rising deck faster than the touchdown limit
    blind = QuadBoatLandingController(QuadBoatSetup(N=50))
    log0 = simulate_landing(blind, *start(dx=-10.0, dy=1.0, h=8.0), T=60.0, heave=heave, predict_heave=False)
    assert log0.touchdown_rel_vz < VZ_TD < log.touchdown_rel_vz
