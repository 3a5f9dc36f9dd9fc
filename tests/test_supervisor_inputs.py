"""Both landing supervisors with refused inputs (control.inputs): nothing is computed from a
bad sample, it is bridged like a stale estimate (replay, then abort), the motors are never
cut on it, and every command that leaves is finite."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from control.fixedwing.controller import FixedWingSetup
from control.fixedwing.pd import FixedWingPDController
from control.fixedwing.supervisor import FixedWingSupervisor, FwSupervisorConfig, FwSupervisorInput
from control.quadboat.controller import QuadBoatLandingController, QuadBoatSetup, QuadBoatState
from control.quadboat.supervisor import Supervisor, SupervisorConfig, SupervisorInput
from control.supervision import Mode

from test_supervisor import Recorder

BAD = st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300])


def state(dx=-0.2, dy=0.1, h=0.6, v=2.0, vz=-0.3):
    return QuadBoatState(np.array([dx, dy, v, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0]), h, vz, 0.0)


def quad_sup(replay_max=3):
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=30, offset_free=False))
    return Supervisor(ctrl, Recorder(), SupervisorConfig(replay_max=replay_max, safe_altitude_m=5.0))


def _finite(cmd):
    return all(math.isfinite(v) for v in (cmd.phi, cmd.theta, cmd.psidot, cmd.vz))


def test_nan_height_just_above_the_deck_is_replayed_then_aborted_never_cut():
    """Issue 19 item 1 through the supervisor: a NaN height 0.6 m above the deck in DESCEND."""
    sup = quad_sup(replay_max=3)
    out = sup.step(SupervisorInput(0.0, state(), 0.0))
    assert out.mode == Mode.DESCEND and out.step.ok
    outs = [sup.step(SupervisorInput(0.1 * k, state(h=math.nan), 0.1 * k)) for k in range(1, 8)]
    assert [o.replayed for o in outs[:3]] == [1, 2, 3] and all(o.step is None for o in outs)
    assert outs[3].mode == Mode.ABORT and "input refused: h = nan" in sup.abort_reasons[0]
    assert not any(o.drone.motors_off for o in outs) and sup.mode != Mode.TOUCHDOWN
    assert all(_finite(o.drone) for o in outs) and sup.refused_steps == 7
    assert [e.kind for e in sup.events].count("refused") == 1  # one log line per run of refusals
    # blind climb: level, at the climb rate until the dead-reckoned height reaches 5 m
    assert outs[3].drone.vz == pytest.approx(sup.cfg.climb_rate) and outs[3].drone.phi == 0.0
    for k in range(8, 30):
        o = sup.step(SupervisorInput(0.1 * k, state(h=math.nan), 0.1 * k))
    assert o.drone.vz == 0.0 and o.mode == Mode.ABORT  # 0.6 m + 3 m/s x 1.5 s > 5 m: holding
    # the estimate comes back at the safe altitude: HOLD as usual
    o = sup.step(SupervisorInput(3.0, state(dx=-1.0, h=5.2, vz=0.0), 3.0))
    assert o.mode == Mode.HOLD and _finite(o.drone)


def test_refusal_before_the_first_plan_holds_without_an_abort():
    sup = quad_sup()
    out = sup.step(SupervisorInput(0.0, state(dx=-8.0, h=6.0), 0.0, rel_sigma_m=math.nan))
    assert out.mode == Mode.ALIGN and out.step is None and out.drone == type(out.drone)(0.0, 0.0, 0.0, 0.0)
    assert sup.aborts == 0 and "rel_sigma_m = nan is not a standard deviation" in sup.events[0].reason


def test_stale_estimate_at_the_deck_never_cuts():
    """The cut needs fresh evidence: an old time stamp at touchdown height is replayed."""
    sup = quad_sup()
    sup.step(SupervisorInput(0.0, state(), 0.0))
    out = sup.step(SupervisorInput(0.1, state(h=0.02, dx=0.0, dy=0.0), -1.0))
    assert out.replayed == 1 and not out.drone.motors_off and sup.mode == Mode.DESCEND


FIELDS = ["x_h", "h", "vz", "psi", "heave", "heave_rate", "rel_sigma_m", "state_t", "other_age_s"]


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(field=st.sampled_from(FIELDS), i=st.integers(0, 9), value=BAD, start=st.integers(0, 3),
       run=st.integers(1, 8))
def test_quad_supervisor_any_bad_field_never_cuts_and_sends_finite_commands(field, i, value, start, run):
    sup = quad_sup()
    veh = sup.vehicle
    t = 0.0
    for k in range(start + run + 3):
        t = 0.1 * k
        st_ = state(h=1.5)
        kw = dict(heave=np.zeros(31), heave_rate=np.zeros(31))
        state_t = t
        if start <= k < start + run:
            if field == "x_h":
                st_.x_h[i] = value
            elif field in ("h", "vz", "psi"):
                setattr(st_, field, value)
            elif field in ("heave", "heave_rate"):
                kw[field][i] = value
            elif field == "state_t":
                state_t = value
            elif field in ("other_age_s", "rel_sigma_m") and value > 0:
                continue  # never received / no quality known: legitimate (judged too poor), not a refusal
            else:
                kw[field] = value if field != "other_age_s" else math.nan
        out = sup.step(SupervisorInput(t, st_, state_t, **kw))
        assert _finite(out.drone) and math.isfinite(out.boat.v) and math.isfinite(out.boat.chi)
        if start <= k < start + run:
            assert out.step is None and not out.drone.motors_off
    assert sup.mode != Mode.TOUCHDOWN and not any(c.motors_off for _, c in veh.drone)


# ------------------------------------------------------------------ fixed-wing
def fw_sup():
    return FixedWingSupervisor(FixedWingPDController(FixedWingSetup()), FwSupervisorConfig(replay_max=2))


X_FW = np.array([-0.1, 0.0, 20.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0])


def test_fixedwing_nan_height_over_the_roof_is_replayed_then_go_around():
    sup = fw_sup()
    out = sup.step(FwSupervisorInput(0.0, X_FW, 0.5, -0.03, 0.0))
    assert out.mode == Mode.DESCEND
    outs = [sup.step(FwSupervisorInput(0.4 * k, X_FW, math.nan, -0.03, 0.4 * k)) for k in range(1, 30)]
    assert [o.replayed for o in outs[:2]] == [1, 2] and outs[2].mode == Mode.ABORT
    assert sup.mode != Mode.TOUCHDOWN and all(np.all(np.isfinite(o.command)) for o in outs)
    assert outs[2].command[1] == pytest.approx(sup.cfg.climb_gamma)  # climbing wings level
    assert outs[-1].command[1] == 0.0  # the dead-reckoned height reached the safe altitude
    assert "input refused: h = nan" in sup.abort_reasons[0] and sup.refused_steps == 29


FW_FIELDS = ["x_h", "h", "gamma", "rel_sigma_m", "state_t", "car_x", "car_y"]


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(field=st.sampled_from(FW_FIELDS), i=st.integers(0, 8), value=BAD, start=st.integers(0, 3),
       run=st.integers(1, 6))
def test_fixedwing_supervisor_any_bad_field_never_cuts(field, i, value, start, run):
    sup = fw_sup()
    for k in range(start + run + 3):
        t = 0.4 * k
        kw = dict(x_h=X_FW.copy(), h=1.0, gamma=-0.03, state_t=t)
        bad = start <= k < start + run and not (field == "rel_sigma_m" and value > 0)  # +inf: no quality known
        if bad:
            if field == "x_h":
                kw["x_h"][i] = value
            else:
                kw[field] = value
        out = sup.step(FwSupervisorInput(t, **kw))
        assert np.all(np.isfinite(out.command))
        if bad:
            assert out.step is None
    assert sup.mode != Mode.TOUCHDOWN


def test_a_step_the_controller_refuses_is_replayed_then_aborted():
    """The supervisor's own check passes a deck prediction of any length; the MPC needs N+1
    stages and refuses the step: bridged like any failed step, never a cut."""
    sup = quad_sup(replay_max=2)
    assert sup.step(SupervisorInput(0.0, state(), 0.0)).step.ok
    outs = [sup.step(SupervisorInput(0.1 * k, state(h=0.03, dx=0.0, dy=0.0), 0.1 * k, heave=np.zeros(5)))
            for k in (1, 2, 3)]
    assert [o.replayed for o in outs[:2]] == [1, 2] and outs[0].step.status.value == "invalid_input"
    assert outs[2].mode == Mode.ABORT and "heave must be 31 numbers" in sup.abort_reasons[0]
    assert not any(o.drone.motors_off for o in outs)
