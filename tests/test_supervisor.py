"""Landing supervisor (Fig 3.2, thesis 6.2.1) driven by the real landing controller."""
import math

import numpy as np
import pytest

from control.landing import QuadBoatLandingController, QuadBoatSetup, QuadBoatState
from control.results import Status
from control.supervisor import (DroneCommand, M100Limits, Mode, Supervisor, SupervisorConfig, SupervisorInput,
                                clamp_m100)


class Recorder:
    """A VehicleInterface that keeps what was sent."""

    def __init__(self):
        self.drone, self.boat = [], []

    def send_drone(self, t, cmd):
        self.drone.append((t, cmd))

    def send_boat(self, t, cmd):
        self.boat.append((t, cmd))


class LateSolver:
    """The real controller whose solutions stop arriving after `ok_steps` samples (a solver
    overrunning its time budget)."""

    def __init__(self, ok_steps):
        self.inner = QuadBoatLandingController(QuadBoatSetup(N=30))
        self.ok_steps, self.n = ok_steps, 0
        self.setup, self.vertical = self.inner.setup, self.inner.vertical

    def step(self, state, heave=None, heave_rate=None, warm=True):
        self.n += 1
        s = self.inner.step(state, heave, heave_rate)
        if self.n > self.ok_steps:
            s.status, s.command, s.message = Status.TIME_LIMIT, None, "time limit"
        return s


def state(dx=-8.0, dy=1.0, h=6.0, v=2.0, vz=0.0):
    return QuadBoatState(np.array([dx, dy, v, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0]), h, vz, 0.0)


def inp(t, st, **kw):
    kw.setdefault("state_t", t)
    return SupervisorInput(t, st, **kw)


def test_m100_limits_are_table_6_2():
    lim = M100Limits()
    assert lim.attitude_max == pytest.approx(math.radians(35.0))
    assert lim.yaw_rate_max == pytest.approx(5 * math.pi / 6)
    cmd, clipped = clamp_m100(DroneCommand(1.0, -1.0, 4.0, -9.0), lim)
    assert clipped and cmd == DroneCommand(math.radians(35), -math.radians(35), 5 * math.pi / 6, -5.0)
    cmd, clipped = clamp_m100(DroneCommand(0.1, 0.0, 0.0, 1.0))
    assert not clipped
    with pytest.raises(ValueError):
        clamp_m100(DroneCommand(float("nan"), 0.0, 0.0, 0.0))


def test_late_solutions_replay_the_last_plan_for_m_samples_then_abort():
    ctrl = LateSolver(ok_steps=1)
    veh = Recorder()
    sup = Supervisor(ctrl, veh, SupervisorConfig(replay_max=3, safe_altitude_m=8.0))
    out = sup.step(inp(0.0, state()))
    assert out.replayed == 0 and out.step.ok
    plan_h, plan_v = out.step.horizontal.u_pred, out.step.vertical.u_pred
    for k in range(1, 4):
        out = sup.step(inp(0.1 * k, state()))
        assert out.mode == Mode.ALIGN and out.replayed == k
        # the k-th input of the stored optimal sequence, unchanged
        assert out.drone.phi == pytest.approx(plan_h[k, 0]) and out.drone.theta == pytest.approx(plan_h[k, 1])
        assert out.drone.vz == pytest.approx(plan_v[k, 0])
        assert out.boat.v == pytest.approx(plan_h[k, 2])
    out = sup.step(inp(0.4, state()))
    assert out.mode == Mode.ABORT and out.drone.vz == pytest.approx(sup.cfg.climb_rate)
    assert len(sup.abort_reasons) == 1 and "time_limit" in sup.abort_reasons[0] and "m = 3" in sup.abort_reasons[0]
    assert len(veh.drone) == 5  # every sample sent a command


def test_stale_estimate_time_stamp_is_bridged_then_aborts():
    sup = Supervisor(QuadBoatLandingController(QuadBoatSetup(N=30)), Recorder(),
                     SupervisorConfig(replay_max=2, safe_altitude_m=8.0))
    sup.step(inp(0.0, state()))
    assert sup.step(inp(0.1, state(), state_t=-0.5)).replayed == 1
    assert sup.step(inp(0.2, state(), state_t=-0.5)).replayed == 2
    assert sup.step(inp(0.3, state(), state_t=-0.5)).mode == Mode.ABORT
    assert "0.800 s old" in sup.abort_reasons[0]


def test_link_silence_beyond_m_samples_aborts():
    sup = Supervisor(QuadBoatLandingController(QuadBoatSetup(N=30)), Recorder(),
                     SupervisorConfig(replay_max=5, safe_altitude_m=8.0))
    t, modes = 0.0, []
    for k in range(12):
        t = 0.1 * k
        age = 0.1 if k < 3 else round(0.1 + 0.1 * (k - 2), 9)  # the link goes silent after sample 2
        modes.append(sup.step(inp(t, state(), other_age_s=age)).mode)
    first_abort = modes.index(Mode.ABORT)
    # age exceeds 0.3 s at sample 5; 5 replayed samples (5..9) then the abort at sample 10
    assert first_abort == 10
    assert "other vehicle" in sup.abort_reasons[0]


def test_unreliable_other_vehicle_aborts_at_once_climbs_holds_and_retries():
    cfg = SupervisorConfig(safe_altitude_m=5.0, rearm_s=0.3, max_retries=1)
    sup = Supervisor(QuadBoatLandingController(QuadBoatSetup(N=30)), Recorder(), cfg)
    out = sup.step(inp(0.0, state(dx=-1.0, h=2.0), other_reliable=False))
    assert out.mode == Mode.ABORT and out.drone.vz == pytest.approx(3.0)
    assert sup.abort_reasons == ["estimate of the other vehicle unreliable (no recent aiding)"]
    # climbing continues below the safe altitude, even once the estimate is back
    assert sup.step(inp(0.1, state(dx=-1.0, h=4.0))).mode == Mode.ABORT
    out = sup.step(inp(0.2, state(dx=-1.0, h=5.0)))
    assert out.mode == Mode.HOLD and abs(out.drone.vz) < 1e-9
    modes = [sup.step(inp(0.3 + 0.1 * k, state(dx=-1.0, h=5.0))).mode for k in range(5)]
    assert Mode.ALIGN in modes or Mode.DESCEND in modes
    assert sup.retries == 1
    # a second failure exhausts the retries: FAILED, never another attempt
    t = 1.0
    sup.step(inp(t, state(dx=-1.0, h=5.0), other_reliable=False))
    for k in range(1, 10):
        sup.step(inp(t + 0.1 * k, state(dx=-1.0, h=5.0)))
    assert sup.mode == Mode.FAILED and sup.retries == 1
    kinds = [e.mode for e in sup.events if e.kind == "mode"]
    assert kinds.count("abort") == 2 and kinds[-1] == "failed"


def test_float_gnss_during_descent_aborts_after_the_grace_time_but_not_in_alignment():
    cfg = SupervisorConfig(gnss_sigma_max_m=0.15, gnss_grace_s=0.25)
    sup = Supervisor(QuadBoatLandingController(QuadBoatSetup(N=30)), Recorder(), cfg)
    for k in range(5):  # far away (ALIGN): a float solution is acceptable
        assert sup.step(inp(0.1 * k, state(dx=-8.0), rel_sigma_m=0.4)).mode == Mode.ALIGN
    modes = [sup.step(inp(0.5 + 0.1 * k, state(dx=-0.3, dy=0.1, h=4.5), rel_sigma_m=0.4)).mode for k in range(5)]
    assert modes[:3] == [Mode.DESCEND] * 3 and modes[3] == Mode.ABORT
    assert sup.abort_reasons[0].startswith("GNSS relative position sigma 0.400 m > 0.15 m")


def test_danger_zone_entry_aborts_and_touchdown_cuts_motors():
    sup = Supervisor(QuadBoatLandingController(QuadBoatSetup(N=30)), Recorder())
    # 1.5 m out at 1 m height: the bound there is 4 * (1.5 - 0.5) / 1.5 = 2.67 m
    assert sup.step(inp(0.0, state(dx=-1.5, dy=0.0, h=1.0))).mode == Mode.ABORT
    assert "danger zone by 1.67 m" in sup.abort_reasons[0]
    sup2 = Supervisor(QuadBoatLandingController(QuadBoatSetup(N=30)), Recorder())
    out = sup2.step(inp(0.0, state(dx=0.05, dy=0.0, h=0.04, v=2.0)))
    assert out.mode == Mode.TOUCHDOWN and out.drone.motors_off
    assert sup2.step(inp(0.1, state(dx=0.05, h=0.0))).drone.motors_off


def test_time_must_advance():
    sup = Supervisor(QuadBoatLandingController(QuadBoatSetup(N=30)), Recorder())
    sup.step(inp(1.0, state()))
    with pytest.raises(ValueError, match="not after"):
        sup.step(inp(1.0, state()))
    with pytest.raises(ValueError, match="replay_max"):
        SupervisorConfig(replay_max=-1)


def test_touchdown_height_off_the_landing_area_goes_around():
    sup = Supervisor(QuadBoatLandingController(QuadBoatSetup(N=30)), Recorder())
    # 0.55 m out: bound 4 * 0.05 / 1.5 = 0.13 m, 0.09 m deep (below the 0.1 m abort depth)
    out = sup.step(inp(0.0, state(dx=0.55, dy=0.0, h=0.04)))
    assert out.mode == Mode.ABORT and not out.drone.motors_off and out.drone.vz > 0
    assert sup.abort_reasons[0].startswith("touchdown height reached 0.55 m from the deck centre")
