"""Landing supervisor (Fig 3.2, thesis 6.2.1) driven by the real landing controller."""
import math

import numpy as np
import pytest

from control.quadboat.controller import (QuadBoatLandingController, QuadBoatSetup, QuadBoatState,
                                         compose_command)
from control.quadboat.supervisor import (DroneCommand, M100Limits, Supervisor, SupervisorConfig,
                                         SupervisorInput, clamp_m100)
from control.results import Status
from control.supervision import Mode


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


def plain_controller():
    """The landing controller as the simulator runs it (no disturbance observer, which would read
    the jumps between the hand-made states of these tests as disturbances)."""
    return QuadBoatLandingController(QuadBoatSetup(N=30, offset_free=False))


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
    assert sup.step(inp(-0.1, state(dx=-1.0, h=2.0))).step.ok  # the attempt has begun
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


def test_unhealthy_inputs_before_the_first_plan_defer_the_start_without_an_abort():
    sup = Supervisor(QuadBoatLandingController(QuadBoatSetup(N=30)), Recorder(), SupervisorConfig())
    for k in range(3):
        out = sup.step(inp(0.1 * k, state(dx=-3.0, h=6.0), other_age_s=0.45))
        assert out.mode == Mode.ALIGN and out.step is None and out.drone.vz == 0.0
    assert sup.aborts == 0 and [e.kind for e in sup.events] == ["wait"]
    assert "0.45 s old" in sup.events[0].reason
    out = sup.step(inp(0.3, state(dx=-3.0, h=6.0)))
    assert out.step is not None and out.step.ok
    # once begun, the same staleness is bridged by the plan, then aborts
    outs = [sup.step(inp(0.4 + 0.1 * k, state(dx=-3.0, h=6.0), other_age_s=0.45)) for k in range(7)]
    assert [o.replayed for o in outs[:5]] == [1, 2, 3, 4, 5] and sup.aborts == 1


def test_uncertain_estimate_pauses_the_descent_holds_the_height_and_resumes():
    cfg = SupervisorConfig(gnss_sigma_max_m=0.1, gnss_grace_s=0.25)
    sup = Supervisor(plain_controller(), Recorder(), cfg)
    for k in range(5):  # far away (ALIGN): the drone stays on the zone's plateau, sigma does not matter
        assert sup.step(inp(0.1 * k, state(dx=-8.0), rel_sigma_m=0.25)).mode == Mode.ALIGN
    outs = [sup.step(inp(0.5 + 0.1 * k, state(dx=-0.2, dy=0.1, h=3.0), rel_sigma_m=0.15)) for k in range(6)]
    modes = [o.mode for o in outs]
    assert modes[:3] == [Mode.DESCEND] * 3 and modes[3:] == [Mode.PAUSE] * 3
    assert sup.aborts == 0
    ev = [e for e in sup.events if e.mode == "pause"][0]
    assert ev.reason.startswith("descent paused at 3.00 m: relative position sigma 0.150 m > 0.1 m")
    # paused: the horizontal MPC keeps aligning, the height above the deck (3.0 m, which clears the
    # zone at radius 0.2 + 3 * 0.15 m) is held, so the vertical speed command is ~0 on a flat deck
    o = outs[-1]
    assert abs(o.drone.vz) < 1e-9
    h_cmd = compose_command(sup.ctrl.setup, state(dx=-0.2, dy=0.1, h=3.0), o.step.horizontal.command, 0.0)
    assert o.drone.phi == pytest.approx(h_cmd.phi) and o.drone.theta == pytest.approx(h_cmd.theta)
    assert o.boat.v == pytest.approx(o.step.horizontal.command[2])
    # the fix comes back: the descent resumes where it was
    o = sup.step(inp(1.1, state(dx=-0.2, dy=0.1, h=3.0), rel_sigma_m=0.03))
    assert o.mode == Mode.DESCEND and o.drone.vz < 0 and sup.aborts == 0
    assert sup.events[-1].reason.startswith("descent resumed: relative position sigma 0.030 m")


def test_paused_height_clears_the_zone_dilated_by_the_uncertainty_and_follows_the_deck():
    sup = Supervisor(plain_controller(), Recorder(),
                     SupervisorConfig(gnss_grace_s=0.0, pause_clearance_m=0.2, pause_sigma_k=3.0))
    heave, rate = np.full(31, 0.3), np.full(31, 0.4)  # deck 0.3 m above its mean, rising at 0.4 m/s
    o = sup.step(inp(0.0, state(dx=0.6, dy=0.0, h=1.3), rel_sigma_m=0.12, heave=heave, heave_rate=rate))
    assert o.mode == Mode.PAUSE
    # the drone may be at radius 0.6 + 3 * 0.12 m, where the bound is 4 (0.96 - 0.5) / 1.5 = 1.227 m;
    # 0.2 m above that; now 1.0 m above the deck: climb 1/s * 0.427 m plus the deck's rate
    assert o.drone.vz == pytest.approx(0.4 + (4 * (0.96 - 0.5) / 1.5 + 0.2 - 1.0), abs=1e-9)


def test_an_estimate_too_poor_or_a_pause_too_long_aborts():
    cfg = SupervisorConfig(gnss_sigma_max_m=0.1, gnss_sigma_abort_m=0.3, gnss_grace_s=0.0, pause_max_s=1.0)
    sup = Supervisor(plain_controller(), Recorder(), cfg)
    assert sup.step(inp(0.0, state(dx=-0.3, h=3.0), rel_sigma_m=0.2)).mode == Mode.PAUSE
    assert sup.step(inp(0.1, state(dx=-0.3, h=3.0), rel_sigma_m=0.35)).mode == Mode.ABORT
    assert sup.abort_reasons == ["GNSS relative position sigma 0.350 m > 0.3 m while paused"]
    sup = Supervisor(plain_controller(), Recorder(), cfg)
    modes = [sup.step(inp(0.1 * k, state(dx=-0.3, h=3.0), rel_sigma_m=0.2, gnss_quality="float")).mode
             for k in range(13)]
    assert modes[:11] == [Mode.PAUSE] * 11 and modes[11] == Mode.ABORT
    assert sup.abort_reasons[0].startswith("GNSS relative position sigma 0.200 m, RTK float > 0.1 m for 1.1 s")


def test_infeasible_vertical_qp_climbs_on_the_horizontal_plan_for_m_samples_then_aborts():
    sup = Supervisor(plain_controller(), Recorder(),
                     SupervisorConfig(replay_max=3, safe_altitude_m=8.0))
    # 1 m out, 1.5 m above the deck, sinking at 1 m/s and drifting outwards at 2 m/s relative: the
    # bound (1.33 m here) rises faster than the drone can climb, but it is not inside the zone yet
    st = state(dx=-1.0, dy=0.0, h=1.5, v=0.0, vz=-1.0)
    outs = [sup.step(inp(0.1 * k, st)) for k in range(4)]
    for o in outs[:3]:
        assert o.mode == Mode.DESCEND and o.step.status == Status.INFEASIBLE and o.step.horizontal.ok
        assert o.drone.vz == pytest.approx(sup.ctrl.vertical.cfg.u_max)
        # the attitude is the horizontal MPC's, corrected for the commanded climb (4.15)
        c = compose_command(sup.ctrl.setup, st, o.step.horizontal.command, sup.ctrl.vertical.cfg.u_max)
        assert (o.drone.phi, o.drone.theta) == pytest.approx((c.phi, c.theta))
    assert [e.kind for e in sup.events].count("climb") == 3 and sup.aborts == 1
    assert outs[3].mode == Mode.ABORT and sup.abort_reasons[0].startswith("QP infeasible for 4 samples: vertical")
    # a feasible step in between restarts the count (no disturbance observer, no unexplained-
    # acceleration pause: the hand-made state jumps here)
    sup = Supervisor(QuadBoatLandingController(QuadBoatSetup(N=30, offset_free=False)), Recorder(),
                     SupervisorConfig(replay_max=1, dist_accel_max=math.inf))
    assert sup.step(inp(0.0, st)).mode == Mode.DESCEND
    assert sup.step(inp(0.1, state(dx=-1.0, dy=0.0, h=3.0, v=2.0))).step.ok
    assert sup.step(inp(0.2, st)).mode == Mode.DESCEND and sup.aborts == 0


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


def _predicted(o, h=2.0, dvy=0.0):
    """The state the last plan predicted for the next sample (optionally with a velocity kick)."""
    x = np.array(o.step.horizontal.x_pred[1], float)
    x[3] += dvy
    return QuadBoatState(x, h, 0.0, 0.0)


def test_unexplained_acceleration_pauses_the_descent_until_the_prediction_matches_again():
    sup = Supervisor(plain_controller(), Recorder(), SupervisorConfig(dist_accel_max=1.0, dist_settle_s=1.0))
    o = sup.step(inp(0.0, state(dx=-0.3, dy=0.1, h=2.0, v=2.0)))
    assert o.mode == Mode.DESCEND and math.isnan(sup.unexplained_accel)  # nothing predicted yet
    for k in range(1, 5):  # the drone does what the plan predicted: nothing unexplained
        o = sup.step(inp(0.1 * k, _predicted(o)))
        assert o.mode == Mode.DESCEND and sup.unexplained_accel < 1e-6
    assert o.drone.vz < -0.5  # descending
    # a gust: the north velocity is 0.2 m/s off the prediction after 0.1 s, 2 m/s^2 unexplained
    o = sup.step(inp(0.5, _predicted(o, dvy=0.2)))
    assert sup.unexplained_accel == pytest.approx(2.0, rel=1e-6)
    assert o.mode == Mode.PAUSE and sup.aborts == 0
    assert "unexplained horizontal acceleration 2.00 m/s^2 > 1.0 m/s^2" in sup.events[-1].reason
    assert o.drone.vz >= -1e-9  # no longer descending on a plan the measurements contradict
    modes = []
    for k in range(6, 17):
        o = sup.step(inp(0.1 * k, _predicted(o)))
        modes.append(o.mode)
    # resumed once the prediction has matched for dist_settle_s (the gust was last seen at 0.5 s)
    assert modes[:modes.index(Mode.DESCEND)] == [Mode.PAUSE] * 9 and modes[-1] == Mode.DESCEND
    assert sup.events[-1].reason.startswith("descent resumed") and sup.aborts == 0


def test_paused_height_clears_the_zone_where_the_relative_velocity_carries_the_drone():
    # paused 0.6 m out at 1.3 m, drifting outwards at 0.5 m/s relative to the boat (2.5 vs 2 m/s):
    # in pause_lookahead_s = 1 s it is 1.1 m out, where the bound is 4 (1.1 - 0.5) / 1.5 = 1.6 m
    cfg = SupervisorConfig(gnss_grace_s=0.0, pause_clearance_m=0.2, pause_sigma_k=0.0, pause_lookahead_s=1.0)
    sup = Supervisor(plain_controller(), Recorder(), cfg)
    o = sup.step(inp(0.0, state(dx=0.6, dy=0.0, h=1.3, v=2.5), rel_sigma_m=0.12))
    assert o.mode == Mode.PAUSE
    assert o.drone.vz == pytest.approx(4 * (1.1 - 0.5) / 1.5 + 0.2 - 1.3, abs=1e-9)
    # drifting inwards, the height at the pause (above the bound here) is held
    sup = Supervisor(plain_controller(), Recorder(), cfg)
    o = sup.step(inp(0.0, state(dx=0.6, dy=0.0, h=1.3, v=1.5), rel_sigma_m=0.12))
    assert o.mode == Mode.PAUSE and abs(o.drone.vz) < 1e-9


def test_paused_climb_stays_within_what_the_running_controller_can_follow():
    # the paused controller keeps running and corrects its attitude for its own vertical plan; from
    # a climb faster than k_w u_min + tau_w (g - 0.1) its -2.5 m/s descent command would ask for
    # more than free fall
    sup = Supervisor(plain_controller(), Recorder(), SupervisorConfig(gnss_grace_s=0.0, climb_rate=3.0))
    # 0.9 m out at 1 m, sigma 0.2 m: the zone bound at 0.9 + 3 * 0.2 m is 2.67 m, 1.87 m of climb
    o = sup.step(inp(0.0, state(dx=0.9, dy=0.0, h=1.0, v=2.0), rel_sigma_m=0.2))
    q, vc = sup.ctrl.setup.quad, sup.ctrl.vertical.cfg
    vmax = 0.95 * (q.k_w * vc.u_min + q.tau_w * (9.81 - 0.1))
    assert o.mode == Mode.PAUSE and o.drone.vz == pytest.approx(vmax) and 1.0 < vmax < 1.4
    # the controller's fastest descent command composes from that climb and from a faster one
    # (whose downward acceleration compose_command bounds at -0.9 g), within the attitude limit
    u = o.step.horizontal.command
    lim = sup.ctrl.setup.attitude_limit
    for vz in (vmax, 1.5):
        cmd = compose_command(sup.ctrl.setup, state(dx=0.9, h=1.0, vz=vz), u, vc.u_min)
        assert abs(cmd.phi) <= lim and abs(cmd.theta) <= lim and cmd.vz == vc.u_min
    o = sup.step(inp(0.1, state(dx=0.0, dy=0.0, h=3.0, v=2.0, vz=vmax), rel_sigma_m=0.2))
    assert o.mode == Mode.PAUSE and o.step.ok


def test_config_rejects_a_non_positive_disturbance_threshold():
    with pytest.raises(ValueError, match="dist_accel_max"):
        SupervisorConfig(dist_accel_max=0.0)
    with pytest.raises(ValueError, match="pause_lookahead_s"):
        SupervisorConfig(pause_lookahead_s=-1.0)


def test_paused_drone_climbs_as_the_vertical_plan_does_where_its_safety_bound_rises():
    # 0.6 m out at 1.6 m, 1.5 m/s outwards relative: the horizontal plan overshoots to 1.18 m out,
    # the bound along it rises, and the vertical MPC climbs; the hold alone (no lookahead, no sigma
    # dilation) would keep vz = 0 here
    cfg = SupervisorConfig(gnss_grace_s=0.0, pause_sigma_k=0.0, pause_lookahead_s=0.0)
    sup = Supervisor(plain_controller(), Recorder(), cfg)
    st = state(dx=0.6, dy=0.0, h=1.6, v=3.5)
    o = sup.step(inp(0.0, st, rel_sigma_m=0.12))
    assert sup._pause_vz(inp(0.1, st, rel_sigma_m=0.12)) == 0.0
    assert o.mode == Mode.PAUSE and o.step.ok and o.step.horizontal.x_pred[:, 0].max() > 1.1
    mpc_vz = float(o.step.vertical.command[0])
    assert mpc_vz > 0.5 and o.drone.vz == pytest.approx(mpc_vz)
