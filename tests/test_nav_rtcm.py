"""RTCM3 ephemeris messages on real streams: field sanity, and the same satellite's orbit from
different messages (1045 vs 1046) and different receivers (STR24 vs STR17) at a common time."""

from __future__ import annotations

import datetime as dt
from collections import defaultdict

import numpy as np
import pytest
from pyrtcm import RTCMReader
from pyrtcm.rtcmtypes_core import RTCM_DATA_FIELDS
from pyrtcm.rtcmtypes_get import RTCM_PAYLOADS_GET

from gnss.io.crc import crc24q
from gnss.io.nav import ephemeris_from_rtcm
from gnss.models.ephemeris import GlonassEphemeris, KeplerEphemeris
from gnss.models.orbit import satellite_states
from gnss.time import GPSTime
from nav_helpers import orbit_norm_km, rtcm_messages

EPH_IDS = {"1019", "1020", "1042", "1044", "1045", "1046"}
STR_START = GPSTime.from_datetime(dt.datetime(2018, 7, 14, 23, 50))   # data README
SWIFT = "swift-gnss-converters"


def _decode(msgs, near):
    return [ephemeris_from_rtcm(m, near) for m in msgs]


def _sane(e, t_ref: GPSTime, max_age_h: float = 5.0):
    assert abs(e.toe - t_ref) < max_age_h * 3600, e
    if isinstance(e, GlonassEphemeris):
        assert 25300 < orbit_norm_km(e.pos) < 25700, e
        assert -7 <= e.fcn <= 6
        return
    # E14/E18 fly the eccentric orbit of the 2014 launch (a = 27977 km, e = 0.16)
    nominal = {"G": [5153.6], "E": [5440.6, 5289.3], "J": [6493.4],
               "C": [5282.6, 6493.4]}[e.sat[0]]
    assert min(abs(e.sqrt_a - n) for n in nominal) < 5.0, e
    e_max = 0.1 if e.sat[0] == "J" else (0.17 if e.sat in ("E14", "E18") else 0.03)
    assert 0 <= e.e < e_max, e
    assert 0 <= e.i0 < 1.1 and abs(e.omega0) <= np.pi and abs(e.m0) <= np.pi, e
    assert abs(e.af0) < 1e-2 and abs(e.tgd) < 1e-7, e
    assert abs(e.toc - e.toe) < 7200, e


def _positions(ephs, t: GPSTime) -> np.ndarray:
    return satellite_states(list(ephs), t).pos


def test_ntrip_log_one_of_each(shared):
    msgs = rtcm_messages(str(shared("pyrtcm/pygpsdata-NTRIP-USCL00CHL0.log")), EPH_IDS)
    assert sorted(m.identity for m in msgs) == ["1019", "1020", "1042", "1045", "1046"]
    near = GPSTime.from_datetime(dt.datetime(2024, 3, 13, 17))
    for m, e in zip(msgs, _decode(msgs, near)):
        _sane(e, near)
        assert e.source == f"RTCM {m.identity}"
    # without any hint the 10/12/13-bit weeks still resolve (most recent era)
    for e in _decode([m for m in msgs if m.identity != "1020"], None):
        assert e.toe.week == 2305


def test_eph_stream_all_messages_decode(shared):
    msgs = rtcm_messages(str(shared(f"{SWIFT}/eph.rtcm")), EPH_IDS)
    near = GPSTime.from_datetime(dt.datetime(2018, 8, 3, 15))
    ephs = _decode(msgs, near)
    assert all(e is not None for e in ephs)
    for e in ephs:
        _sane(e, near)
    got = defaultdict(set)
    for m, e in zip(msgs, ephs):
        got[m.identity].add(e.sat)
    assert len(got["1019"]) >= 25 and len(got["1020"]) >= 18 and len(got["1042"]) >= 10
    assert {s[0] for s in got["1042"]} == {"C"} and {s[0] for s in got["1044"]} == {"J"}
    geo = [e for e in ephs if isinstance(e, KeplerEphemeris) and e.is_beidou_geo]
    assert geo and all(abs(e.sqrt_a - 6493.4) < 5 for e in geo)
    # GEO at 42164 km over the equator near 80-160 deg E (BeiDou GEO slots)
    p = _positions(geo, near)
    r = np.linalg.norm(p, axis=1)
    assert np.all(np.abs(r - 42164e3) < 100e3)
    assert np.all(np.abs(p[:, 2]) < 0.1 * r)
    lon = np.degrees(np.arctan2(p[:, 1], p[:, 0]))
    assert np.all((lon > 55) & (lon < 165))


def test_glonass_without_date_needs_a_hint(shared):
    msgs = rtcm_messages(str(shared(f"{SWIFT}/eph.rtcm")), {"1020"})
    undated = [m for m in msgs if not m.DF131]
    assert undated
    with pytest.raises(ValueError, match="no N4/NT date"):
        ephemeris_from_rtcm(undated[0], None)
    dated = [m for m in msgs if m.DF131 and m.DF134]
    e = ephemeris_from_rtcm(dated[0], None)      # N4 + NT date it exactly, no hint needed
    assert e.toe.to_datetime().date() == dt.date(2018, 8, 3)
    # R20's messages carry N4 = 2 (2000-2003): with a hint the date still comes out right
    r20 = [m for m in msgs if m.DF038 == 20 and m.DF134 == 2]
    assert r20
    near = GPSTime.from_datetime(dt.datetime(2018, 8, 3))
    assert ephemeris_from_rtcm(r20[0], near).toe.to_datetime().date() == dt.date(2018, 8, 3)


@pytest.fixture(scope="module")
def str_ephs():
    from conftest import shared_file
    out = {}
    for name in ("STR24", "STR17"):
        path = shared_file(f"{SWIFT}/week-rollover-{name}.rtcm3")
        msgs = rtcm_messages(str(path), EPH_IDS)
        out[name] = [(m.identity, e) for m, e in zip(msgs, _decode(msgs, STR_START))]
    return out


def test_week_rollover_dates(str_ephs):
    for name, ephs in str_ephs.items():
        fresh = [e for _, e in ephs if abs(e.toe - STR_START) < 8 * 3600]
        # STR17 (Septentrio) also relays a few stored issues up to 3 days old (E12, E19, G23,
        # R21); nothing may be dated in the future
        assert len(fresh) >= 0.85 * len(ephs), name
        for ident, e in ephs:
            _sane(e, STR_START, max_age_h=8.0 if e in fresh else 80.0)
            assert e.toe - STR_START < 8 * 3600
        weeks = {e.toe.week for _, e in ephs}
        assert weeks <= {2009, 2010}
        # the 00:00 ephemerides after the rollover are dated week 2010, not the week before
        midnight = [e for _, e in ephs if e.sat[0] == "G" and e.toe_sys == 0.0]
        assert midnight and all(e.toe == GPSTime(2010, 0.0) for e in midnight)


def test_galileo_fnav_and_inav_orbits_agree(str_ephs):
    by = defaultdict(dict)
    for ident, e in str_ephs["STR24"]:
        if ident in ("1045", "1046"):
            by[(e.sat, e.iode)][ident] = e
    pairs = [(d["1045"], d["1046"]) for d in by.values() if len(d) == 2]
    assert len(pairs) >= 5
    f = [p[0] for p in pairs]
    i = [p[1] for p in pairs]
    t = STR_START + 600.0
    assert np.max(np.linalg.norm(_positions(f, t) - _positions(i, t), axis=1)) < 1.0
    for a, b in pairs:
        assert a.data_source == 258 and b.data_source == 517
        # the two clocks refer to different frequency pairs: they differ by ~ a BGD (ns)
        assert abs(a.af0 - b.af0) < 20e-9


def test_same_satellite_from_two_receivers(str_ephs):
    """STR24 (Trimble) and STR17 (Septentrio) relay the same broadcast: orbits must agree."""
    t = STR_START + 600.0
    for ident in ("1019", "1045", "1044", "1020"):
        a = {(e.sat, e.iode): e for i, e in str_ephs["STR24"] if i == ident}
        b = {(e.sat, e.iode): e for i, e in str_ephs["STR17"] if i == ident}
        common = sorted(set(a) & set(b))
        assert common, ident
        pa = _positions([a[k] for k in common], t)
        pb = _positions([b[k] for k in common], t)
        tol = 5.0 if ident == "1020" else 0.01
        assert np.max(np.linalg.norm(pa - pb, axis=1)) < tol, ident
        r = np.linalg.norm(pa, axis=1)
        if ident == "1020":
            assert np.all(np.abs(r - 25510e3) < 200e3), r
        else:
            # a Kepler orbit stays between perigee a(1-e) and apogee a(1+e)
            sma = np.array([a[k].sqrt_a ** 2 for k in common])
            ecc = np.array([a[k].e for k in common])
            assert np.all((r > sma * (1 - ecc) - 20e3) & (r < sma * (1 + ecc) + 20e3)), ident


def _patched(msg_raw: bytes, df: str, value: int) -> object:
    """Re-frame an RTCM message with one field replaced (CRC recomputed)."""
    ident = str((msg_raw[3] << 4) | (msg_raw[4] >> 4))
    pos = 0
    for name in RTCM_PAYLOADS_GET[ident]:
        size = RTCM_DATA_FIELDS[name][1]
        if name == df:
            break
        pos += size
    payload = bytearray(msg_raw[3:-3])
    nbits = len(payload) * 8
    v = int.from_bytes(payload, "big")
    mask = ((1 << size) - 1) << (nbits - pos - size)
    v = (v & ~mask) | ((value << (nbits - pos - size)) & mask)
    frame = bytes(msg_raw[:3]) + v.to_bytes(len(payload), "big")
    frame += crc24q(frame).to_bytes(3, "big")
    return RTCMReader.parse(frame)


def _first_raw(path, ident: str) -> bytes:
    with open(path, "rb") as f:
        for raw, m in RTCMReader(f, quitonerror=0):
            if m is not None and m.identity == ident:
                return raw
    raise AssertionError(ident)


@pytest.mark.parametrize("ident, df, value, field", [
    ("1019", "DF093", 0xFFFF, "toe"),
    ("1019", "DF009", 0, "satellite id"),
    ("1019", "DF092", 5, "sqrt_a"),
    ("1045", "DF304", 0x3FFF, "toe"),
    ("1042", "DF505", 0x1FFFF, "toe"),
    ("1020", "DF038", 0, "slot"),
    ("1020", "DF110", 0, "tb"),
])
def test_out_of_range_fields_raise(shared, ident, df, value, field):
    raw = _first_raw(shared(f"{SWIFT}/eph.rtcm"), ident)
    ok = RTCMReader.parse(raw)
    assert ephemeris_from_rtcm(ok, GPSTime.from_datetime(dt.datetime(2018, 8, 3))) is not None
    bad = _patched(raw, df, value)
    with pytest.raises(ValueError, match=field):
        ephemeris_from_rtcm(bad, GPSTime.from_datetime(dt.datetime(2018, 8, 3)))


def test_non_ephemeris_messages_give_none(shared):
    with open(shared(f"{SWIFT}/week-rollover-STR24.rtcm3"), "rb") as f:
        for _raw, m in RTCMReader(f, quitonerror=0):
            if m is not None and m.identity == "1006":
                assert ephemeris_from_rtcm(m, STR_START) is None
                return
    raise AssertionError("no 1006 in STR24")
