"""RINEX 3.04 writers: write then read back gives the same model values (format resolution)."""

import dataclasses
import datetime as dt
import math

import pytest

from gnss.io.rinex import RinexObsHeader, read_rinex_nav, read_rinex_obs, write_rinex_nav, write_rinex_obs
from gnss.models.ephemeris import (EphemerisStore, GlonassEphemeris, KeplerEphemeris, KlobucharParams,
                                   UtcParams)
from gnss.obs import Epoch, SignalObs
from gnss.time import GPSTime

OBS_FILES = ["rtklib/rinex/07590920.05o", "rtklib/rinex/30400920.05o",
             "cssrlib/SEPT078M1.21O", "cssrlib/3034078M1.21O"]
NAV_FILES = ["rtklib/rinex/07590920.05n", "rtklib/rinex/30400920.05n", "cssrlib/SEPT078M.21P"]


def _same(x, y, rel=0.0, abs_=0.0):
    if isinstance(x, float) and math.isnan(x):
        return isinstance(y, float) and math.isnan(y)
    if isinstance(x, float):
        return math.isclose(x, y, rel_tol=rel, abs_tol=abs_)
    return x == y


def assert_epochs_equal(a: list[Epoch], b: list[Epoch]):
    assert len(a) == len(b)
    n = 0
    for ea, eb in zip(a, b):
        assert abs(ea.time - eb.time) < 1e-6
        assert ea.flag == eb.flag and _same(ea.clock_offset_s, eb.clock_offset_s, abs_=1e-12)
        assert set(ea.sats) == {s for s, so in ea.sats.items() if so.signals} == set(eb.sats)
        for sat, sa in ea.sats.items():
            sb = eb.sats[sat]
            assert sa.glo_fcn == sb.glo_fcn and set(sa.signals) == set(sb.signals)
            for code, x in sa.signals.items():
                y = sb.signals[code]
                for f in ("pr", "cp", "dop", "cn0"):
                    # 3 decimals: the values of a real file are exact; synthetic ones round.
                    assert _same(getattr(x, f), getattr(y, f), abs_=5e-4 + 1e-9), (sat, code, f)
                assert (x.lli, x.ssi) == (y.lli, y.ssi), (sat, code)
                n += 1
    return n


@pytest.mark.parametrize("rel", OBS_FILES)
def test_obs_roundtrip_real_files(shared, tmp_path, rel):
    a = read_rinex_obs(shared(rel))
    out = tmp_path / "rt.rnx"
    h = write_rinex_obs(out, a.epochs, a.header)
    b = read_rinex_obs(out)
    assert b.rejects == [] and b.header.version == 3.04
    n = assert_epochs_equal(a.epochs, b.epochs)
    assert n == sum(e.n_signals for e in a.epochs) > 1000
    for f in ("marker_name", "receiver_type", "antenna_type", "approx_pos", "antenna_delta_hen",
              "time_first"):
        assert getattr(b.header, f) == getattr(a.header, f), f
    assert b.header.interval == (a.header.interval or a.epochs[1].time - a.epochs[0].time)
    assert b.header.time_last == a.epochs[-1].time and b.header.time_first == a.epochs[0].time
    assert b.header.obs_types == h.obs_types
    # Every value a type of the source file carried is still there (same set of observables).
    src = {(s, t[0] + t[1:]) for s, ts in a.header.obs_types.items() for t in ts}
    got = {(s, t) for s, ts in b.header.obs_types.items() for t in ts}
    assert got <= src


@pytest.mark.parametrize("rel", NAV_FILES)
def test_nav_roundtrip_real_files(shared, tmp_path, rel):
    a = read_rinex_nav(shared(rel))
    out = tmp_path / "rt.nav"
    assert write_rinex_nav(out, a.store) == len(a.store)
    b = read_rinex_nav(out)
    assert b.rejects == [] and b.duplicates == 0 and len(b.store) == len(a.store)
    _assert_stores_equal(a.store, b.store)


def _assert_stores_equal(a: EphemerisStore, b: EphemerisStore):
    for e in a.all():
        e2 = b.ephs[e.sat][b.key(e)]
        for f in dataclasses.fields(e):
            # RINEX 3.04 GLONASS records have no L1/L2 delay difference (3.05 added it).
            if f.name == "source" or f.name == "dtaun":
                continue
            x, y = getattr(e, f.name), getattr(e2, f.name)
            if isinstance(x, tuple):
                assert all(_same(u, v, rel=1e-12) for u, v in zip(x, y)), (e.sat, f.name)
            else:
                assert _same(x, y, rel=1e-12), (e.sat, f.name, x, y)
    for k in ("iono", "iono_bds"):
        x, y = getattr(a, k), getattr(b, k)
        assert (x is None) == (y is None)
        if x is not None:  # D12.4: 5 significant digits
            assert all(math.isclose(u, v, rel_tol=1e-4) for u, v in zip(x.alpha + x.beta,
                                                                         y.alpha + y.beta))
    if a.utc is not None:
        assert math.isclose(a.utc.a0, b.utc.a0, rel_tol=1e-9)
        assert math.isclose(a.utc.a1, b.utc.a1, rel_tol=1e-8)
        assert (a.utc.tot, a.utc.wnt, a.utc.dt_ls, a.utc.dt_lsf, a.utc.wn_lsf, a.utc.dn) == \
            (b.utc.tot, b.utc.wnt, b.utc.dt_ls, b.utc.dt_lsf, b.utc.wn_lsf, b.utc.dn)
    else:
        assert b.utc is None


def _synthetic_epochs() -> list[Epoch]:
    t0 = GPSTime(2149, 475200.5)
    eps = []
    for k in range(5):
        ep = Epoch(t0 + 0.2 * k, flag=1 if k == 3 else 0,
                   clock_offset_s=1.234567890123e-4 if k % 2 else math.nan)
        d = 1000.0 * k
        ep.add("G05", SignalObs("1C", pr=21345678.1234 + d, cp=112233445.6789 + d, dop=-1234.567,
                                cn0=45.25, lli=1 if k == 2 else 0, ssi=7))
        ep.add("G05", SignalObs("2L", pr=21345680.5, cp=87456123.25, cn0=39.0, lli=2, ssi=6))
        ep.add("R05", SignalObs("1C", pr=19876543.21, cp=106123456.789, dop=2345.5, cn0=48.0),
               glo_fcn=-3)
        ep.add("R05", SignalObs("2P", pr=19876545.0, cp=82540000.125), glo_fcn=-3)
        ep.add("R12", SignalObs("1P", pr=22000000.0, cn0=30.5), glo_fcn=6)
        ep.add("E11", SignalObs("1C", pr=25000000.001, cp=131000000.002, cn0=40.0))
        ep.add("E11", SignalObs("5Q", pr=25000001.5, cp=97800000.5, dop=-10.25))
        ep.add("E11", SignalObs("7Q", pr=25000002.5, cp=100400000.75))
        ep.add("C06", SignalObs("2I", pr=37000000.125, cp=192600000.5, cn0=35.0, ssi=5))
        ep.add("C06", SignalObs("7I", pr=37000001.25, cp=148900000.25))
        if k != 1:  # a satellite that comes and goes
            ep.add("C30", SignalObs("1P", pr=23000000.0, cp=120800000.0))
            ep.add("C30", SignalObs("5P", pr=23000001.0))
        ep.add("J02", SignalObs("1C", pr=38000000.0, cp=199600000.0, cn0=41.0))
        eps.append(ep)
    return eps


def test_obs_roundtrip_synthetic_multi_gnss(tmp_path):
    eps = _synthetic_epochs()
    info = RinexObsHeader(marker_name="DECK", receiver_type="U-BLOX ZED-F9P",
                          antenna_type="HXCGPS500 NONE", approx_pos=(1.0e6, -2.0e6, 5.5e6),
                          antenna_delta_hen=(0.1234, 0.0, 0.0))
    out = tmp_path / "syn.rnx"
    h = write_rinex_obs(out, eps, info)
    assert h.obs_types["R"] == ["C1C", "L1C", "D1C", "S1C", "C1P", "S1P", "C2P", "L2P"]
    assert h.obs_types["C"] == ["C1P", "L1P", "C2I", "L2I", "S2I", "C5P", "C7I", "L7I"]
    assert h.glo_fcn == {"R05": -3, "R12": 6} and h.interval == 0.2
    b = read_rinex_obs(out)
    assert b.rejects == []
    assert b.header.glo_fcn == {"R05": -3, "R12": 6}
    assert b.header.approx_pos == info.approx_pos and b.header.marker_name == "DECK"
    assert b.header.time_first - eps[0].time == 0 and abs(b.header.time_last - eps[-1].time) < 1e-9
    assert assert_epochs_equal(eps, b.epochs) == sum(e.n_signals for e in eps)
    # F14.3 rounding of a value with more decimals: 21345678.1234 -> 21345678.123
    assert b.epochs[0].sats["G05"].signals["1C"].pr == 21345678.123


def _synthetic_store() -> EphemerisStore:
    s = EphemerisStore()
    kep = dict(sqrt_a=5153.6, e=0.0123456789012, i0=0.96, omega0=-2.1, omega=0.8, m0=1.7,
               delta_n=4.1e-9, idot=2.0e-10, omega_dot=-7.9e-9, cuc=-2.0e-6, cus=9.1e-6,
               crc=215.03125, crs=-36.84375, cic=-2.2e-7, cis=-2.6e-8, af0=7.376e-4,
               af1=-8.98e-12, af2=0.0, tgd=4.656612873077e-9, health=0, ura_m=2.0)
    toe = GPSTime(2149, 475200.0)
    s.add(KeplerEphemeris(sat="G01", iode=63, iodc=63, toe=toe, toc=toe, toe_sys=475200.0,
                          fit_h=4.0, **kep))
    s.add(KeplerEphemeris(sat="J02", iode=12, iodc=524, toe=toe, toc=toe, toe_sys=475200.0,
                          fit_h=2.0, **{**kep, "ura_m": math.nan}))
    s.add(KeplerEphemeris(sat="E12", iode=102, iodc=102, toe=toe, toc=toe, toe_sys=475200.0,
                          data_source=258, **kep))  # F/NAV: no BGD E5b/E1 (NaN)
    s.add(KeplerEphemeris(sat="E11", iode=101, iodc=101, toe=toe, toc=toe, toe_sys=475200.0,
                          data_source=517, **{**kep, "tgd": 1.1e-9, "ura_m": 3.12}, tgd2=1.3e-9))
    bdt = GPSTime(2149, 475214.0)
    for sat in ("C01", "C30"):
        s.add(KeplerEphemeris(sat=sat, iode=1, iodc=1, toe=bdt, toc=bdt, toe_sys=475200.0,
                              tgd2=-1.04e-8, **kep))
    # A BeiDou toe across the week boundary: BDT Sat 23:59:50 = GPST Sun 00:00:04.
    s.add(KeplerEphemeris(sat="C20", iode=3, iodc=3, toe=GPSTime(2150, 4.0),
                          toc=GPSTime(2150, 4.0), toe_sys=604790.0, tgd2=0.0, **kep))
    for sat, fcn, hh in (("R03", -4, 12), ("R17", 6, 23)):
        toe_utc = dt.datetime(2021, 3, 19, hh, 15)
        s.add(GlonassEphemeris(
            sat=sat, iode=((hh * 3600 + 900 + 10800) % 86400) // 900, fcn=fcn,
            toe=GPSTime.from_utc(toe_utc), tof=GPSTime.from_utc(toe_utc - dt.timedelta(minutes=15)),
            pos=(-8368145.99609, 7625522.46094, 23171751.4648),
            vel=(362.098693848, 599.67, -2764.7),
            acc=(9.313225746e-7, -1.862645149e-6, 0.0), taun=-1.635253429410e-4,
            gamn=3.637978807090e-12, health=0, age_d=2))
    s.iono = KlobucharParams((1.118e-8, 7.451e-9, -5.96e-8, -5.96e-8), (90110.0, 0.0, -196600.0,
                                                                          -65540.0))
    s.iono_bds = KlobucharParams((2.0e-8, 1.0e-8, -6.0e-8, 1.2e-7), (122880.0, 16384.0, -262144.0,
                                                                       262144.0))
    s.utc = UtcParams(a0=1.862645149231e-9, a1=2.664535259100e-15, tot=61440.0, wnt=2149, dt_ls=18,
                      wn_lsf=1929, dn=7, dt_lsf=18)
    return s


def test_nav_roundtrip_synthetic_all_systems(tmp_path):
    a = _synthetic_store()
    out = tmp_path / "syn.nav"
    assert write_rinex_nav(out, a) == len(a) == 9
    text = out.read_text()
    # BeiDou epochs are BDT in the file; GLONASS epochs UTC.
    assert "C01 2021 03 19 12 00 00" in text and "R03 2021 03 19 12 15 00" in text
    assert "C20 2021 03 20 23 59 50" in text
    b = read_rinex_nav(out)
    assert b.rejects == [] and b.records == {"G": 1, "J": 1, "E": 2, "C": 3, "R": 2}
    _assert_stores_equal(a, b.store)


@pytest.mark.parametrize("rel", ["pygnssutils/pygpsdata_testobsnavdata.log",
                                 "rtklib/rcvraw/testglo.rtcm3"])
def test_convert_binary_logs_roundtrip(shared, tmp_path, rel):
    """UBX RAWX / RTCM 1004+1012 epochs written as RINEX 3.04 and read back: every value RINEX can
    carry comes back (LLI only travels with a phase; all-NaN signals have nothing to write)."""
    from gnss.io.reader import read_log

    d = read_log(shared(rel))
    assert d.epochs and len(d.nav)
    write_rinex_obs(tmp_path / "o.rnx", d.epochs)
    b = read_rinex_obs(tmp_path / "o.rnx")
    assert b.rejects == [] and b.n_epochs == len(d.epochs)
    n = 0
    for ea, eb in zip(d.epochs, b.epochs):
        assert abs(ea.time - eb.time) < 1e-6
        for sat, so in ea.sats.items():
            for code, x in so.signals.items():
                vals = (x.pr, x.cp, x.dop, x.cn0)
                if all(math.isnan(v) for v in vals):
                    continue
                y = eb.sats[sat].signals[code]
                for u, v in zip(vals, (y.pr, y.cp, y.dop, y.cn0)):
                    assert _same(u, v, abs_=5e-4 + 1e-9), (sat, code)
                if not math.isnan(x.cp):
                    assert y.lli == x.lli
                if so.glo_fcn is not None:
                    assert eb.sats[sat].glo_fcn == so.glo_fcn
                n += 1
    assert n > 1000
    write_rinex_nav(tmp_path / "n.rnx", d.nav)
    nb = read_rinex_nav(tmp_path / "n.rnx")
    assert nb.rejects == [] and len(nb.store) == len(d.nav)
    _assert_stores_equal(d.nav, nb.store)
