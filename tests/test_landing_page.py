"""The landing page (index.html of coopland demo / sim): its structure, the records it is drawn
from (tools.landing_report.trace), the worst-run commands that repeat a Monte Carlo run, and
the replay's script in a real browser (Debian's chromium, where installed)."""
from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from page_helpers import check_page
from tools.landing_report.trace import LandingSection, LandingTrace, RunOutcome, Scene, TraceEvent, Touchdown
from tools.sim import Start, get_scenario, run_landing
from tools.sim.engine import WARMUP_S
from tools.sim.montecarlo import summarize

NEAR = Start(dx=-7.0, dy=2.0, h=6.0, speed=2.0)


def _parser():
    from tools.cli import sim as cmd_sim
    p = argparse.ArgumentParser()
    cmd_sim.register(p.add_subparsers())
    return p


@pytest.fixture(scope="module")
def near_run():
    return run_landing(get_scenario("quad-boat-commloss-long").with_(comm_outage=(1.0, 1.0, 2.0)), "mpc", seed=1,
                       start=Start(-5.0, 1.0, 5.0, 2.0))


def test_world_track_is_recorded_from_the_simulation_start(near_run):
    r = near_run
    tr = r.trace
    # world positions at the controller rate from t = 0, the warm-up included
    assert tr["track_t"][0] == 0.0 and tr["drone_enu"].shape == (tr["track_t"].size, 3)
    assert tr["drone_enu"][0, 0] - tr["platform_enu"][0, 0] == pytest.approx(-5.0)
    assert tr["drone_enu"][0, 2] - tr["platform_enu"][0, 2] == pytest.approx(5.0)
    # from the landing start on, the world track is the truth the relative trace holds
    i = np.searchsorted(tr["track_t"], tr["t"])
    assert np.allclose(tr["track_t"][i], tr["t"])
    assert np.allclose(tr["drone_enu"][i, 0] - tr["platform_enu"][i, 0], tr["dx"])
    assert np.allclose(tr["drone_enu"][i, 2] - tr["platform_enu"][i, 2], tr["h_rel"])
    assert "abort" in set(tr["event_mode"]) and r.landed and tr["td_drone_enu"].shape == (3,)
    err = np.hypot(*(tr["td_drone_enu"] - tr["td_platform_enu"])[:2])
    assert err == pytest.approx(r.touchdown_err)


def test_landing_trace_of_a_run_starts_at_the_console_start(near_run):
    from tools.sim.page_records import trace_of
    t = trace_of(near_run, "x")
    assert t.t[0] == pytest.approx(-WARMUP_S) and t.mode[0] == "warmup"
    assert t.rel[0, 0] == pytest.approx(-5.0) and t.rel[0, 2] == pytest.approx(5.0)
    i0 = int(np.searchsorted(t.t, 0.0))
    assert t.t[i0] == pytest.approx(0.0) and t.mode[i0] != "warmup"
    assert t.rel[i0, 0] == pytest.approx(near_run.trace["dx"][0])  # the first controller sample
    ab = [e for e in t.events if e.kind == "mode" and e.mode == "abort"]
    assert ab and 0 < ab[0].t < t.touchdown.t == pytest.approx(near_run.touchdown_t)
    assert np.isfinite(t.solver_ms).sum() == np.isfinite(near_run.trace["solver_ms"]).sum()


def test_single_landing_page_structure(tmp_path, near_run):
    from tools.sim.report import write_report
    s = {"mpc": summarize([near_run], 1.0)}
    s["mpc"].update(seed=1, gnss="model")
    text = write_report(tmp_path, "quad-boat-commloss-long", {"mpc": [near_run]}, s).read_text()
    scan = check_page(text, min_images=5)
    assert "class='events'" in text and "other vehicle" in text  # the abort and its reason
    assert "class='aborts'" in text and "warm-up" in text
    assert "m/s" in text and " ms" in text                      # units in the summary table
    data = json.loads(scan.replay_data[0])
    assert data["t"][0] == -WARMUP_S and data["mode"][0] == "warmup" and "abort" in data["mode"]


def _flight_like_trace(n=120) -> LandingTrace:
    """A trace as a flight log fills it: no truth, no estimate columns, no horizon, no commands."""
    t = np.linspace(-1.0, 11.0, n)
    plat = np.column_stack([2.0 * (t + 1), np.zeros(n), 0.1 * np.sin(t)])
    rel = np.column_stack([-10 * np.clip(1 - t / 10, 0, 1), 3 * np.clip(1 - t / 10, 0, 1),
                           6 * np.clip(1 - t / 10, 0, 1)])
    mode = np.where(t < 0, "warmup", np.where(t < 5, "align", "descend"))
    td = Touchdown(11.0, plat[-1] + rel[-1], plat[-1], -0.2, 0.0)
    return LandingTrace(t=t, drone_enu=plat + rel, platform_enu=plat, rel=rel, mode=mode, solver_ms=np.full(n, 2.0),
                        events=[TraceEvent(5.0, "mode", "descend", "inside the descent area")], touchdown=td,
                        label="flight 1", truth=False)


def _quad_scene():
    from tools.sim.report import quad_scene
    return quad_scene("flight")


def test_page_from_records_alone_as_a_flight_log_fills_them(tmp_path):
    """The seam coopland fly will use: a page from hand-filled records, optional arrays absent."""
    from tools.landing_report.page import write_landing_page
    tr = _flight_like_trace()
    out = RunOutcome(None, None, (-10.0, 3.0, 6.0), True, 1, 0, 11.0, -0.2, 0.0, 0.5, -0.5)
    summary = {"runs": 1, "landed": 1, "touchdown_vz_min_mps": -0.2}   # what a flight knows; the rest: a dash
    text = write_landing_page(tmp_path / "index.html", _quad_scene(), [LandingSection("flight", summary, [out], [tr])]
                              ).read_text()
    check_page(text, min_images=4)
    assert "&ndash;" in text and "flight 1" in text


def test_landing_trace_names_the_field_of_a_bad_shape():
    tr = _flight_like_trace()
    with pytest.raises(ValueError, match="rel has shape"):
        dataclasses.replace(tr, rel=tr.rel[:-1]).checked()
    with pytest.raises(ValueError, match="command has shape"):
        dataclasses.replace(tr, command=np.zeros((tr.t.size, 2)), command_names=("a",)).checked()
    with pytest.raises(ValueError, match="non-decreasing"):
        dataclasses.replace(tr, t=tr.t[::-1]).checked()
    c = tr.checked()
    assert np.isnan(c.horizon).all() and np.allclose(c.platform_course, 0.0)  # course from the platform's track


def test_worst_runs_lists_failures_first_and_reason_categories():
    from tools.landing_report.tables import reason_category, worst_runs
    scene = _quad_scene()

    def o(k, landed=True, err=0.05, vz=-0.2, t=10.0, viol=-1.0, aborts=0):
        return RunOutcome(k, k, (0, 0, 0), landed, 1 + aborts, aborts, t if landed else None, vz if landed else None,
                          err if landed else None, 0.3, viol, abort_reasons=("x",) * aborts)
    outs = [o(0), o(1, err=0.2), o(2, landed=False, aborts=3), o(3, vz=-0.6), o(4, viol=0.2), o(5, t=30.0)]
    ranked = worst_runs(outs, scene)
    assert [r.k for r, _ in ranked[:2]] == [2, 4] and ranked[2][0].k == 3
    assert "not landed" in ranked[0][1] and any("longest" in w for r, ws in ranked if r.k == 5 for w in ws)
    assert reason_category("inside the danger zone by 0.23 m (dx -2.92, dy -0.02, h 3.87)") == "inside the danger zone"
    assert reason_category("inside the danger zone: 0.29 m deep (dx -2.34)") == "inside the danger zone"
    assert reason_category("giving up after 2 retries") == "giving up after # retries"


def test_monte_carlo_page_and_its_worst_run_command_repeat_the_run(tmp_path):
    p = _parser()
    mc = tmp_path / "mc"
    a = p.parse_args(["sim", "--scenario", "quad-boat-commloss", "--controller", "mpc", "--runs", "3", "--seed", "3",
                      "-o", str(mc)])
    assert a.func(a) == 0
    text = (mc / "index.html").read_text()
    check_page(text, min_images=6)
    assert "<h2>Distributions</h2>" in text and "class='worst'" in text
    cmds = [c.replace("&#x27;", "'").replace("&quot;", '"') for c in
            __import__("re").findall(r"<code class='cmd'>([^<]+)</code>", text)]
    assert cmds and all(c.startswith("coopland sim --scenario quad-boat-commloss --controller mpc --seed 3 --run ")
                        for c in cmds)
    argv = shlex.split(cmds[0])[1:]
    k = int(argv[argv.index("--run") + 1])
    argv[argv.index("-o") + 1] = str(tmp_path / "one")
    b = p.parse_args(argv)
    b.func(b)
    want = json.loads((mc / "runs.json").read_text())["mpc"][k]
    got = json.loads((tmp_path / "one" / "runs.json").read_text())["mpc"]
    assert len(got) == 1 and got[0] == want        # every field of the run, to the last digit
    one = (tmp_path / "one" / "index.html").read_text()
    check_page(one, min_images=5)
    assert "class='events'" in one and f"mpc run {k}" in one
    s = json.loads((tmp_path / "one" / "summary.json").read_text())["mpc"]
    assert s["run"] == k and s["run_seed"] == 3 * 100003 + k


def test_run_option_is_checked(tmp_path):
    p = _parser()
    a = p.parse_args(["sim", "--run", "-1", "-o", str(tmp_path / "x")])
    with pytest.raises(ValueError, match="--run must be >= 0"):
        a.func(a)


def test_fixedwing_pages_single_and_monte_carlo(tmp_path):
    p = _parser()
    a = p.parse_args(["sim", "--scenario", "fixedwing-car", "--controller", "mpc", "--runs", "2", "--seed", "1",
                      "--plant", "model", "-o", str(tmp_path / "mc")])
    assert a.func(a) == 0
    text = (tmp_path / "mc" / "index.html").read_text()
    check_page(text, min_images=6)
    assert "UAV" in text and "crashes" in text and "--plant model" in text
    runs = json.loads((tmp_path / "mc" / "runs.json").read_text())["mpc"]
    b = p.parse_args(["sim", "--scenario", "fixedwing-car", "--controller", "mpc", "--seed", "1", "--run", "1",
                      "--plant", "model", "-o", str(tmp_path / "one")])
    b.func(b)
    assert json.loads((tmp_path / "one" / "runs.json").read_text())["mpc"] == [runs[1]]
    one = (tmp_path / "one" / "index.html").read_text()
    check_page(one, min_images=5)
    data = json.loads(__import__("re").search(r"class='replay-data'>([^<]+)</script>", one).group(1))
    assert data["t"][0] == -0.5 and data["mode"][0] == "warmup"


def test_runs_without_traces_are_in_the_tables_only(tmp_path, near_run):
    """A campaign keeps the traces of its first runs only (the solver times of all): those runs
    still count in the tables and distributions."""
    from tools.sim.report import write_report
    bare = dataclasses.replace(near_run, trace={"solver_ms": near_run.trace["solver_ms"]})
    s = {"mpc": summarize([near_run, bare], 1.0)}
    s["mpc"].update(seed=1, gnss="model")
    text = write_report(tmp_path, "quad-boat", {"mpc": [near_run, bare]}, s).read_text()
    check_page(text, min_images=5)
    assert "(1 of 2 runs drawn)" in text


def test_relative_only_trace_draws_a_page_without_world_maps(tmp_path, near_run):
    """A RunResult whose trace holds the relative keys only (t, dx, dy, h_rel, mode, horizon,
    solver_ms, rel_sigma: what a flight-log reader fills today) still draws the page: the world
    map is left out, the estimate and GNSS quality are blank, nothing raises."""
    from tools.sim.page_records import trace_of
    from tools.sim.report import write_report
    keep = ("t", "dx", "dy", "h_rel", "mode", "horizon", "solver_ms", "rel_sigma")
    rel_only = dataclasses.replace(near_run, trace={k: near_run.trace[k] for k in keep})
    t = trace_of(rel_only, "flight")
    assert np.isnan(t.drone_enu).all() and np.isnan(t.est_rel).all() and set(t.gnss) == {""}
    assert np.allclose(t.rel[:, 0], near_run.trace["dx"]) and t.t[0] == pytest.approx(0.0)
    text = write_report(tmp_path, "flight", {"mpc": [rel_only]}, {"mpc": {"runs": 1, "landed": 1}}).read_text()
    check_page(text, min_images=4)
    assert "World frame, top-down" not in text

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
_PROBE = """<script>document.addEventListener('DOMContentLoaded',function(){setTimeout(function(){
var r=document.querySelector('.replay'),s=r.querySelector('input.scrub'),out=[];
for(var v of [0, Math.floor(s.max/2), +s.max]){s.value=v;s.dispatchEvent(new Event('input'));
out.push(r.querySelector('.r-time').textContent+'|'+r.querySelector('.trail-drone').getAttribute('points').split(' ').length);}
var z=r.querySelector('input.zoom');z.checked=true;z.dispatchEvent(new Event('change'));
var vis=function(c){return getComputedStyle(r.querySelector('.'+c)).display!=='none'?c:'';};
out.push(['axes-full','axes-zoom','deck-full','deck-zoom'].map(vis).filter(String).join(',')+'|'+
  Array.from(r.querySelectorAll('.axes-zoom text')).map(function(e){return e.textContent;}).join(' '));
var p=document.createElement('pre');p.id='probe';p.textContent=out.join('\\n');document.body.appendChild(p);},0);});</script>"""


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (apt-get install -y chromium)")
def test_replay_script_scrubs_in_a_real_browser(tmp_path, near_run):
    from tools.sim.report import write_report
    s = {"mpc": summarize([near_run], 1.0)}
    page = write_report(tmp_path, "quad-boat", {"mpc": [near_run]}, s)
    probe = tmp_path / "probe.html"
    probe.write_text(page.read_text().replace("</body>", _PROBE + "</body>"))
    with tempfile.TemporaryDirectory() as prof:
        dom = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                              "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={prof}",
                              "--virtual-time-budget=3000", "--dump-dom", probe.as_uri()],
                             capture_output=True, text=True, timeout=120).stdout
    lines = dom.split("<pre id=\"probe\">", 1)[1].split("</pre>", 1)[0].splitlines()
    assert lines[0].startswith("t = -2.0 s (warm-up)") and lines[0].endswith("|1")
    n = int(lines[2].split("|")[1])
    assert "mode: touchdown" in lines[2] and 1 < int(lines[1].split("|")[1]) < n
    shown, ticks = lines[3].split("|")
    assert shown == "axes-zoom,deck-zoom"           # the close-up shows its own axes, to its own scale
    assert {"-2", "2", "0"} <= set(ticks.split()) and "-5" not in ticks.split()


def test_controller_values_held_between_samples_keep_their_names():
    """Fixed-wing track samples (10 Hz) between controller samples (2.5 Hz) hold the mode; the
    warm-up fill is never cut to the width of the recorded modes ('hold' is 4 characters)."""
    from tools.sim.page_records import _hold
    t_ctrl, t = np.array([0.0, 0.4]), np.array([-0.5, -0.1, 0.0, 0.1, 0.4, 0.5])
    assert _hold(t_ctrl, np.array(["hold", "pause"]), t, False, "warmup").tolist() == \
        ["warmup", "warmup", "hold", "hold", "pause", "pause"]
    ms = _hold(t_ctrl, np.array([1.0, 2.0]), t, True, np.nan)
    assert np.isnan(ms[[0, 1, 3, 5]]).all() and ms[2] == 1.0 and ms[4] == 2.0


def test_fixedwing_summary_rows_keep_each_requirement_under_its_quantity():
    """The vertical-speed requirement line sits right under the touchdown vertical speed, the
    fixed-wing's constraint and flight-path angle after it (not between the two)."""
    import re
    from tools.landing_report.tables import summary_table
    from tools.sim.fixedwing.report import fw_scene
    sec = LandingSection("mpc", {"runs": 2, "landed": 2, "touchdown_vz_ok": 2, "realtime_factor": None}, [], [])
    rows = re.findall(r"<tr><th class='l'>(.*?)</th>", summary_table([sec], fw_scene("fixedwing-car")))
    i = next(j for j, r in enumerate(rows) if r.startswith("touchdown vertical speed"))
    assert rows[i + 1].startswith("&nbsp;&nbsp;meeting &ge;") and "constraint" in rows[i + 2]
    assert rows[i + 3].startswith("touchdown flight-path angle")
    assert "&times;" not in summary_table([sec], fw_scene("fixedwing-car")).split("real-time factor", 1)[1][:80]
