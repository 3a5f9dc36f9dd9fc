"""Units of tools.fly: the runtime clocks, time-stamp alignment, telemetry validation, frames,
the yaw-target integrator, platform specs and the flight log reader."""
from __future__ import annotations

import math
import random

import numpy as np
import pytest

import tools.fly.clock as clock_mod
from tools.fly.clock import AutopilotClock, TimeAlign
from tools.fly.frames import LocalFrame, euler_frd_to_flu, frd_to_flu, ned_to_enu, yaw_ned_to_enu
from tools.fly.link import mavlink
from tools.fly.mapping import YawIntegrator
from tools.fly.platform import parse_platform
from tools.fly.telemetry import Telemetry


def _mav(sysid=1):
    m = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    return m


def _msg(cls, sysid, *args):
    msg = cls(*args)
    # as the parser leaves it: the header carries the source system
    msg._header = mavlink.MAVLink_header(msg.get_msgId(), srcSystem=sysid, srcComponent=1)
    return msg


@pytest.fixture
def fake_mono(monkeypatch):
    box = [0.0]
    monkeypatch.setattr(clock_mod.time, "monotonic", lambda: box[0])
    return box


def test_autopilot_clock_follows_the_autopilot_rate_through_a_stall_and_a_burst(fake_mono):
    """At 3x, a 1.5 s wall stall (messages queue up and arrive at once) moves the clock by less
    than 10 ms of autopilot time and the rate estimate by less than 0.1 %."""
    c = AutopilotClock()
    rng = random.Random(1)
    pending, errs, rates = [], [], []
    m = 0.0
    for _ in range(3000):
        m += 1 / 150
        pending.append(3 * m + 100)
        if 10.0 < m < 11.5:
            continue  # descheduled: nothing is read
        fake_mono[0] = m + rng.uniform(0, 0.003)
        for ts in pending:
            c.observe(ts, fake_mono[0])
        pending = []
        if m > 3:
            errs.append(c.now() - (3 * fake_mono[0] + 100))
            rates.append(c.rate)
    assert max(map(abs, errs)) < 0.01
    assert min(rates) > 2.997 and max(rates) < 3.003
    assert c.wall(0.3) == pytest.approx(0.1, rel=1e-3)


def test_autopilot_clock_keeps_running_through_an_outage_and_never_goes_back(fake_mono):
    c = AutopilotClock()
    for i in range(400):
        fake_mono[0] = i * 0.01
        c.observe(2.0 * fake_mono[0], fake_mono[0])
    t_last = c.now()
    fake_mono[0] += 2.0  # no message for 2 s wall: still 2x
    assert c.now() == pytest.approx(t_last + 4.0, abs=0.02)
    c.observe(2.0 * (fake_mono[0] - 0.5), fake_mono[0])  # a late message: the clock does not go back
    assert c.now() >= t_last + 4.0 - 1e-9


def test_autopilot_clock_restarts_with_the_autopilot(fake_mono):
    c = AutopilotClock()
    for i in range(300):
        fake_mono[0] = i * 0.01
        c.observe(100 + fake_mono[0], fake_mono[0])
    c.observe(0.5, fake_mono[0] + 0.01)
    assert c.resets == 1
    fake_mono[0] += 0.01
    assert c.now() == pytest.approx(0.5, abs=0.01)


def test_time_align_takes_the_least_delayed_message_and_follows_a_restart():
    a = TimeAlign(window_s=5.0)
    rng = np.random.default_rng(2)
    for k in range(200):  # source 1000 s ahead of the runtime clock, delays 5-80 ms
        t_rx = 10.0 + 0.05 * k
        a.observe(t_rx + 1000.0 - 0.005 - rng.uniform(0, 0.075), t_rx)
    assert a.offset == pytest.approx(-1000.0 + 0.005, abs=0.003)
    assert a.observe(2.0, 20.0) == pytest.approx(20.0)  # a restart: the offset starts again
    assert a.resets == 1


def test_telemetry_refuses_untrusted_fields_and_counts_them():
    tel = Telemetry(vehicle=1, platform=17)
    A, G, I = mavlink.MAVLink_attitude_message, mavlink.MAVLink_global_position_int_message, \
        mavlink.MAVLink_highres_imu_message
    cases = [
        (_msg(A, 1, 1000, float("nan"), 0.0, 0.0, 0.0, 0.0, 0.0), "non-finite angle or rate"),
        (_msg(A, 1, 1000, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0), "angle out of range"),
        (_msg(A, 1, 1000, 0.0, 0.0, 0.0, 0.0, 0.0, 99.0), "rate beyond"),
        (_msg(G, 1, 1000, 0, 0, 584000, 0, 0, 0, 0, 0), "no position yet"),
        (_msg(G, 1, 1000, 950000000, 10, 584000, 0, 0, 0, 0, 0), "lat/lon out of range"),
        (_msg(G, 17, 1000, -353632620, 1491652370, 99999999, 0, 0, 0, 0, 0), "altitude"),
        (_msg(G, 17, 1000, -353632620, 1491652370, 584000, 0, 20000, 0, 0, 0), "velocity beyond"),
        (_msg(I, 1, 10**6, float("inf"), 0, -9.8, 0, 0, 0, 0, 0, 0, 1000, 0, 0, 20, 0x3F), "non-finite"),
        (_msg(I, 1, 10**6, 0, 0, -9.8, 0, 0, 0, 0, 0, 0, 1000, 0, 0, 20, 0x07), "not updated"),
        (_msg(I, 1, 10**6, 0, 0, 0.0, 0, 0, 0, 0, 0, 0, 1000, 0, 0, 20, 0x3F), "free fall"),
    ]
    for m, why in cases:
        tel.handle(m, 5.0)
        assert why in tel.last_refusal, (m, tel.last_refusal)
    assert sum(tel.refused.values()) == len(cases)
    assert tel.take("vehicle") == [] and tel.take("platform") == []
    # a good one goes through, in SI units and MAVLink's frames
    tel.handle(_msg(G, 17, 2000, -353632620, 1491652370, 584000, 0, 250, -30, 0, 9000), 5.0)
    (kind, s), = tel.take("platform")
    assert kind == "position" and s.vn == 2.5 and s.ve == -0.3 and s.hdg == pytest.approx(math.pi / 2)
    # other systems are ignored, not refused
    tel.handle(_msg(A, 42, 1000, float("nan"), 0.0, 0.0, 0.0, 0.0, 0.0), 5.0)
    assert sum(tel.refused.values()) == len(cases)


def test_timed_samples_wait_for_the_runtime_clock_but_heartbeats_do_not():
    tel = Telemetry(vehicle=1)
    tel.handle(_msg(mavlink.MAVLink_attitude_message, 1, 1000, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), math.nan)
    tel.handle(_msg(mavlink.MAVLink_heartbeat_message, 1, 2, 3, 129, 4, 4, 3), math.nan)
    assert tel.take("vehicle") == [] and tel.st("vehicle").custom_mode == 4 and tel.st("vehicle").armed


def test_frames():
    assert ned_to_enu([1.0, 2.0, 3.0]).tolist() == [2.0, 1.0, -3.0]
    assert frd_to_flu([1.0, 2.0, -9.8]).tolist() == [1.0, -2.0, 9.8]
    assert yaw_ned_to_enu(0.0) == pytest.approx(math.pi / 2)       # north
    assert yaw_ned_to_enu(math.pi / 2) == pytest.approx(0.0)       # east
    assert euler_frd_to_flu(0.1, 0.2, 0.0)[:2] == (0.1, -0.2)
    f = LocalFrame(-35.0, 149.0, 500.0)
    e = f.enu(-35.0 + math.degrees(10.0 / 6378137.0), 149.0, 502.0)
    assert e == pytest.approx([0.0, 10.0, 2.0], abs=0.05)
    with pytest.raises(ValueError):
        LocalFrame(95.0, 0.0, 0.0)


def test_yaw_target_integrates_the_rate_and_cannot_wind_up():
    y = YawIntegrator(lead_max=0.5)
    y.reset(0.0)
    for _ in range(10):
        y.step(0.2, 0.1, 0.0)  # the vehicle does not turn
    assert y.target == pytest.approx(0.2)
    for _ in range(100):
        y.step(1.0, 0.1, 0.0)
    assert y.target == pytest.approx(0.5)
    y.reset(3.1)
    assert y.step(0.5, 0.1, 3.1) == pytest.approx(3.15 - 2 * math.pi)  # wrapped


def test_platform_specs():
    assert parse_platform("mavlink:17").sysid == 17 and not parse_platform("mavlink:17").commandable
    assert parse_platform("mavlink:3,commandable").commandable
    for bad, why in (("17", "expected"), ("mavlink:0", "1-255"), ("mavlink:17,fast", "unknown option"),
                     ("udp:17", "unknown source")):
        with pytest.raises(ValueError, match=why):
            parse_platform(bad)


def test_flight_log_reader_names_bad_lines(tmp_path):
    from tools.fly.flightlog import FlightLog, is_flight_log, read_flight_log
    p = tmp_path / "f.jsonl"
    log = FlightLog(p)
    log.write("meta", format="coopland-flightlog", version=1)
    log.write("step", t=1.0, x=np.array([1.0, np.nan]))
    log.close()
    with open(p, "a") as f:
        f.write('{"kind": "step", "t": 2\n')  # cut by a crash
    meta, steps, events, end, problems = read_flight_log(p)
    assert is_flight_log(p) and steps[0]["x"] == [1.0, None] and end is None
    assert len(problems) == 1 and ":3:" in problems[0]
    q = tmp_path / "x.jsonl"
    q.write_text('{"kind": "step"}\n')
    assert not is_flight_log(q)
    with pytest.raises(ValueError, match="not a coopland flight log"):
        read_flight_log(q)


def test_a_non_finite_drone_command_is_refused_before_it_touches_anything():
    """A NaN in a command (control.inputs' rule, applied at the last seam before the wire):
    nothing sent, the heading target and the last command untouched, the next good command
    flies as if the bad one had never arrived."""
    from control.quadboat.vehicle import DroneCommand
    from tools.fly.autopilot import ARDUCOPTER_PROFILE
    from tools.fly.mapping import ArduCopterMapping
    from tools.fly.telemetry import Attitude
    from tools.fly.vehicle import MavlinkVehicle

    class Wire:
        sent: list = []

        def send(self, name, *args):
            self.sent.append((name, args))
            return True

    tel = Telemetry(vehicle=1)
    st = tel.st("vehicle")
    st.custom_mode, st.base_mode = 4, 128 | 1  # GUIDED, armed
    tel.latest[("vehicle", "attitude")] = Attitude(0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0)
    wire = Wire()
    v = MavlinkVehicle(wire, tel, 1, ARDUCOPTER_PROFILE, ArduCopterMapping())
    v.engage()
    good = DroneCommand(0.05, 0.02, 0.1, -0.5)
    v.send_drone(0.0, good)
    yaw0, n0 = v.yaw.target, len(wire.sent)
    for bad in (DroneCommand(math.nan, 0.0, 0.0, 0.0), DroneCommand(0.0, 0.0, math.inf, 0.0),
                DroneCommand(0.0, 0.0, 0.0, -math.nan)):
        v.send_drone(0.1, bad)
    assert len(wire.sent) == n0 and v.yaw.target == yaw0 and v.last_cmd is good
    assert v.counts["drone_command_not_finite"] == 3
    v.send_drone(0.2, good)
    assert len(wire.sent) == n0 + 1 and all(math.isfinite(x) for x in wire.sent[-1][1][4])
