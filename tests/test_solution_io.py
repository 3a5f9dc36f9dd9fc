"""Solution outputs: byte-exact RTKLIB .pos layout (against RTKLIB demo5's own files), NMEA,
CSV/DataFrame, and the SPP baseline test."""

import math

import numpy as np
import pytest

from gnss.geodesy import enu_rotation, enu_to_ecef, ecef_to_geodetic, geodetic_to_ecef
from gnss.solution.model import Dop, Q_FIX, Q_NONE, Q_SINGLE, Solution
from gnss.solution.output import (PosWriter, _nmea, format_time, nmea_gga, nmea_rmc, pos_header, pos_line,
                                  solutions_to_dataframe, write_csv, write_pos)
from gnss.spp.baseline import baseline_series, baseline_solution, baseline_stats, spp_baseline
from gnss.time import GPSTime


def _cov_from_sd(sd):
    """Inverse of RTKLIB's sqvar: (sdx, sdy, sdz, sdxy, sdyz, sdzx) -> symmetric covariance."""
    sx, sy, sz, sxy, syz, szx = sd
    c = lambda v: math.copysign(v * v, v)
    return np.array([[sx * sx, c(sxy), c(szx)], [c(sxy), sy * sy, c(syz)],
                     [c(szx), c(syz), sz * sz]])


def _ref_lines(shared, name):
    lines = shared(f"reference/{name}").read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("%")]
    data = [ln for ln in lines if ln and not ln.startswith("%")]
    return head, data


def test_xyz_lines_and_header_match_rtklib_byte_for_byte(shared):
    head, data = _ref_lines(shared, "str24_single_rtklib-demo5.pos")
    assert pos_header("xyz", "tow").splitlines()[-1] == head[-1]
    assert pos_header("xyz").splitlines()[-2] == head[-2]
    for line in data[::97]:
        t = line.split()
        sol = Solution(time=GPSTime(int(t[0]), float(t[1])), status=int(t[5]),
                       pos=np.array([float(v) for v in t[2:5]]), ns=int(t[6]),
                       cov=_cov_from_sd([float(v) for v in t[7:13]]), age_s=float(t[13]),
                       ratio=float(t[14]))
        assert pos_line(sol, "xyz", "tow") == line


def test_enu_lines_match_rtklib_layout(shared):
    head, data = _ref_lines(shared, "str24-str17_moving-base-enu_rtklib-demo5_patched.pos")
    assert pos_header("enu", "tow").splitlines()[-1] == head[-1]
    base = np.array([-4467102.3061, 2683039.5304, -3666949.9820])
    lat, lon, _ = ecef_to_geodetic(base)
    e = enu_rotation(lat, lon)
    for line in data[::101]:
        t = line.split()
        enu = np.array([float(v) for v in t[2:5]])
        sde, sdn, sdu, sden, sdnu, sdue = (float(v) for v in t[7:13])
        q = _cov_from_sd([sde, sdn, sdu, sden, sdnu, sdue])
        sol = Solution(time=GPSTime(int(t[0]), float(t[1])), status=int(t[5]), ns=int(t[6]),
                       pos=enu_to_ecef(enu, base), cov=e.T @ q @ e, age_s=float(t[13]),
                       ratio=float(t[14]), base_pos=base)
        out = pos_line(sol, "enu", "tow")
        assert len(out) == len(line)
        assert [c == " " for c in out] == [c == " " for c in line]  # same column layout
        np.testing.assert_allclose([float(v) for v in out.split()[2:13]],
                                   [float(v) for v in t[2:13]], atol=1.5e-4)


def test_llh_and_ymd_formats_read_back(tmp_path):
    from tools.report.posfile import read_pos

    pos = geodetic_to_ecef([math.radians(-35.3), math.radians(149.0), 800.0])
    cov = np.diag([4.0, 1.0, 9.0])
    sols = [Solution(time=GPSTime(2009, 604799.9996 + k), status=Q_SINGLE, pos=pos + k,
                     cov=cov, ns=12) for k in range(3)]
    sols.append(Solution(time=GPSTime(2010, 5.0), reason="too few satellites"))
    for fmt in ("llh", "xyz"):
        for tf in ("tow", "ymd"):
            p = tmp_path / f"o_{fmt}_{tf}.pos"
            assert write_pos(p, sols, fmt, tf) == 3
            back = read_pos(p)
            assert len(back) == 3 and not back.bad_lines
            np.testing.assert_allclose(back.xyz, np.array([s.pos for s in sols[:3]]), atol=1e-3)
            np.testing.assert_allclose(back.t, [s.time.seconds for s in sols[:3]], atol=1e-3)
    assert format_time(GPSTime(2009, 604799.9996), "ymd") == "2018/07/15 00:00:00.000"


def test_writer_counts_failures_and_rejects_bad_options():
    import io

    buf = io.StringIO()
    w = PosWriter(buf, "llh", comment_failures=True)
    w.write(Solution(time=GPSTime(2009, 1.0), reason="too few satellites: 2"))
    assert w.skipped == 1 and w.written == 0
    assert "% 2009      1.000 no solution: too few satellites: 2" in buf.getvalue()
    with pytest.raises(ValueError, match="position format"):
        PosWriter(buf, "utm")
    with pytest.raises(ValueError, match="time format"):
        PosWriter(buf, "llh", "julian")
    with pytest.raises(ValueError, match="reference position"):
        pos_line(Solution(time=GPSTime(1, 0.0), status=Q_SINGLE, pos=np.ones(3) * 6e6,
                          cov=np.eye(3)), "enu")


def test_nmea_checksum_and_fields():
    # A widely published example sentence and its checksum.
    assert _nmea("GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,") == \
        "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47"
    pos = geodetic_to_ecef([math.radians(48.1173), math.radians(11.516666667), 545.4])
    t = GPSTime.from_utc(__import__("datetime").datetime(2018, 7, 14, 12, 35, 19))
    sol = Solution(time=t, status=Q_FIX, pos=pos, cov=np.eye(3), ns=8, dop=Dop(hdop=0.9),
                   vel=np.zeros(3))
    gga = nmea_gga(sol)
    f = gga.split(",")
    assert f[1] == "123519.00" and f[2].startswith("4807.038") and f[3] == "N"
    assert f[4].startswith("01131.000") and f[6] == "4" and f[7] == "08" and f[9] == "545.400"
    cs = 0
    for ch in gga[1:gga.index("*")].encode():
        cs ^= ch
    assert gga.endswith(f"*{cs:02X}")
    rmc = nmea_rmc(sol).split(",")
    assert rmc[2] == "A" and rmc[9] == "140718"
    assert nmea_gga(Solution(time=t)).split(",")[6] == "0"


def test_dataframe_and_csv(tmp_path):
    pos = geodetic_to_ecef([0.5, 0.2, 10.0])
    sols = [Solution(time=GPSTime(2000, 10.0), status=Q_SINGLE, pos=pos, cov=np.eye(3), ns=9,
                     clock_m={"G": 12.0}),
            Solution(time=GPSTime(2000, 11.0), reason="too few satellites")]
    df = solutions_to_dataframe(sols)
    assert list(df.status) == [Q_SINGLE, Q_NONE]
    assert df.lat_deg[0] == pytest.approx(math.degrees(0.5))
    assert df.clock_m[0] == 12.0 and df.reason[1] == "too few satellites"
    assert write_csv(tmp_path / "s.csv", sols) == 2
    assert (tmp_path / "s.csv").read_text().count("\n") == 3


def test_spp_baseline_haversine_and_series():
    a = geodetic_to_ecef([math.radians(10.0), math.radians(20.0), 5.0])
    b = enu_to_ecef([30.0, 40.0, 1.0], a)
    t = GPSTime(2000, 1.0)
    sa = Solution(time=t, status=Q_SINGLE, pos=a, cov=np.eye(3), ns=8)
    sb = Solution(time=t + 0.001, status=Q_SINGLE, pos=b, cov=np.eye(3) * 2, ns=7)
    r = spp_baseline(sa, sb)
    np.testing.assert_allclose(r.enu, [30.0, 40.0, 1.0], atol=1e-6)
    assert r.length_m == pytest.approx(math.sqrt(2501.0))
    assert r.haversine_m == pytest.approx(50.0, rel=0.01)  # horizontal, sphere vs ellipsoid
    np.testing.assert_allclose(np.diag(r.cov_enu), [3.0, 3.0, 3.0])
    series = baseline_series([sa, Solution(time=t + 5)], [sb, Solution(time=t + 5)])
    assert len(series) == 1
    st = baseline_stats(series, true_length_m=50.0)
    assert st["epochs"] == 1 and st["length_rms_error_m"] == pytest.approx(0.01, abs=1e-3)
    bs = baseline_solution(r, a)
    np.testing.assert_allclose(bs.pos, b, atol=1e-6)
    assert "30.0000" in pos_line(bs, "enu")


def test_a_time_nanoseconds_before_the_week_rollover_prints_as_the_next_week():
    """Solution times carry the receiver clock correction (STR24 at the rollover:
    week 2009 tow 604799.9999999881): printed to the millisecond that is tow 0 of week 2010,
    as RTKLIB writes it, never '2009 604800.000' (a tow outside the week)."""
    t = GPSTime(2009, 604799.9999999881)
    assert t.week_tow(3) == (2010, 0.0) and t.week_tow(9) == (2009, 604799.999999988)
    assert format_time(t) == "2010      0.000"
    assert format_time(t, "ymd") == "2018/07/15 00:00:00.000"
    assert format_time(GPSTime(2009, 604799.9994)) == "2009 604799.999"
    head = pos_header(start=GPSTime(2009, 604799.96), end=t)
    assert "(week2010      0.0s)" in head and "604800" not in head
    assert pos_line(Solution(time=t, status=Q_SINGLE, pos=np.array([-4467074.0, 2683011.0,
                                                                    -3667008.0]))
                    ).startswith("2010      0.000 ")


def test_post_pos_file_across_the_str_week_rollover(shared, tmp_path):
    """coopland post on STR24 (rover) / STR17 across the GPS week 2009 -> 2010 rollover: the
    epoch at the rollover is '2010 0.000', times increase line by line, and the report's reader
    reads them back at the same instants."""
    from tools.cli import main
    from tools.live.transports import epoch_bursts
    from tools.report.posfile import read_pos

    rover = shared("swift-gnss-converters/week-rollover-STR24.rtcm3")
    base = shared("swift-gnss-converters/week-rollover-STR17.rtcm3")
    cut = tmp_path / "rover.rtcm3"
    with open(rover, "rb") as f, open(cut, "wb") as g:  # 23:59:00 .. 00:00:30 GPST
        for t, data in epoch_bursts(f):
            if t is not None and 86340.0 <= t <= 86430.0:
                g.write(data)
    out = tmp_path / "roll.pos"
    assert main(["post", str(cut), str(base), "--nav", str(base), "--no-progress",
                 "-o", str(out)]) == 0
    lines = [ln for ln in out.read_text().splitlines() if ln and not ln.startswith("%")]
    assert "604800" not in out.read_text()
    weeks_tows = [(int(ln.split()[0]), float(ln.split()[1])) for ln in lines]
    assert (2010, 0.0) in weeks_tows and (2009, 604799.0) in weeks_tows
    secs = [w * 604800.0 + s for w, s in weeks_tows]
    assert all(b - a == pytest.approx(1.0) for a, b in zip(secs, secs[1:]))
    p = read_pos(out)
    assert np.allclose(p.t, secs)


def test_reason_group_counts_an_outage_of_the_base_as_one_reason():
    """A base silent for a minute makes 60 single epochs whose reasons differ only in the age:
    the summaries (post and live) must say it in one line, not five lines of one epoch each."""
    from collections import Counter

    from gnss.solution.model import reason_group

    reasons = [f"no base: age of differential {30.0 + k:.1f} s > 30 s" for k in range(1, 61)]
    reasons += ["no base: no base observations yet; no rover SPP either (too few satellites: 3)"]
    assert Counter(map(reason_group, reasons)) == {
        "no base: age of differential > 30 s": 60,
        "no base: no base observations yet; no rover SPP either": 1}
    assert reason_group("no base: age of differential -5.5 s > 2 s") == "no base: age of differential > 2 s"


def test_dop_from_los_is_rtklib_dops_of_the_satellites_azimuth_and_elevation():
    """RTKLIB's dops(): rows (cos el sin az, cos el cos az, sin el, 1) of the local frame. Given
    the same satellites as ECEF unit vectors at a receiver in Trondheim, the same numbers."""
    import math

    import numpy as np

    from gnss.geodesy import enu_rotation, geodetic_to_ecef
    from gnss.solution.model import Dop

    lat, lon = math.radians(63.44), math.radians(10.4)
    pos = geodetic_to_ecef([lat, lon, 42.0])
    azel = np.radians([(0, 90), (30, 20), (150, 35), (260, 15), (310, 60), (95, 45)])
    enu = np.c_[np.cos(azel[:, 1]) * np.sin(azel[:, 0]), np.cos(azel[:, 1]) * np.cos(azel[:, 0]),
                np.sin(azel[:, 1])]
    h = np.c_[enu, np.ones(len(enu))]
    q = np.linalg.inv(h.T @ h)
    d = Dop.from_los(enu @ enu_rotation(lat, lon), pos)   # ENU -> ECEF: the rotation's transpose
    assert math.isclose(d.hdop, math.sqrt(q[0, 0] + q[1, 1]), rel_tol=1e-9)
    assert math.isclose(d.vdop, math.sqrt(q[2, 2]), rel_tol=1e-9)
    assert math.isclose(d.gdop, math.sqrt(np.trace(q)), rel_tol=1e-9)
    assert math.isnan(Dop.from_los(enu[:3] @ enu_rotation(lat, lon), pos).hdop)   # 3 satellites


def test_rtk_nmea_gga_gives_the_geometry_hdop(tmp_path):
    """GGA of RTK solutions said HDOP 99.9 (no DOP computed): an autopilot reading our NMEA
    (ArduPilot's EKF wants HDOP <= 2.5 to align on GPS) would refuse it."""
    from conftest import ROOT
    from tools.cli import main

    data = ROOT / "data"
    assert main(["post", str(data / "sample_rover.rtcm3"), str(data / "sample_base.rtcm3"),
                 "-o", str(tmp_path / "a.pos"), "--nmea", str(tmp_path / "a.nmea"), "--no-progress"]) == 0
    gga = [ln.split(",") for ln in (tmp_path / "a.nmea").read_text().splitlines() if "GGA" in ln]
    assert len(gga) == 120 and all(f[6] == "4" for f in gga)
    hdop = [float(f[8]) for f in gga]
    assert all(0.3 <= h <= 2.0 for h in hdop), sorted(set(hdop))
