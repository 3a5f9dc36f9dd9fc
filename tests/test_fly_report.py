"""`coopland report FLIGHT.jsonl`: the landing page and summary.json of a flight log (tools.fly.report,
tools.fly.page_records). A flight log written here with the flight log's own writer — a made-up
approach, named as such: what it checks is the reading, not the flying (a real one against the
scripted MAVLink peer is in test_fly_link.py, on SITL in test_fly_sitl.py)."""
from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from tools.cli import main
from tools.fly.flightlog import FlightLog

LAT0, LON0, ALT0 = -35.363262, 149.165237, 584.0
R = 6378137.0
T_ENGAGED = 500.0   # runtime s of the engaged event (the autopilot's clock: any origin)
SHIP = 2.0          # m/s north


def _llh(east, north, up):
    return [LAT0 + math.degrees(north / R), LON0 + math.degrees(east / (R * math.cos(math.radians(LAT0)))), ALT0 + up]


ABORT = "vehicle telemetry 0.62 s old (max 0.5 s)"


def write_flight(path, n=150, landed=True, abort_at=None):
    """A made-up flight log: the drone closes from (8, -10, 10) m to the deck of a ship sailing
    north in n controller samples at 10 Hz, the motor cut-off at 0.2 m, on the deck after it."""
    log = FlightLog(path)
    log.write("meta", format="coopland-flightlog", version=1, controller="mpc", autopilot="arducopter",
              vehicle_sysid=1, platform="mavlink:17", clock="wall", frame_origin=[LAT0, LON0, ALT0],
              landed_height_m=0.0, model={"kd_x": 0.31})
    log.write("event", t=T_ENGAGED, what="engaged", reason="arducopter in GUIDED")
    cut = None
    for i in range(1, n + 1):
        t = T_ENGAGED + 0.1 * i
        s, sh = min(i / (0.4 * n), 1.0), min(i / (0.8 * n), 1.0)  # over the deck first, then down
        dx, dy, h = 8 * (1 - s) + 0.04, -10 * (1 - s) + 0.03, max(10 * (1 - sh) ** 1.5 - 0.01, 0.0)
        mode = "align" if h > 4 else "descend"
        if i == abort_at:
            log.write("event", t=t, what="supervisor mode: abort", reason=ABORT)
            log.write("event", t=t + 0.05, what="supervisor mode: align", reason="retry 1 after the hold")
        if cut is None and h <= 0.2:
            cut = t
            log.write("event", t=t, what="supervisor mode: touchdown", reason="touchdown: motors cut")
        if cut is not None:
            mode = "touchdown"
        ship_n = SHIP * (t - T_ENGAGED)
        vz = -0.3 if 0 < h else 0.0
        log.write("step", t=t, wall_ms=5.0 + (i % 7), overrun=i == 40, mode=mode, landed_state=2,
                  h=h, vz=vz, x_h=[0.0] * 10,
                  inputs={"vehicle_pos": [*_llh(dx, ship_n + dy, h), SHIP, 0.0, -vz],
                          "vehicle_att": [0.0, 0.0, 0.0],
                          "platform_pos": [*_llh(0.0, ship_n, 0.0), SHIP, 0.0, 0.0], "platform_age": 0.0,
                          "vehicle_age": 0.02, "gps": "fix"},
                  est={"rel": [dx + 0.01, dy, h], "rel_vel": [0.0, 0.0, vz], "sigma": 0.05,
                       "drone_vel": [0.0, SHIP, vz]},
                  plan={"N": 50, "solve_ms": 3.0}, cmd=[0.01, -0.02, 0.0, vz, mode == "touchdown"])
    if landed:
        log.write("event", t=T_ENGAGED + 0.1 * n, what="disarmed on the deck")
        log.write("end", result="landed", reason="touched down, disarmed", landed=True, steps=n, overruns=1,
                  missed_ticks=0, attempts=1 + (abort_at is not None), aborts=int(abort_at is not None),
                  abort_reasons=[] if abort_at is None else [ABORT], time_to_land_s=cut - T_ENGAGED,
                  counts={"telemetry_refused": {"vehicle/ATTITUDE/non-finite angle or rate": 3},
                          "ekf_rejected": {"platform": 2}, "runtime": {}})
    log.close()
    return cut


def _row(html, label):
    m = re.search(r"<tr><th class='l'>" + re.escape(label) + r"[^<]*</th><td>(.*?)</td></tr>", html)
    assert m, f"no summary row {label!r}"
    return m.group(1)


def test_flight_page_times_title_and_summary_are_the_flights(tmp_path, capsys):
    log = tmp_path / "flight.jsonl"
    cut = write_flight(log)
    out = tmp_path / "rep"
    assert main(["report", str(log), "-o", str(out)]) == 0
    assert "flight: landed" in capsys.readouterr().out
    html = (out / "index.html").read_text()
    s = json.loads((out / "summary.json").read_text())
    # titled as a flight of coopland fly, naming the autopilot and the log; not the simulator's page
    title = re.search(r"<h1>(.*?)</h1>", html).group(1)
    assert "coopland fly" in title and "arducopter" in title and "flight.jsonl" in title
    assert "Landing simulation" not in html and "coopland sim" not in html and "warm-up" not in html.split("<script")[0]
    # times since the engaged event: the first sample at +0.1 s (the simulator's -2 s warm-up not applied)
    data = json.loads(re.search(r"<script type='application/json'[^>]*>(.*?)</script>", html, re.S).group(1))
    assert data["t"][0] == pytest.approx(0.1, abs=1e-6)
    assert s["t_engaged"] == T_ENGAGED and s["time_to_cut_s"] == pytest.approx(cut - T_ENGAGED)
    # the touchdown from the EKF estimate (est.rel at the first sample on the deck after the cut-off)
    assert s["touchdown_err_max_m"] == pytest.approx(math.hypot(0.05, 0.03), abs=1e-6)
    assert s["touchdown_vz_min_mps"] == pytest.approx(-0.3)
    assert s["touchdown_err_ok"] == 1 and s["touchdown_vz_ok"] == 1 and s["landed"] == 1 and s["runs"] == 1
    assert _row(html, "touchdown horizontal error (EKF estimate, not truth)") == "0.05831 m"
    assert _row(html, "touchdown vertical speed relative to the deck (EKF estimate, not truth)") == "-0.3 m/s"
    assert _row(html, "outcome") == "landed: touched down, disarmed"
    assert _row(html, "overruns / controller steps; missed ticks") == "1 / 150; 0"
    assert _row(html, "telemetry messages refused / EKF measurements rejected") == "3 / 2"
    assert _row(html, "touchdown error / vertical speed (simulator truth") == "&ndash; / &ndash;"
    assert s["touchdown_truth"] is None and s["min_safety_margin_m"] > 0 and s["max_violation_m"] < 0
    assert s["steps"] == 150 and s["overruns"] == 1 and s["traces"].startswith("estimate")


def test_flight_without_end_record_is_reported_as_cut_short(tmp_path):
    from tools.fly.report import flight_report
    log = tmp_path / "cut.jsonl"
    write_flight(log, n=60, landed=False)
    with open(log, "a") as f:
        f.write('{"kind":"step","t":50')  # the line a crash cut
    s = flight_report(log, tmp_path / "rep")
    html = (tmp_path / "rep" / "index.html").read_text()
    assert s["result"] is None and s["landed"] == 0 and s["touchdown_err_max_m"] is None
    assert len(s["log_problems"]) == 1 and "cut.jsonl:" in s["log_problems"][0]
    assert "no end record" in html and _row(html, "flight log lines / records skipped") == "1"


def test_flight_trace_positions_are_enu_about_the_origin(tmp_path):
    from tools.fly.flightlog import read_flight_log
    from tools.fly.page_records import flight_trace
    log = tmp_path / "f.jsonl"
    write_flight(log, n=40, landed=False)
    meta, steps, events, end, _ = read_flight_log(log)
    tr = flight_trace(meta, steps, events, end, "f")
    assert not tr.truth and tr.t[0] == pytest.approx(0.1)
    # north at the ship's speed (the test's spherical earth: within 0.5 % of WGS-84)
    assert tr.platform_enu[:, 1] == pytest.approx(SHIP * tr.t, rel=5e-3)
    assert tr.rel[0] == pytest.approx(np.array(steps[0]["est"]["rel"]) - [0.01, 0, 0], rel=5e-3)
    assert tr.command.shape == (40, 4) and tr.touchdown.err_m == pytest.approx(math.hypot(0.05, 0.03))
    assert not tr.touchdown.landed  # no end record: not known to have landed


def test_flight_abort_and_retry_are_the_supervisors_events_on_the_page(tmp_path):
    from tools.fly.flightlog import read_flight_log
    from tools.fly.page_records import flight_trace
    from tools.fly.report import flight_report
    log = tmp_path / "abort.jsonl"
    write_flight(log, abort_at=30)
    s = flight_report(log, tmp_path / "rep")
    html = (tmp_path / "rep" / "index.html").read_text()
    assert s["attempts"] == 2 and s["retries"] == 1 and s["first_attempt_rate"] == 0.0
    assert _row(html, "attempts; aborts / retries") == "2; 1 / 1"
    assert "<table class='aborts'>" in html and "vehicle telemetry # s old" in html
    tr = flight_trace(*read_flight_log(log)[:4], "abort")
    ev = [(e.kind, e.mode) for e in tr.events]
    assert ("mode", "abort") in ev and ("mode", "align") in ev and ("disarmed on the deck", "touchdown") in ev
    assert [e.t for e in tr.events if e.mode == "abort"] == [pytest.approx(3.0)]


def test_records_without_time_are_skipped_and_a_bad_field_is_a_clear_error(tmp_path, capsys):
    from tools.fly.report import flight_report
    log = tmp_path / "odd.jsonl"
    write_flight(log, n=40)
    with open(log, "a") as f:
        f.write('{"kind":"step","mode":"align"}\n{"kind":"event","what":"contact","t":"soon"}\n')
    s = flight_report(log, tmp_path / "rep")
    assert any("controller sample 41 skipped: no time" in p for p in s["log_problems"])
    assert any("event 4 skipped: no time (t = 'soon')" in p for p in s["log_problems"]), s["log_problems"]
    bad = tmp_path / "bad.jsonl"
    bad.write_text(log.read_text().replace('"sigma":0.05', '"sigma":"high"', 1))
    assert main(["report", str(bad), "-o", str(tmp_path / "rep2")]) == 2
    err = capsys.readouterr().err
    assert "bad.jsonl: a record has a malformed field" in err and "Traceback" not in err
