"""Issue 19 items 6-11 as a user meets them on the command line: a wrong time hint, options a
mode would ignore, out-of-range values, outputs that overwrite an input or survive a failure,
the .pos header a report needs, and the small ones (a closed pipe, a negative seed)."""

import json
import os
import re
import subprocess
import sys

import pytest

from tools.cli import main

from conftest import ROOT, shared_file

DATA = ROOT / "data"
ROVER, BASE = DATA / "sample_rover.rtcm3", DATA / "sample_base.rtcm3"
STR24 = "swift-gnss-converters/week-rollover-STR24.rtcm3"


def _post(tmp_path, *extra, rover=ROVER, base=BASE):
    out = tmp_path / "o.pos"
    argv = ["post", str(rover)] + ([str(base)] if base else []) + ["--no-progress", "-o", str(out), *extra]
    return main(argv), out


# ------------------------------------------------------------------ item 6: time hint
@pytest.mark.parametrize("hint,days", [("2001-01-01", "+6404.0"), ("2018-07-01", "+14.0")])
def test_a_time_hint_the_log_contradicts_is_refused(tmp_path, capsys, hint, days):
    p = shared_file(STR24)
    assert main(["info", str(p), "--time-hint", hint]) == 2
    err = capsys.readouterr().err
    assert f"the time hint {hint} contradicts the log: its RTCM 1013 system parameters date it " \
           f"2018-07-14T23:50:18.000 GPST ({days} days); give the hint 2018-07-14" in err
    assert main(["info", str(p), "--time-hint", "2018-07-14", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["epochs"] == 1134


def test_without_1013_the_ephemerides_date_the_log(tmp_path, capsys):
    from gnss.io.framing import Framer
    raw = shared_file(STR24).read_bytes()
    fr = Framer()
    frames = fr.feed(raw) + fr.finish()
    kept = b"".join(f.data for f in frames if ((f.data[3] << 4) | (f.data[4] >> 4)) != 1013)
    p = tmp_path / "no1013.rtcm3"
    p.write_bytes(kept)
    assert main(["info", str(p), "--time-hint", "2018-06-20"]) == 2
    assert "its Galileo/BeiDou ephemerides date it 2018-07-1" in capsys.readouterr().err


def test_a_wrong_date_in_the_file_name_is_corrected_and_said(tmp_path, capsys):
    p = tmp_path / "STR24_20200101.rtcm3"
    p.write_bytes(shared_file(STR24).read_bytes())
    assert main(["info", str(p), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["epochs"] == 1134 and s["first_epoch"].startswith("2018-07-14T23:50")
    assert any("the date 2020-01-01 in the file name contradicts" in q["reason"] for q in s["problems"])


# ------------------------------------------------------------------ items 7, 8: options per mode and ranges
@pytest.mark.parametrize("extra,word", [
    (["--iono", "off"], "--iono applies to --mode single and baseline"),
    (["--no-smoothing"], "--no-smoothing applies to --mode single and baseline"),
    (["--elev-mask", "95"], "--elev-mask 95: must be in [0, 90) deg"),
    (["--elev-mask", "nan"], "--elev-mask nan: must be a finite number"),
    (["--elev-mask", "-10"], "--elev-mask -10: must be in [0, 90) deg"),
    (["--base-pos", "0", "0", "0"], "--base-pos 0 0 0: 0.0 km from the Earth's centre"),
    (["--ratio", "0.5"], "--ratio 0.5: must be >= 1"),
    (["--enu", "--pos-format", "xyz"], "--enu and --pos-format xyz contradict"),
])
def test_rtk_refuses_what_it_would_ignore_or_cannot_use(tmp_path, capsys, extra, word):
    rc, out = _post(tmp_path, *extra)
    assert rc == 2 and word in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.iterdir())  # nothing written, not even a temp


@pytest.mark.parametrize("extra,flag", [(["--ratio", "3"], "--ratio"), (["--ar", "off"], "--ar"),
                                        (["--base-pos", "-4467102", "2683039", "-3666950"], "--base-pos"),
                                        (["--max-age", "5"], "--max-age")])
def test_single_mode_refuses_rtk_options(tmp_path, capsys, extra, flag):
    rc, _ = _post(tmp_path, *extra, base=None)
    assert rc == 2 and f"{flag} applies to the RTK modes" in capsys.readouterr().err


def test_rtk_honours_pos_format_csv_and_nmea(tmp_path, capsys):
    csv, nmea = tmp_path / "o.csv", tmp_path / "o.nmea"
    rc, out = _post(tmp_path, "--pos-format", "xyz", "--csv", str(csv), "--nmea", str(nmea))
    assert rc == 0
    text = out.read_text()
    assert "x-ecef(m)" in text and "% ref pos   :" in text and "% ref source: RTCM" in text
    rows = csv.read_text().splitlines()
    assert rows[0].startswith("time,week,tow,status") and len(rows) == 121
    gga = [ln for ln in nmea.read_text().splitlines() if ln.startswith("$GPGGA")]
    assert len(gga) == 120 and sum(ln.split(",")[6] == "4" for ln in gga) >= 100  # RTK fixed quality


def test_single_mode_honours_the_config_file(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('elev_mask_deg = 20\nratio = 2\n[spp]\niono = "klobuchar"\nsmoothing = false\n')
    rc, out = _post(tmp_path, "--config", str(cfg), base=None)
    assert rc in (0, 1)
    head = out.read_text()
    assert "% elev mask : 20 deg" in head and "% iono      : klobuchar" in head and "% smoothing : off" in head
    assert "ratio applies to the RTK modes only: not used by --mode single" in capsys.readouterr().err
    cfg.write_text("elev_mask_deg = [1, 2]\n")
    rc, _ = _post(tmp_path, "--config", str(cfg), base=None)
    assert rc == 2 and f"{cfg}: key 'elev_mask_deg' = [1, 2]: must be a number" in capsys.readouterr().err


# ------------------------------------------------------------------ item 9: outputs
def test_outputs_all_or_none(tmp_path, capsys):
    blocked = tmp_path / "file"
    blocked.write_text("x")
    rc, out = _post(tmp_path, "--nmea", str(blocked / "sub" / "o.nmea"))  # a file where a folder must be
    assert rc == 2 and "--nmea" in capsys.readouterr().err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_an_output_that_is_an_input_is_refused(tmp_path, capsys):
    log = tmp_path / "x.rtcm3"
    log.write_bytes(ROVER.read_bytes())
    assert main(["post", str(log), "-o", str(log)]) == 2
    assert "is an input of this command" in capsys.readouterr().err and log.read_bytes() == ROVER.read_bytes()
    assert main(["post", str(log), "-o", str(tmp_path / "a.pos"), "--csv", str(tmp_path / "a.pos")]) == 2
    assert "also given as" in capsys.readouterr().err


def test_convert_of_observations_without_obs_types_fails(tmp_path, capsys):
    src = shared_file("cssrlib/SEPT078M1.21O")
    p = tmp_path / "noobs.21o"
    p.write_text("".join(ln for ln in src.read_text(encoding="latin-1").splitlines(keepends=True)
                         if "SYS / # / OBS TYPES" not in ln), encoding="latin-1")
    assert main(["convert", str(p), "-o", str(tmp_path / "out")]) == 2
    assert "60 epochs but no satellite observations" in capsys.readouterr().err
    assert not list((tmp_path / "out").iterdir())


# ------------------------------------------------------------------ item 10: .pos header
def test_rtk_header_lists_nav_files_and_the_approximate_base(tmp_path, capsys):
    d = "cssrlib/"
    rover, base, nav = (shared_file(d + n) for n in ("SEPT078M1.21O", "3034078M1.21O", "SEPT078M.21P"))
    out = tmp_path / "s.pos"
    assert main(["post", str(rover), str(base), "--nav", str(nav), "--no-progress", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning: base position" in err and "RINEX APPROX POSITION XYZ" in err and "--base-pos" in err
    assert "baseline  :" not in err   # 5.3 km: no long-baseline note
    head = [ln for ln in out.read_text().splitlines() if ln.startswith("%")]
    assert f"% inp file  : {nav}" in head
    assert any(ln.startswith("% ref pos   :") for ln in head)
    assert any("ref source: RINEX APPROX POSITION XYZ" in ln and "APPROXIMATE" in ln for ln in head)
    # the report computes the baseline length of our own file from its ref pos
    from tools.report import read_pos
    assert read_pos(out).ref_pos is not None
    assert main(["report", str(out), "--baseline-length", "5290", "-o", str(tmp_path / "rep")]) == 0
    s = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert s["stats"]["baseline"]["mean_length_m"] == pytest.approx(5290, abs=10)


def test_a_long_baseline_is_said_in_the_header_and_on_stderr():
    """No ionosphere estimation: beyond 20 km the run says the fixed positions carry the
    differential delay (README "Baseline length"); not for float-less runs, moving-base or
    shorter baselines."""
    import numpy as np

    from gnss.solution.model import Solution
    from gnss.time import GPSTime
    from tools.cli.post_rtk import long_baseline_note

    ref = np.array([4277853.0, 639329.0, 4672310.0])
    up = ref / np.linalg.norm(ref)
    east = np.cross([0.0, 0.0, 1.0], up)
    east /= np.linalg.norm(east)
    sols = lambda km, q=1: [Solution(GPSTime(2410, float(k)), status=q, pos=ref + east * km * 1000.0)
                              for k in range(5)]  # noqa: E731
    assert long_baseline_note(sols(30.0), ref).startswith("baseline  : 30.0 km from the base")
    assert "ionosphere" in long_baseline_note(sols(25.0, 2), ref)
    assert long_baseline_note(sols(19.9), ref) == ""
    assert long_baseline_note(sols(30.0, 5), ref) == ""     # single: not an RTK position
    assert long_baseline_note(sols(30.0), None) == ""       # moving-base: no base position


# ------------------------------------------------------------------ item 11: the small ones
def test_a_closed_pipe_is_not_an_error_message(tmp_path):
    r, w = os.pipe()
    os.close(r)  # the reader is gone before the first line (`coopland info LOG | head -0`)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run([sys.executable, "-m", "tools.cli", "info", str(ROVER)], stdout=w, stderr=subprocess.PIPE,
                       env=env, timeout=300)
    os.close(w)
    assert p.returncode == 141 and b"Broken pipe" not in p.stderr and b"Traceback" not in p.stderr


def test_sim_negative_seed_names_the_option(capsys):
    assert main(["sim", "--seed", "-1", "-o", "/nonexistent-never-written"]) == 2
    assert "--seed must be >= 0, got -1" in capsys.readouterr().err


def test_readme_epoch_example_is_true_on_str24():
    text = (ROOT / "README.md").read_text()
    m = re.search(r'ep = log\.epochs\[(\d+)\].*\n.*ep\.sats\["(\w+)"\]\.signals\["(\w+)"\]\.pr', text)
    assert m, "README's read_log example changed"
    from gnss.io.reader import read_log
    ep = read_log(shared_file(STR24)).epochs[int(m[1])]
    assert ep.sats[m[2]].signals[m[3]].pr > 1e7


def _glonass_only_nav(src, dst):
    """``src`` (RINEX 3 navigation) with only its GLONASS records."""
    lines = src.read_text().splitlines(keepends=True)
    end = next(i for i, ln in enumerate(lines) if "END OF HEADER" in ln) + 1
    keep, on = [], False
    for ln in lines[end:]:
        if ln[:1] != " ":
            on = ln[:1] == "R"
        if on:
            keep.append(ln)
    assert keep
    dst.write_text("".join(lines[:end] + keep))


@pytest.mark.parametrize("mode", ["single", "kinematic"])
def test_navigation_data_that_cannot_apply_is_named(tmp_path, capsys, mode):
    """A --nav file of another day, or of constellations the receivers did not track, left
    every epoch unsolved: SPP said 'too few satellites', RTK only 'none 60' (exit 1). Now an
    error before solving names what the navigation data holds and what the epochs need."""
    rover = shared_file("cssrlib/SEPT078M1.21O")
    base = [str(shared_file("cssrlib/3034078M1.21O"))] if mode != "single" else []
    other_day = shared_file("rtklib/rinex/07590920.05n")
    out = tmp_path / "o.pos"
    argv = ["post", str(rover), *base, "--mode", mode, "--no-progress", "-o", str(out)]
    assert main(argv + ["--nav", str(other_day)]) == 2
    err = capsys.readouterr().err
    assert ("none of the 162 GPS ephemerides is within its age limit of the observations "
            "2021-03-19T12:00:00.000 .. 2021-03-19T12:00:59.000 GPST: their reference times are "
            "2005-04-01T23:59:44.000 .. 2005-04-03T00:00:00.000 GPST (navigation data of another day?)") in err
    assert not out.exists()
    glo = tmp_path / "glo.21p"
    _glonass_only_nav(shared_file("geofis-ppk/base_2022-02-25_00-00-00_GNSS-1.nav"), glo)
    assert main(argv + ["--nav", str(glo)]) == 2
    err = capsys.readouterr().err
    assert re.search(r"the \d+ ephemerides are of GLONASS only, the observations "
                     r"2021-03-19T12:00:00.000 .. 2021-03-19T12:00:59.000 GPST of Galileo, GPS, QZSS", err)
    # the right file solves as before
    assert main(argv + ["--nav", str(shared_file("cssrlib/SEPT078M.21P"))]) == 0


def test_coverage_gap_of_the_bundled_sample():
    from gnss.io.reader import read_log
    from gnss.models.ephemeris import EphemerisStore
    from gnss.obs import observed_systems

    d = read_log(ROVER, time_hint=None)
    t0, t1 = d.epochs[0].time, d.epochs[-1].time
    systems = observed_systems(d.epochs)
    assert systems and d.nav.coverage_gap(t0, t1, systems) == ""
    day = 86400.0
    why = d.nav.coverage_gap(t0 + day, t1 + day, systems)
    assert why.startswith(f"none of the {len(d.nav)} ") and "(navigation data of another day?)" in why
    assert "R" not in {s[0] for s in d.nav.satellites()}   # the sample has no GLONASS
    assert d.nav.coverage_gap(t0, t1, "R").startswith(f"the {len(d.nav)} ephemerides are of ")
    assert EphemerisStore().coverage_gap(t0, t1, systems).startswith("no ephemerides (observations ")


@pytest.mark.parametrize("mode", ["single", "kinematic"])
def test_systems_the_logs_do_not_have_are_refused(tmp_path, capsys, mode):
    """--systems R on logs without GLONASS solved nothing: RTK said only 'none 120' (exit 1)."""
    rc, out = _post(tmp_path, "--systems", "R", "--mode", mode, base=BASE if mode != "single" else None)
    assert rc == 2 and not out.exists()
    assert ("sample_rover.rtcm3: systems R (--systems or the config's systems) selects GLONASS, and "
            "the log has observations of BeiDou, Galileo, GPS only") in capsys.readouterr().err
    rc, out = _post(tmp_path, "--systems", "R,E", "--mode", mode, base=BASE if mode != "single" else None)
    assert rc == 0


def test_rtk_summary_says_why_epochs_are_single(tmp_path, capsys):
    rc, _ = _post(tmp_path, "--elev-mask", "89")
    err = capsys.readouterr().err
    assert rc == 0 and "o.pos: 120 epochs, single 120\n" in err
    assert "  single: 120 x satellites: 0 signals common to rover and base above the mask" in err


def test_a_given_base_position_far_from_the_logs_own_is_warned(tmp_path, capsys):
    """A --base-pos 1 km from the base log's RTCM 1005 (a typo, another station's) left every
    epoch float without a word; now a warning names both positions. 96 m off: none."""
    rc, _ = _post(tmp_path, "--base-pos", "2812594.9648", "516207.7735", "5683113.4902")
    err = capsys.readouterr().err
    assert rc == 0 and ("warning: the given base position is 1.000 km from the RTCM 1005 of "
                        f"{BASE} (2812594.9648 516207.7735 5682113.4902 m)") in err
    rc, _ = _post(tmp_path, "--base-pos", "2812574.0", "516242.5", "5682200.4")
    assert rc == 0 and "given base position is" not in capsys.readouterr().err


def test_an_output_with_no_room_left_is_named(tmp_path):
    """A full disk (here: RLIMIT_FSIZE, EFBIG) said only "[Errno 27] File too large": which of
    the outputs, and whether a part of it was left, the user had to guess."""
    import resource
    import signal
    import subprocess
    import sys

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (8000, 8000))

    data = ROOT / "data"
    out = tmp_path / "a.pos"
    p = subprocess.run([sys.executable, "-m", "tools.cli", "post", str(data / "sample_rover.rtcm3"),
                        str(data / "sample_base.rtcm3"), "-o", str(out), "--no-progress"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300, preexec_fn=limit)
    assert p.returncode == 2
    assert f"coopland post: error: -o {out}: cannot write: File too large (no output was left " \
           "behind)" in p.stderr, p.stderr
    assert not list(tmp_path.iterdir())
