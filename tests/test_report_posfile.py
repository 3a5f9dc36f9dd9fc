"""The .pos reader on hand-written files of every RTKLIB variant."""

import datetime as dt
import math

import numpy as np
import pytest

from gnss.geodesy import WGS84_A
from gnss.time import GPSTime
from tools.report import read_pos

ENU_HEADER = """% program   : hand-made
% (e/n/u-baseline=WGS84,Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp,ns=# of satellites)
%  GPST                  e-baseline(m)  n-baseline(m)  u-baseline(m)   Q  ns   sde(m)   sdn(m)   sdu(m)  sden(m)  sdnu(m)  sdue(m) age(s)  ratio
"""


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_llh_utc_date_format(tmp_path):
    # lat 0 / lon 90 deg / h 0 is ECEF (0, a, 0) exactly; lat 0 lon 0 h 10 is (a + 10, 0, 0).
    text = """% inp file  : x.obs
%  UTC                   latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)   sde(m)   sdu(m)  sdne(m)  sdeu(m)  sdun(m) age(s)  ratio
2024/01/01 00:00:00.000    0.000000000   90.000000000     0.0000   1  12   0.0030   0.0020   0.0050   0.0000   0.0000   0.0000   1.00    7.5
2024/01/01 00:00:01.500    0.000000000    0.000000000    10.0000   2   9   0.3000   0.2000   0.5000   0.0000   0.0000   0.0000   2.00    1.2
"""
    s = read_pos(write(tmp_path, "a.pos", text))
    assert s.kind == "ecef" and s.source_format == "llh" and s.time_scale == "UTC"
    np.testing.assert_allclose(s.xyz[0], [0.0, WGS84_A, 0.0], atol=1e-6)
    np.testing.assert_allclose(s.xyz[1], [WGS84_A + 10.0, 0.0, 0.0], atol=1e-6)
    # UTC 2024-01-01 00:00:00 is GPST 00:00:18 (18 leap seconds since 2017).
    t0 = GPSTime.from_datetime(dt.datetime(2024, 1, 1, 0, 0, 18)).seconds
    np.testing.assert_allclose(s.t, [t0, t0 + 1.5])
    assert s.q.tolist() == [1, 2] and s.ns.tolist() == [12, 9]
    assert s.ratio.tolist() == [7.5, 1.2] and s.age.tolist() == [1.0, 2.0]
    assert s.sd[0, 2] == 0.005
    assert s.bad_lines == []


def test_llh_dms_and_week_tow(tmp_path):
    text = """%  GPST                latitude(d'")   longitude(d'")  height(m)   Q  ns   sdn(m)   sde(m)   sdu(m)  sdne(m)  sdeu(m)  sdun(m) age(s)  ratio
2300 345600.000   -33 30 00.00000   151 15 36.00000    50.0000   5   8   1.0000   1.0000   2.0000   0.0000   0.0000   0.0000   0.00    0.0
"""
    s = read_pos(write(tmp_path, "d.pos", text))
    assert s.source_format == "llh-dms"
    lat, lon = math.radians(-33.5), math.radians(151.26)
    # Independent closed form of geodetic -> ECEF.
    e2 = 6.69437999014e-3
    n = WGS84_A / math.sqrt(1 - e2 * math.sin(lat) ** 2)
    expect = [(n + 50) * math.cos(lat) * math.cos(lon), (n + 50) * math.cos(lat) * math.sin(lon),
              (n * (1 - e2) + 50) * math.sin(lat)]
    np.testing.assert_allclose(s.xyz[0], expect, atol=1e-3)
    assert s.t[0] == 2300 * 604800 + 345600.0


def test_ecef_week_tow_ref_pos_and_no_header(tmp_path):
    text = """% ref pos   :  -4467102.3061   2683039.5304  -3666949.9820
%  GPST              x-ecef(m)      y-ecef(m)      z-ecef(m)   Q  ns   sdx(m)   sdy(m)   sdz(m)  sdxy(m)  sdyz(m)  sdzx(m) age(s)  ratio
2009 604799.000  -4467074.3577   2683011.9038  -3667008.2845   1  30   0.0057   0.0043   0.0049  -0.0043  -0.0034   0.0042  -1.00    4.0
2010      0.000  -4467074.3587   2683011.9048  -3667008.2855   1  30   0.0057   0.0043   0.0049  -0.0043  -0.0034   0.0042   0.00    4.1
"""
    s = read_pos(write(tmp_path, "e.pos", text))
    assert s.kind == "ecef" and s.source_format == "ecef"
    np.testing.assert_allclose(s.ref_pos, [-4467102.3061, 2683039.5304, -3666949.9820])
    assert np.diff(s.t).tolist() == [1.0]          # across the week rollover
    # Without any header the layout is RTKLIB's default and ECEF is recognised by magnitude.
    bare = "\n".join(text.splitlines()[2:]) + "\n"
    b = read_pos(write(tmp_path, "bare.pos", bare))
    assert b.kind == "ecef" and b.ratio.tolist() == [4.0, 4.1]
    np.testing.assert_allclose(b.xyz, s.xyz)


def test_enu_baseline_variant(tmp_path):
    text = ENU_HEADER + "2018/07/14 23:50:17.000   9.3319  -69.3510   2.6355   2  30   0.6531   0.8430   2.0613  -0.2839   0.4382  -0.4438  -1.00    0.0\n"
    s = read_pos(write(tmp_path, "b.pos", text))
    assert s.kind == "enu" and s.source_format == "enu"
    assert s.xyz[0].tolist() == [9.3319, -69.3510, 2.6355]


def test_named_tail_columns_with_velocity(tmp_path):
    # demo5 with velocity output puts vn/ve/vu and their sigmas after "ratio".
    text = ("%  GPST   x-ecef(m) y-ecef(m) z-ecef(m) Q ns sdx(m) sdy(m) sdz(m) sdxy(m) sdyz(m) sdzx(m) "
            "age(s) ratio vx(m/s) vy(m/s) vz(m/s) sdvx sdvy sdvz sdvxy sdvyz sdvzx\n"
            "2010 1.000 -4467074.3577 2683011.9038 -3667008.2845 1 30 0.1 0.2 0.3 0.4 0.5 0.6 "
            "0.00 9.9 0.01 0.02 0.03 0.1 0.1 0.1 0 0 0\n")
    s = read_pos(write(tmp_path, "v.pos", text))
    assert s.sd[0].tolist() == [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    assert s.ratio[0] == 9.9 and s.age[0] == 0.0


def test_malformed_lines_are_counted_with_line_numbers(tmp_path):
    good = "2018/07/14 23:50:{:02d}.000   9.3319  -69.3510   2.6355   1  30   0.1 0.1 0.1 0 0 0  0.00   5.0\n"
    text = (ENU_HEADER                                          # lines 1-3
            + good.format(0)                                    # 4
            + "garbage here\n"                                  # 5
            + "2018/07/14 23:50:02.000   9.3319  -69.3510\n"    # 6 too few fields
            + good.format(3).replace("   1  30", "   9  30")    # 7 bad status
            + good.format(4).replace("9.3319", "9.3x19")        # 8 bad number
            + good.format(5)                                    # 9
            + good.format(5)                                    # 10 duplicate epoch
            + "\n")
    s = read_pos(write(tmp_path, "m.pos", text))
    assert len(s) == 2
    assert [b.line for b in s.bad_lines] == [5, 6, 7, 8]
    assert "Q=9" in s.bad_lines[2].reason
    assert s.duplicates == 1


def test_empty_and_header_only_files(tmp_path):
    with pytest.raises(ValueError, match="empty file"):
        read_pos(write(tmp_path, "empty.pos", ""))
    with pytest.raises(ValueError, match="no valid solution epoch.*2 malformed.*line 4"):
        read_pos(write(tmp_path, "h.pos", ENU_HEADER + "bad\nbad too\n"))
    with pytest.raises(OSError, match="cannot read"):
        read_pos(tmp_path / "missing.pos")


def test_format_change_inside_file_is_refused(tmp_path):
    line = "2018/07/14 23:50:17.000   9.3319  -69.3510   2.6355   2  30   0.6 0.8 2.0 0 0 0 0.0 0.0\n"
    text = ENU_HEADER + line + ENU_HEADER.replace("e-baseline(m)", "x-ecef(m)") + line
    with pytest.raises(ValueError, match="format changes"):
        read_pos(write(tmp_path, "x.pos", text))


@pytest.mark.parametrize("pos_format", ["llh", "xyz", "enu"])
@pytest.mark.parametrize("time_format", ["tow", "ymd"])
def test_reads_our_own_writer(tmp_path, pos_format, time_format):
    """Files written by gnss.solution.output (what `coopland post` writes) read back to the same
    positions, times and statuses, and give the errors they were built with."""
    from gnss.geodesy import enu_to_ecef
    from gnss.solution.model import Solution
    from gnss.solution.output import write_pos
    from tools.report import make_report, truth_baseline, truth_ecef

    base = np.array([-4467102.3061, 2683039.5304, -3666949.9820])
    truth = np.array([-4467074.3577, 2683011.9038, -3667008.2845])
    t_enu = np.array([9.2928257, -69.6468444, 2.5463809])   # truth - base in the base frame
    errs = np.array([[0.01, -0.02, 0.03], [0.0, 0.0, 0.0], [0.5, 0.4, -1.0]])
    t0 = GPSTime(2009, 604799.0)
    sols = [Solution(time=t0 + k, status=[1, 1, 2][k], pos=enu_to_ecef(e, truth),
                     cov=np.eye(3) * 1e-4, ns=20 + k, ratio=3.5 + k, age_s=1.0, base_pos=base)
            for k, e in enumerate(errs)]
    p = tmp_path / f"ours_{pos_format}_{time_format}.pos"
    write_pos(p, sols, pos_format, time_format)
    s = read_pos(p)
    assert s.bad_lines == [] and len(s) == 3
    assert s.q.tolist() == [1, 1, 2] and s.ns.tolist() == [20, 21, 22]
    np.testing.assert_allclose(s.t, [t0.seconds, t0.seconds + 1, t0.seconds + 2])
    np.testing.assert_allclose(s.ratio, [3.5, 4.5, 5.5])
    tr = truth_baseline(truth, base) if pos_format == "enu" else truth_ecef(truth)
    np.testing.assert_allclose(tr.point if pos_format == "enu" else t_enu, t_enu, atol=1e-6)
    rep = make_report(s, tr)
    # .pos prints 0.1 mm (ECEF/ENU) or 1e-9 deg (about 0.1 mm): errors come back to that.
    np.testing.assert_allclose(rep.errors[["e_m", "n_m", "u_m"]].to_numpy(), errs, atol=2e-4)


GOOD_LINES = [
    "2009 604217.000  -4467074.3854   2683011.9264  -3667008.3080   1  30   0.0057   0.0043   0.0049  -0.0043  -0.0034   0.0042  -1.00    4.0",
    "2018/07/14 23:50:17.000   9.3319  -69.3510   2.6355   2  30   0.6531   0.8430   2.0613  -0.2839   0.4382  -0.4438  -1.00    0.0",
    "%  GPST   x-ecef(m) y-ecef(m) z-ecef(m) Q ns sdx(m) sdy(m) sdz(m) sdxy(m) sdyz(m) sdzx(m) age(s) ratio",
    "% ref pos   :  -4467102.3061   2683039.5304  -3666949.9820",
]


def test_arbitrary_garbage_never_escapes_as_another_error(tmp_path):
    """Whatever the bytes, reading gives a solution or a ValueError naming the file."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    line = st.one_of(st.sampled_from(GOOD_LINES), st.text(max_size=60),
                     st.sampled_from(GOOD_LINES).map(lambda s: s[: len(s) // 2]))

    @settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(st.lists(line, max_size=12))
    def check(lines):
        p = tmp_path / "fuzz.pos"
        text = "\n".join(lines)
        p.write_bytes(text.encode("utf-8", errors="surrogatepass"))
        try:
            s = read_pos(p)
        except ValueError as exc:
            assert "fuzz.pos" in str(exc)
            return
        # every data line is an epoch, a counted bad line or a counted duplicate
        assert len(s) >= 1 and len(s) + len(s.bad_lines) + s.duplicates <= len(text.split("\n"))

    check()
