"""RINEX navigation reader: record counts and fields against the file text and time-scale facts."""

import datetime as dt
import math
import re

import pytest

from gnss.io.rinex import read_rinex_nav
from gnss.models.ephemeris import GlonassEphemeris, KeplerEphemeris
from gnss.time import GPSTime

NAV_FILES = ["rtklib/rinex/07590920.05n", "rtklib/rinex/30400920.05n", "cssrlib/SEPT078M.21P"]


def _gps_week_tow(d: dt.datetime) -> tuple[int, float]:
    """GPS week / tow of a GPST calendar time, by plain calendar arithmetic."""
    delta = d - dt.datetime(1980, 1, 6)
    return delta.days // 7, (delta.days % 7) * 86400.0 + delta.seconds


def _count_records(path) -> int:
    lines = path.read_text(encoding="latin-1").splitlines()
    body = lines[next(i for i, ln in enumerate(lines) if "END OF HEADER" in ln) + 1:]
    rec = re.compile(r"^([GREJCSI]\d\d \d{4}|[ \d]\d \d\d [ \d]\d)")
    return sum(1 for ln in body if rec.match(ln))


@pytest.mark.parametrize("rel", NAV_FILES)
def test_record_counts(shared, rel):
    p = shared(rel)
    f = read_rinex_nav(p)
    assert sum(f.records.values()) == _count_records(p)
    assert len(f.store) + f.duplicates == _count_records(p)
    assert f.rejects == [] and not f.skipped


def test_rinex210_gps_record(shared):
    f = read_rinex_nav(shared("rtklib/rinex/07590920.05n"))
    s = f.store
    assert s.iono.alpha == (1.1180e-08, 1.4900e-08, -5.9600e-08, -5.9600e-08)
    assert s.iono.beta == (8.8060e+04, 1.6380e+04, -1.9660e+05, -1.3110e+05)
    assert (s.utc.a0, s.utc.a1, s.utc.tot, s.utc.dt_ls) == \
        (-2.793967723850e-09, -5.329070518200e-15, 61440.0, 13)  # 13 s: IERS, 2005
    # First record: " 1 05  4  2  2  0  0.0 3.966595977540D-04 1.705302565820D-12 ..."
    week, tow = _gps_week_tow(dt.datetime(2005, 4, 2, 2))
    e = s.find("G01", 140, GPSTime(week, tow))[0]
    assert isinstance(e, KeplerEphemeris)
    assert e.toc == GPSTime(week, tow) == e.toe and e.toe_sys == 5.256e5 == tow
    assert (e.af0, e.af1, e.af2) == (3.966595977540e-04, 1.705302565820e-12, 0.0)
    assert (e.iode, e.crs, e.delta_n, e.m0) == (140, -52.1875, 4.026596389650e-09,
                                                2.871534990340)
    assert (e.cuc, e.e, e.cus, e.sqrt_a) == (-2.676621079440e-06, 5.957618006510e-03,
                                             4.174187779430e-06, 5.153636478420e+03)
    assert (e.cic, e.omega0, e.cis) == (1.061707735060e-07, -2.493184817740, -9.313225746150e-08)
    assert (e.i0, e.crc, e.omega, e.omega_dot) == (9.833919144490e-01, 309.375, -1.650496813270,
                                                   -7.889971342930e-09)
    assert e.idot == -8.571785642400e-12 and week == 1316
    assert (e.ura_m, e.health, e.tgd, e.iodc) == (1.0, 0, -3.259629011150e-09, 396)
    assert e.fit_h == 4.0  # blank fit interval -> the default 4 h


def test_rinex304_galileo_record(shared):
    f = read_rinex_nav(shared("cssrlib/SEPT078M.21P"))
    assert f.records == {"E": 210, "G": 24, "J": 8}
    assert f.header.leap_seconds == 18 and f.store.utc is None  # no TIME SYSTEM CORR in file
    assert f.header.iono["GAL"] == (45.50, 0.05859, 0.002228)
    week, tow = _gps_week_tow(dt.datetime(2021, 3, 19, 10, 40))
    e = f.store.find("E08", 16, GPSTime(week, tow))[0]
    # "E08 2021 03 19 10 40 00  .603088719072D-02 ..." ; data sources 516 = I/NAV E1-B, E5b
    assert e.af0 == 0.603088719072e-02 and e.data_source in (516, 258)
    assert e.iode == 16 and e.sqrt_a == 0.544061199188e4 and e.toe_sys == 0.4704e6 == tow
    assert e.ura_m == 3.12 and e.health == 0
    assert (e.tgd, e.tgd2) == (-0.395812094212e-08, -0.442378222942e-08)
    assert week == 2149


GLO_V2 = """\
     2.11           G: GLONASS NAV DATA                     RINEX VERSION / TYPE
test                                                        PGM / RUN BY / DATE
                                                            END OF HEADER
 3 98  2 15  0 15  0.0 1.635253429410D-04 3.637978807090D-12 1.080000000000D+04
   -8.368145996090D+03 3.620986938480D-01 9.313225746150D-10 0.000000000000D+00
    7.625522460940D+03 5.996704101560D-01-1.862645149230D-09 1.000000000000D+00
    2.317175146480D+04-2.764701843260D+00-1.862645149230D-09 0.000000000000D+00
"""

MIXED_V3 = """\
     3.04           N: GNSS NAV DATA    M: Mixed            RINEX VERSION / TYPE
test                                                        PGM / RUN BY / DATE
BDSA    .1118D-07   .7451D-08  -.5960D-07  -.5960D-07       IONOSPHERIC CORR
BDSB    .9011D+05   .0000D+00  -.1966D+06  -.6554D+05       IONOSPHERIC CORR
GPUT  1.8626451490D-09 2.664535259D-15  61440 2149          TIME SYSTEM CORR
    18    18  1929     7                                    LEAP SECONDS
                                                            END OF HEADER
R03 2021 03 19 12 15 00 1.635253429410D-04 3.637978807090D-12 4.752000000000D+05
    -8.368145996090D+03 3.620986938480D-01 9.313225746150D-10 0.000000000000D+00
     7.625522460940D+03 5.996704101560D-01-1.862645149230D-09-4.000000000000D+00
     2.317175146480D+04-2.764701843260D+00-1.862645149230D-09 3.000000000000D+00
C01 2021 03 19 12 00 00-2.845208998770D-04 4.053868567880D-11 0.000000000000D+00
     1.000000000000D+00-4.214062500000D+02 1.033960215080D-09-2.354525802140D+00
    -1.348089426760D-05 6.954375421630D-04-2.682674676180D-05 6.493352247240D+03
     4.752000000000D+05 1.229345798490D-07 2.957738453010D+00 2.561137080190D-08
     8.645670145640D-02-5.364843750000D+02 2.530850398180D+00 1.915448350430D-09
     2.767978155060D-10 0.000000000000D+00 7.930000000000D+02 0.000000000000D+00
     2.000000000000D+00 0.000000000000D+00 1.420000000000D-08-1.040000000000D-08
     4.752000000000D+05 1.000000000000D+00
"""


def test_glonass_rinex2_utc_and_sign_conventions(tmp_path):
    p = tmp_path / "test.98g"
    p.write_text(GLO_V2)
    f = read_rinex_nav(p)
    (g,) = f.store.all()
    assert isinstance(g, GlonassEphemeris) and g.sat == "R03"
    # Record epoch 1998-02-15 00:15:00 UTC; GPST - UTC was 12 s then (IERS Bulletin C).
    assert g.toe == GPSTime(*_gps_week_tow(dt.datetime(1998, 2, 15, 0, 15, 12)))
    # Frame time 10800 s of the UTC day -> 03:00:00 UTC.
    assert g.tof == GPSTime(*_gps_week_tow(dt.datetime(1998, 2, 15, 3, 0, 12)))
    assert g.taun == -1.635253429410e-04 and g.gamn == 3.637978807090e-12  # file: -TauN, +GammaN
    assert g.pos == pytest.approx((-8368145.99609, 7625522.46094, 23171751.4648), rel=1e-14)
    assert g.vel[0] == pytest.approx(362.098693848, rel=1e-12)
    assert g.acc[2] == pytest.approx(-1.862645149230e-6, rel=1e-12)
    assert g.fcn == 1 and g.health == 0
    assert g.iode == (15 * 60 + 3 * 3600) // 900  # tb: 15-min index in Moscow time


def test_mixed_v3_glonass_beidou(tmp_path):
    p = tmp_path / "mixed.rnx"
    p.write_text(MIXED_V3)
    f = read_rinex_nav(p)
    assert f.records == {"R": 1, "C": 1} and f.rejects == []
    s = f.store
    assert s.iono_bds.alpha[1] == 0.7451e-08 and s.iono is None
    assert (s.utc.a0, s.utc.a1, s.utc.tot, s.utc.wnt) == (1.862645149e-09, 2.664535259e-15,
                                                          61440.0, 2149)
    assert (s.utc.dt_ls, s.utc.dt_lsf, s.utc.wn_lsf, s.utc.dn) == (18, 18, 1929, 7)
    g = s.ephs["R03"][next(iter(s.ephs["R03"]))]
    assert g.toe == GPSTime(*_gps_week_tow(dt.datetime(2021, 3, 19, 12, 15, 18)))
    # RINEX 3 frame time is seconds of the UTC week: 475200 = Friday 12:00:00 UTC.
    assert g.tof == GPSTime(*_gps_week_tow(dt.datetime(2021, 3, 19, 12, 0, 18)))
    assert g.fcn == -4 and g.age_d == 3
    c = s.ephs["C01"][next(iter(s.ephs["C01"]))]
    # BDT 2021-03-19 12:00:00 = GPST 12:00:14; BDT week 793 = GPS week 2149.
    assert c.toc == GPSTime(2149, 475214.0) == c.toe
    assert c.toe_sys == 475200.0 and c.is_beidou_geo
    assert (c.iode, c.iodc, c.tgd, c.tgd2, c.ura_m) == (1, 1, 1.42e-8, -1.04e-8, 2.0)
    assert math.isclose(c.sqrt_a ** 2, 6493.35224724 ** 2)


def test_incremental_nav_reader():
    from gnss.io.rinex import RinexNavReader

    r = RinexNavReader(iter(MIXED_V3.splitlines(keepends=True)), "mixed-stream")
    assert r.header.version == 3.04 and r.header.leap_seconds == 18
    sats = [e.sat for e in r]
    assert sats == ["R03", "C01"] and r.rejects == []
    gps, bds, utc = r.iono_utc()
    assert gps is None and bds.beta[0] == 0.9011e5 and utc.wnt == 2149
