"""RTCM3 logs of ../shared/data read completely and correctly (independent checks: pyrtcm's own
framing and field decoding, the 1005/1006 coordinates in the data README, epoch continuity)."""

import io
from collections import Counter

import numpy as np
import pytest
from pyrtcm import RTCMReader

from gnss.io.framing import Framer
from gnss.io.reader import read_log
from gnss.io.rtcm.msm import decode_msm, msm_kind
from gnss.time import GPSTime, parse_time_hint

SW = "swift-gnss-converters/"
STR17_ECEF = (-4467102.3061, 2683039.5304, -3666949.9820)
STR24_ECEF = (-4467074.3577, 2683011.9038, -3667008.2845)


def pyrtcm_counts(path) -> Counter:
    c: Counter = Counter()
    for raw, _ in RTCMReader(io.BytesIO(path.read_bytes()), quitonerror=0, parsed=False):
        c[f"RTCM {(raw[3] << 4) | (raw[4] >> 4)}"] += 1
    return c


@pytest.fixture(scope="module")
def str17():
    from conftest import shared_file
    return read_log(shared_file(SW + "week-rollover-STR17.rtcm3"))


@pytest.fixture(scope="module")
def str24():
    from conftest import shared_file
    return read_log(shared_file(SW + "week-rollover-STR24.rtcm3"))


@pytest.mark.parametrize("rel", [
    SW + "week-rollover-STR17.rtcm3", SW + "week-rollover-STR24.rtcm3",
    SW + "dropped-packets-STR24.rtcm3", SW + "missing-beidou-STR17.rtcm3", SW + "trimble.rtcm",
    SW + "msm7.rtcm", SW + "sept.rtcm", SW + "mixed-msm-legacy.rtcm", SW + "eph.rtcm",
    "rtklib/rcvraw/GMSD7_20121014.rtcm3", "rtklib/rcvraw/testglo.rtcm3",
    "pyrtcm/pygpsdata-NTRIP-USCL00CHL0.log", "pygnssutils/pygpsdata-rtcm3.log",
])
def test_every_rtcm_message_is_counted_like_pyrtcm(shared, rel):
    p = shared(rel)
    d = read_log(p)
    ours = Counter({k: v for k, v in d.messages.items() if k.startswith("RTCM")})
    assert ours == pyrtcm_counts(p)
    # every byte is in a verified frame or in a reported reject range
    assert d.rejected_bytes < 0.01 * d.size


def test_str17_epochs_dated_across_the_week_rollover(str17):
    ts = np.array([e.time.seconds for e in str17.epochs])
    assert len(str17.epochs) == 1126 == str17.messages["RTCM 1077"]
    assert str17.epochs[0].time.iso() == "2018-07-14T23:50:18.000"
    assert str17.epochs[-1].time.iso() == "2018-07-15T00:09:03.000"
    assert np.all(np.diff(ts) == 1.0)
    assert str17.epochs[-1].time.week == 2010 and str17.epochs[0].time.week == 2009
    # the 14 BeiDou epochs written without the week wrap are recovered, not misdated
    assert all(e.systems == set("GRECJ") for e in str17.epochs)
    assert not [p for p in str17.problems if "MSM epoch" in p.reason]


def test_str24_epochs_complete(str24):
    assert len(str24.epochs) == 1134
    ts = np.array([e.time.seconds for e in str24.epochs])
    assert np.all(np.diff(ts) == 1.0)
    assert str24.epochs[0].time.iso() == "2018-07-14T23:50:09.000"
    # one epoch misses its GPS MSM (1074 count is one short): kept with the four other systems
    assert Counter(len(e.systems) for e in str24.epochs) == {5: 1133, 4: 1}


def test_station_positions_match_the_published_1006(str17, str24):
    assert str17.station_ecef == pytest.approx(STR17_ECEF, abs=1e-4)
    assert str24.station_ecef == pytest.approx(STR24_ECEF, abs=1e-4)
    b = np.subtract(STR24_ECEF, STR17_ECEF)
    assert np.linalg.norm(b) == pytest.approx(70.310, abs=5e-4)
    st = next(iter(str17.stations.values()))
    assert "ASH701945C_M" in st.antenna and "POLARX5" in st.receiver


def test_simultaneous_stations_ranges_agree_with_the_baseline_geometry(str17, str24):
    """STR17 and STR24 (70.31 m apart, recorded simultaneously) see the same satellites at the
    same epochs. For each common signal, the pseudorange single difference minus the geometric
    range difference (broadcast orbits, 1006 positions) is the receivers' clock difference plus
    a per-system/per-signal bias: after removing its median over satellites it must be metres
    at most (the raw single differences themselves spread over tens of metres)."""
    from gnss.models.orbit import geometric_range, select_ephemerides, transmit_states

    a = {e.time: e for e in str17.epochs}
    nav = str24.nav
    nav.merge(str17.nav)
    r17, r24 = np.array(STR17_ECEF), np.array(STR24_ECEF)
    spread_raw, resid = [], []
    for e24 in str24.epochs[::50]:
        e17 = a.get(e24.time)
        if e17 is None:          # STR24 starts 9 s before STR17
            continue
        assert len(set(e17.sats) & set(e24.sats)) >= 25
        for sysl, code in (("G", "1C"), ("E", "1C"), ("C", "2I"), ("R", "1C")):
            sats, sd = [], []
            for sat, so in e24.sats.items():
                s24, s17 = so.signals.get(code), e17.signal(sat, code)
                if sat[0] == sysl and s24 and s17 and s24.pr == s24.pr and s17.pr == s17.pr:
                    sats.append(sat)
                    sd.append(s24.pr - s17.pr)
            if len(sats) < 4:
                continue
            ephs, _ = select_ephemerides(nav, sats, e24.time)
            keep = [i for i, e in enumerate(ephs) if e is not None]
            pr = np.array([e24.sats[sats[i]].signals[code].pr for i in keep])
            st = transmit_states([ephs[i] for i in keep], e24.time, pr)
            g24, _ = geometric_range(st.pos, r24)
            g17, _ = geometric_range(st.pos, r17)
            d = np.array(sd)[keep] - (g24 - g17)
            resid.extend(d - np.median(d))
            spread_raw.append(np.ptp(np.array(sd)[keep]))
    resid = np.abs(np.array(resid))
    assert len(resid) > 300
    assert np.percentile(resid, 95) < 3.0 and resid.max() < 15.0
    assert np.median(spread_raw) > 20.0      # the geometry term is really there and removed


def test_msm_cells_match_pyrtcm_field_decoding(shared):
    """Every cell of the first MSM of each type, our numpy decoder vs pyrtcm's scaled fields."""
    seen = set()
    for rel in (SW + "week-rollover-STR17.rtcm3", SW + "week-rollover-STR24.rtcm3",
                "pyrtcm/pygpsdata-NTRIP-USCL00CHL0.log"):
        data = shared(rel).read_bytes()
        for f in Framer().feed(data):
            p = f.data[3:-3]
            no = (p[0] << 4) | (p[1] >> 4)
            k = msm_kind(no)
            if not k or k[1] < 4 or no in seen:
                continue
            seen.add(no)
            m = decode_msm(p)
            r = RTCMReader.parse(f.data)
            msm67 = k[1] >= 6
            for c in range(len(m.cell_code)):
                i = int(m.cell_sat[c]) + 1
                assert m.cell_code[c] == getattr(r, f"CELLSIG_{c + 1:02d}")
                rough = getattr(r, f"DF397_{i:02d}") + getattr(r, f"DF398_{i:02d}")
                fpr = getattr(r, f"DF405_{c + 1:02d}" if msm67 else f"DF400_{c + 1:02d}")
                fph = getattr(r, f"DF406_{c + 1:02d}" if msm67 else f"DF401_{c + 1:02d}")
                if m.pr_m[c] == m.pr_m[c]:
                    assert m.pr_m[c] == pytest.approx((rough + fpr) * 299792.458, abs=1e-3)
                if m.phase_m[c] == m.phase_m[c]:
                    assert m.phase_m[c] == pytest.approx((rough + fph) * 299792.458, abs=1e-3)
                cn = getattr(r, f"DF408_{c + 1:02d}" if msm67 else f"DF403_{c + 1:02d}")
                assert (m.cn0[c] if m.cn0[c] == m.cn0[c] else 0) == pytest.approx(cn)
                if k[1] in (5, 7):
                    rr = getattr(r, f"DF399_{i:02d}") + getattr(r, f"DF404_{c + 1:02d}")
                    if m.rate_mps[c] == m.rate_mps[c]:
                        assert m.rate_mps[c] == pytest.approx(rr, abs=1e-6)
    assert {1077, 1087, 1097, 1117, 1127, 1074, 1084, 1094, 1114, 1124} <= seen


def test_observables_are_physical(str17):
    """Ranges of MEO satellites 19 000 - 26 000 km (GEO/IGSO up to 42 000 km); phase in cycles
    agrees with the pseudorange in metres to within the ambiguity offset drift; Doppler sign."""
    ep = str17.epochs[500]
    for sat, so in ep.sats.items():
        for code, s in so.signals.items():
            if s.pr == s.pr:
                assert 1.9e7 < s.pr < 4.2e7, (sat, code, s.pr)
            assert s.cn0 != s.cn0 or 0 < s.cn0 < 64  # PolaRx5 reports L2 P(Y) as low as 4 dB-Hz
    # phase-rate over 1 s matches Doppler (-lambda * doppler = range rate)
    e1, e2 = str17.epochs[500], str17.epochs[501]
    for sat in e1.sats:
        a, b = e1.signal(sat, "1C"), e2.signal(sat, "1C")
        if sat[0] == "G" and a and b and a.cp == a.cp and b.cp == b.cp and not b.slip:
            assert (b.cp - a.cp) == pytest.approx(-0.5 * (a.dop + b.dop), abs=2.0)


def test_glonass_channel_numbers_from_msm7(str17):
    fcn = {s: so.glo_fcn for e in str17.epochs[:5] for s, so in e.sats.items() if s[0] == "R"}
    assert fcn and all(v is not None and -7 <= v <= 6 for v in fcn.values())
    # R phases need the channel: present and finite
    ep = str17.epochs[10]
    assert any(sig.cp == sig.cp for s, so in ep.sats.items() if s[0] == "R"
               for sig in so.signals.values())


def test_truncated_msm7_file_with_10bit_week_dated_by_file_name(shared):
    d = read_log(shared("rtklib/rcvraw/GMSD7_20121014.rtcm3"))
    assert d.time_hint == GPSTime.from_datetime(__import__("datetime").datetime(2012, 10, 14))
    assert len(d.epochs) == 257 == d.messages["RTCM 1077"]
    assert d.epochs[0].time.to_datetime().year == 2012
    assert d.rejects[-1].reason == "truncated frame at end of data"
    assert d.rejects[-1].offset + d.rejects[-1].length == d.size


def test_legacy_1004_1012_with_glonass(shared):
    d = read_log(shared("rtklib/rcvraw/testglo.rtcm3"), parse_time_hint("2009-12-18"))
    assert len(d.epochs) == 186 == d.messages["RTCM 1004"]
    assert d.epochs[0].time.to_datetime().date().isoformat() == "2009-12-18"
    ep = d.epochs[20]
    assert {"G", "R"} <= ep.systems
    g = next(so for s, so in ep.sats.items() if s[0] == "G")
    assert {"1C", "2W"} <= set(g.signals) or {"1C", "2P"} <= set(g.signals)
    assert d.station_ecef == pytest.approx((-3869297.5138, 3436571.3345, 3717369.3757), abs=1e-3)


def test_legacy_log_without_hint_is_dated_in_the_past(shared, monkeypatch):
    """testglo (2009-12-18) has only 10-bit GPS weeks (1019) to date it by. The week nearest a
    fixed 2024 epoch was 2029-08-03, a date still to come; with it the GLONASS epochs (1012,
    GLONASS time of day) took 2029's leap seconds, 3 s off the GPS ones, and 186 epochs became
    372. Now the latest week not after today, as RTKLIB does: the hinted read's epochs. (Today
    is pinned to 2026-12-24: from 2029-08 on the rule, RTKLIB's too, dates it 2029.)"""
    import gnss.time

    monkeypatch.setattr(gnss.time, "current_week", lambda: 2450)
    d = read_log(shared("rtklib/rcvraw/testglo.rtcm3"))
    hinted = read_log(shared("rtklib/rcvraw/testglo.rtcm3"), parse_time_hint("2009-12-18"))
    assert len(d.epochs) == 186 == len(hinted.epochs)
    assert [e.time for e in d.epochs] == [e.time for e in hinted.epochs]
    assert all(e.sats.keys() == h.sats.keys() for e, h in zip(d.epochs, hinted.epochs))
    assert {"G", "R"} <= d.epochs[20].systems


def test_msm_without_any_date_is_reported_not_misdated(shared):
    d = read_log(shared(SW + "mixed-msm-legacy.rtcm"))
    assert d.epochs == []
    assert any("time hint" in p.reason for p in d.problems)
    d2 = read_log(shared(SW + "mixed-msm-legacy.rtcm"), parse_time_hint("2021-01-01"))
    assert len(d2.epochs) == 34


def test_epoch_closed_by_wall_clock_timeout_on_live_stream(shared):
    """A live stream whose last MSM of an epoch (multiple-message bit set) is followed by
    silence: the epoch is closed after the timeout instead of waiting for the next epoch."""
    from gnss.io.rtcm.decoder import RtcmDecoder

    data = shared(SW + "week-rollover-STR17.rtcm3").read_bytes()
    frames = Framer().feed(data[:200000])
    clock = [0.0]
    dec = RtcmDecoder(parse_time_hint("2018-07-14"), epoch_timeout_s=0.5,
                      wall_clock=lambda: clock[0])
    # feed up to and including the first GLONASS MSM of the 5th epoch (MMB set: more to come)
    n_ep = 0
    for f in frames:
        no = (f.data[3] << 4) | (f.data[4] >> 4)
        n_ep += sum(1 for o in dec.decode(f.data, f.offset) if type(o).__name__ == "Epoch")
        if n_ep == 4 and no == 1087:
            break
    assert dec.expire() == []          # not yet timed out
    clock[0] += 1.0
    (ep,) = dec.expire()
    assert ep.systems == {"G", "R"}
    assert dec.counts["epoch_closed_by_timeout"] == 1


def test_mixed_base_log_dated_by_ubx_nav_pvt(shared):
    """u-blox F9P base log: RTCM MSM7 with UBX NAV-PVT and NMEA interleaved; MSM carries no week,
    the NAV-PVT date in the same stream dates it."""
    d = read_log(shared("pygnssutils/pygpsdata-rtcm3.log"))
    assert len(d.epochs) == 158 == d.messages["RTCM 1077"]
    assert d.epochs[0].time.to_datetime().date() == d.pvt[0].time.to_datetime().date()
    assert abs(d.epochs[0].time - d.pvt[0].time) < 2.0
    assert d.messages["UBX NAV-PVT"] == 158 and sum(v for k, v in d.messages.items()
                                                     if k.startswith("NMEA")) > 4000
