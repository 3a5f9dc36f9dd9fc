"""One receiver in several protocols: observation sources kept apart, Doppler checked against
the phase per source, slip tests that fire every epoch switched off, receiver types from UBX
MON-VER for GLONASS AR. Simulated u-blox logs (gnss.sim.ublox_logs) and the real ones."""

import json

import numpy as np
import pytest

from gnss.io.logdata import LogData
from gnss.io.reader import read_log
from gnss.rtk import RtkOptions, RtkSolver, post_process
from gnss.sim.ublox_logs import write_ublox_pair
from gnss.solution.model import Q_FIX
from gnss.time import parse_time_hint


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    return write_ublox_pair(tmp_path_factory.mktemp("ublox"), "static", seconds=240)


def _wrong(sols, pair):
    fx = [s for s in sols if s.status == Q_FIX]
    err = np.linalg.norm(np.array([s.pos for s in fx]) - pair.truth_at([s.time.seconds for s in fx]),
                         axis=1) if fx else np.zeros(0)
    return len(fx), int((err > 0.10).sum())


def test_mixed_base_log_is_two_sources_rawx_used(pair):
    b = read_log(pair.base)
    assert [r.name for r in b.sources] == ["UBX RXM-RAWX", "RTCM MSM station 0"]
    assert [r.used for r in b.sources] == [True, False]
    assert all(r.epochs == 240 for r in b.sources)
    assert len(b.epochs) == 240 and {e.source for e in b.epochs} == {"UBX RXM-RAWX"}
    assert len(b.source_epochs["RTCM MSM station 0"]) == 240
    # the RAWX Doppler follows the phase; the MSM7 rate was written with the wrong sign
    assert b.sources[0].doppler.verdict == "ok"
    assert b.sources[1].doppler.verdict == "opposite sign"
    assert b.doppler_usable
    reasons = [p.reason for p in b.problems]
    assert any("2 observation sources" in r and "UBX RXM-RAWX used" in r for r in reasons)
    assert any(r.startswith("RTCM MSM station 0: Doppler has the sign of the carrier-phase rate")
               for r in reasons)
    b.use_source("RTCM MSM station 0")
    assert not b.doppler_usable and b.epochs[0].source == "RTCM MSM7"
    with pytest.raises(ValueError, match="no observation source 'NMEA'"):
        b.use_source("NMEA")


def test_info_shows_epochs_per_source(pair, capsys):
    from tools.cli import main

    assert main(["info", str(pair.base), "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert [(s["name"], s["epochs"], s["used"]) for s in js["sources"]] == [
        ("UBX RXM-RAWX", 240, True), ("RTCM MSM station 0", 240, False)]
    assert js["sources"][1]["doppler"]["verdict"] == "opposite sign"
    assert js["receiver"] == "u-blox NEO-M8P-2 HPG 1.40"
    assert main(["info", str(pair.base)]) == 0
    text = capsys.readouterr().out
    assert "observation sources:" in text and "not used, Doppler opposite sign" in text
    assert "receiver: u-blox NEO-M8P-2 HPG 1.40 [UBX MON-VER]" in text


def test_mixed_base_fixes_as_a_rawx_only_base_would(pair):
    """Merged into one epoch stream (what the reader did before), the two sources' phases
    and the wrong-sign Doppler reset the base ambiguities every epoch and nothing fixes;
    kept apart, the RAWX base fixes from the first minute, without a wrong fix."""
    r, b = read_log(pair.rover), read_log(pair.base)
    opts = RtkOptions(mode="static", systems="GR")
    fixed, wrong = _wrong(post_process(r, b, opts), pair)
    assert fixed >= 220 and wrong == 0
    merged = LogData(b.path, b.format, epochs=sorted(
        (e for g in b.source_epochs.values() for e in g), key=lambda e: e.time.seconds),
        nav=b.nav, stations=b.stations)
    solver = RtkSolver(opts)
    old_fixed, old_wrong = _wrong(post_process(r, merged, opts, solver=solver), pair)
    assert old_wrong == 0                     # validation: bad data, but never a wrong fix
    assert old_fixed < fixed


def test_wrong_sign_doppler_source_gets_no_doppler_slip_test(pair):
    r, b = read_log(pair.rover), read_log(pair.base)
    b.use_source("RTCM MSM station 0")
    opts = RtkOptions(systems="GR")
    solver = RtkSolver(opts)
    sols = post_process(r, b, opts, solver=solver)
    assert solver.slip_tests_off() == {
        "base": {"doppler": "the log's Doppler disagrees with its carrier phase"}}
    assert solver._slip_b.counts["doppler"] == 0
    assert _wrong(sols, pair)[0] >= 220


def test_a_slip_test_firing_every_epoch_is_switched_off(pair):
    """Without the reader's verdict (a live stream), the Doppler test itself notices that it
    flags most satellites epoch after epoch, switches off and says so; the resets stop."""
    r, b = read_log(pair.rover), read_log(pair.base)
    b.use_source("RTCM MSM station 0")
    for s in b.sources:
        s.doppler.verdict = "ok"           # pretend the reader had not checked
    solver = RtkSolver(RtkOptions(systems="GR"))
    sols = post_process(r, b, RtkOptions(systems="GR"), solver=solver)
    why = solver.slip_tests_off()["base"]["doppler"]
    assert why.startswith("fired on most satellites in ")
    assert 0 < solver._slip_b.counts["doppler"] < 30 * 20   # at most the watch window
    assert sum(solver.resets.values()) < 400
    assert _wrong(sols, pair)[1] == 0


def test_real_ublox_msm7_doppler_has_the_wrong_sign(shared):
    """u-blox F9P base log (pygnssutils): its RTCM 1077 phase-range rates have the sign of
    the phase rate, not RTCM's; a Septentrio's MSM7 (STR17) and u-blox RAWX agree."""
    d = read_log(shared("pygnssutils/pygpsdata-rtcm3.log"))
    (src,) = d.sources
    assert src.name == "RTCM MSM station 0" and src.doppler.verdict == "opposite sign"
    assert src.doppler.opposite > 0.9 * src.doppler.checks and not d.doppler_usable
    assert any("not used for slip detection" in p.reason for p in d.problems)
    for rel, verdict in (("swift-gnss-converters/week-rollover-STR17.rtcm3", "ok"),
                         ("swift-gnss-converters/week-rollover-STR24.rtcm3", "none"),
                         ("rtklibexplorer-gnss-imu/gnss_1730.ubx", "ok"),
                         ("pygnssutils/pygpsdata_testobsnavdata.log", "ok")):
        (s,) = read_log(shared(rel)).sources
        assert s.doppler.verdict == verdict, rel


def test_msm_and_legacy_of_one_station_are_two_sources(shared):
    d = read_log(shared("swift-gnss-converters/mixed-msm-legacy.rtcm"),
                 parse_time_hint("2021-01-01"))
    assert sorted(r.name for r in d.sources) == ["RTCM MSM station 0", "RTCM legacy station 0"]
    assert len(d.epochs) == 34 and len({e.source[:8] for e in d.epochs}) == 1
    assert d.source.name == "RTCM MSM station 0"       # richer: more signals per satellite


def test_receiver_types_from_mon_ver_and_the_command_line(pair, tmp_path):
    from tools.cli.post_rtk import glonass_note

    r, b = read_log(pair.rover), read_log(pair.base)
    assert r.receiver.receiver == b.receiver.receiver == "u-blox NEO-M8P-2 HPG 1.40"
    r.epochs = r.epochs[:30]
    solver = RtkSolver(RtkOptions(systems="GR"))
    sols = post_process(r, b, RtkOptions(systems="GR"), solver=solver)
    assert glonass_note(solver, sols) == ("auto, fixed from the start: both receivers are "
                                          "u-blox NEO-M8P-2 HPG 1.40 (inter-channel biases cancel)")
    r.receiver = None
    solver = RtkSolver(RtkOptions(systems="GR"))
    sols = post_process(r, b, RtkOptions(systems="GR"), solver=solver)
    note = glonass_note(solver, sols)
    assert note.startswith("auto") and "rover receiver type unknown; base: u-blox NEO-M8P-2" in note
    assert "--rover-receiver" in note
    opts = RtkOptions(systems="GR", rover_receiver="u-blox NEO-M8P-2 HPG 1.40")
    solver = RtkSolver(opts)
    sols = post_process(r, b, opts, solver=solver)
    assert "both receivers are" in glonass_note(solver, sols)


def test_post_writes_a_reason_for_every_float_epoch_and_report_counts_them(pair, tmp_path,
                                                                         capsys):
    from tools.cli import main
    from tools.report.posfile import read_pos

    out = tmp_path / "m8p.pos"
    assert main(["post", str(pair.rover), str(pair.base), "--mode", "static",
                 "--no-progress", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "base source: UBX RXM-RAWX (240 epochs; not used: RTCM MSM station 0)" in err
    text = out.read_text().splitlines()
    assert "% base source: UBX RXM-RAWX (240 epochs; not used: RTCM MSM station 0)" in text
    p = read_pos(out)
    floats = int((p.q != 1).sum())
    assert floats >= 1 and len(p.reasons) == floats
    # "validation": a run's first fix held back (the start rule) before the float converges
    assert all(st == "float" and r.split(":")[0] in ("success rate", "ratio", "slips",
                                                      "satellites", "validation")
               for st, r in p.reasons)
    assert all(r.startswith("validation: a first fix needs") for st, r in p.reasons
               if r.startswith("validation"))
    truth = [f"{v:.4f}" for v in pair.pos[0]]
    assert main(["report", str(out), "--truth", *truth, "-o", str(tmp_path / "rep")]) == 0
    summary = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert sum(summary["reasons"]["float"].values()) == floats
    assert "float epoch(s) by reason" in capsys.readouterr().out
    assert summary["wrong_fix_rate"] == 0.0


def test_live_selector_keeps_one_source(pair):
    """A live base stream of the mixed log: the first epochs may come from either protocol;
    the selector settles on RAWX and drops every MSM epoch after that."""
    from gnss.io.reader import StreamDecoder
    from gnss.obs import Epoch
    from gnss.io.sources import SourceSelector

    dec, sel = StreamDecoder(), SourceSelector()
    data = pair.base.read_bytes()
    passed = []
    for k in range(0, len(data), 4096):
        for obj in dec.feed(data[k:k + 4096]):
            if isinstance(obj, Epoch) and sel.feed(obj) is not None:
                passed.append(obj)
    assert sel.source == "UBX RXM-RAWX"
    assert {e.source for e in passed[2:]} == {"UBX RXM-RAWX"}
    assert sel.dropped["RTCM MSM station 0"] >= 230
