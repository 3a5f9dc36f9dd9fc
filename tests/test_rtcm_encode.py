"""RTCM3 encoder: bytes through our framer/decoder and through pyrtcm give back every value
within the format's resolution; ephemerides give back the same orbit."""

import math
from dataclasses import replace

import numpy as np
import pytest
from pyrtcm import RTCMReader, parse_msm

from gnss.io.crc import crc24q
from gnss.io.framing import Framer
from gnss.io.nav.rtcm_eph import ephemeris_from_rtcm
from gnss.io.reader import StreamDecoder
from gnss.io.rtcm.encode import (RtcmEncoder, encode_1013, encode_ephemeris, encode_msm, encode_station,
                                 frame, lock_indicator, lock_indicator_ext, msm_epoch_field)
from gnss.io.rtcm.msm import RANGE_MS, _LOCK_EXT_MS, _LOCK_IND_MS
from gnss.models.orbit import satellite_states
from gnss.obs import CLIGHT, LLI_HALF_CYCLE, Epoch, SatObs, SignalObs, carrier_frequency
from gnss.sim.constellation import galileo_fnav, make_constellation
from gnss.sim.observations import ObservationSimulator
from gnss.sim.receiver import ErrorModel
from gnss.time import GPSTime

from synth_gnss import kepler_eph

T0 = GPSTime(2410, 36000.0)
SITE = np.array([2812594.9648, 516207.7735, 5682113.4902])


@pytest.fixture(scope="module")
def sim_epochs():
    const = make_constellation(T0, "GECR", seed=2)
    sim = ObservationSimulator(const, {"a": SITE}, ErrorModel(slip_rate=0.02, half_cycle_s=3.0,
                                                               outage_rate=0.01), seed=2)
    eps = [se.epoch for se in sim.run(T0, 12)["a"]]
    # QZSS: the GPS satellites 1..4 re-labelled J01..J04 on 1C + 2L
    for ep in eps:
        for s in [s for s in ep.sats if s[0] == "G"][:4]:
            so = ep.sats[s]
            ep.sats[f"J{int(s[1:]) % 10 + 1:02d}"] = SatObs(
                f"J{int(s[1:]) % 10 + 1:02d}",
                {"1C": replace(so.signals["1C"]), "2L": replace(so.signals["2W"], code="2L")})
    return const, eps


def _decode(data: bytes):
    dec = StreamDecoder(T0)
    objs = dec.feed(data) + dec.finish()
    assert not dec.framer.rejects
    assert not dec.problems()
    return dec, objs


def _lam(sat, code, so):
    return CLIGHT / carrier_frequency(sat, code, so.glo_fcn)


@pytest.mark.parametrize("msm", [7, 4])
def test_msm_roundtrip_through_our_decoder(sim_epochs, msm):
    _, eps = sim_epochs
    enc = RtcmEncoder(33, msm)
    data = b"".join(enc.epoch(ep) for ep in eps)
    dec, objs = _decode(data)
    out = [o for o in objs if isinstance(o, Epoch)]
    assert len(out) == len(eps)
    pr_tol = 2.0 ** (-30 if msm == 7 else -25) * RANGE_MS + 1e-9
    ph_tol = 2.0 ** (-32 if msm == 7 else -30) * RANGE_MS + 1e-9
    n = 0
    for a, b in zip(eps, out):
        assert b.time == a.time and b.station_id == 33
        assert set(b.sats) == set(a.sats)
        for sat, sig in a.iter_signals():
            d = b.signal(sat, sig.code)
            lam = _lam(sat, sig.code, a.sats[sat])
            assert abs(d.pr - sig.pr) <= pr_tol
            if msm == 4 and sat[0] == "R":
                # MSM4 carries no frequency channel: without 1020 the phase has no wavelength
                assert math.isnan(d.cp)
                continue
            assert abs(d.cp - sig.cp) * lam <= ph_tol
            if msm == 7:
                assert abs(d.dop - sig.dop) * lam <= 0.5e-4 + 1e-9
                assert d.cn0 == sig.cn0                   # the simulator gives 1/16 dB-Hz
            else:
                assert math.isnan(d.dop) and d.cn0 == round(sig.cn0)
            assert d.lock_s <= sig.lock_s + 1e-9
            assert d.lli == sig.lli                       # slips seen through the lock times
            if sat[0] == "R":
                assert b.sats[sat].glo_fcn == a.sats[sat].glo_fcn
            n += 1
    assert n > 500
    assert sum(1 for ep in out for _, s in ep.iter_signals() if s.slip) > 0
    assert sum(1 for ep in out for _, s in ep.iter_signals() if s.lli & LLI_HALF_CYCLE) > 0


@pytest.mark.parametrize("msm", [7, 4])
def test_msm_agrees_with_pyrtcm(sim_epochs, msm):
    _, eps = sim_epochs
    ep = eps[-1]
    fr = Framer()
    frames = [f.data for f in fr.feed(RtcmEncoder(5, msm).epoch(ep))]
    assert [f.kind for f in fr.finish()] == []
    f_pr, f_ph, f_cn = ("DF405", "DF406", "DF408") if msm == 7 else ("DF400", "DF401", "DF403")
    pr_tol = 2.0 ** (-30 if msm == 7 else -25) * RANGE_MS + 1e-9
    ph_tol = 2.0 ** (-32 if msm == 7 else -30) * RANGE_MS + 1e-9
    systems = set()
    for k, raw in enumerate(frames):
        assert crc24q(raw) == 0                           # CRC over message + CRC vanishes
        m = RTCMReader.parse(bytes(raw))
        meta, sats, cells = parse_msm(m)
        assert m.DF393 == (1 if k < len(frames) - 1 else 0)
        sysc = {"107": "G", "108": "R", "109": "E", "112": "C", "111": "J"}[m.identity[:3]]
        assert int(m.identity[3]) == msm
        systems.add(sysc)
        assert meta["epoch"] == msm_epoch_field(sysc, ep.time) % (1 << 27 if sysc == "R" else 1 << 30)
        rough = {c["PRN"]: c["DF397"] + c["DF398"] for c in sats}
        for c in cells:
            prn = int(c["CELLPRN"])
            sat = f"{sysc}{prn - 192 if sysc == 'J' else prn:02d}"   # pyrtcm: QZSS as 193..
            sig = ep.signal(sat, c["CELLSIG"])
            lam = _lam(sat, sig.code, ep.sats[sat])
            r = rough[c["CELLPRN"]]
            assert abs((r + c[f_pr]) * RANGE_MS - sig.pr) < pr_tol
            assert abs((r + c[f_ph]) * RANGE_MS - sig.cp * lam) < ph_tol
            assert c[f_cn] == (sig.cn0 if msm == 7 else round(sig.cn0))
            assert c["DF420"] == int(bool(sig.lli & LLI_HALF_CYCLE))
            if msm == 7:
                rate = next(x for x in sats if x["PRN"] == c["CELLPRN"])["DF399"] + c["DF404"]
                assert abs(rate + sig.dop * lam) <= 0.5e-4 + 1e-9
    assert systems == {"G", "R", "E", "C", "J"}


def test_glonass_epoch_time_and_day():
    t = GPSTime(2410, 3 * 86400 + 22 * 3600.0 + 12.5)   # Wednesday 22:00 GPST = Thu 00:59 MSK
    v = msm_epoch_field("R", t)
    assert v >> 27 == 4
    assert (v & ((1 << 27) - 1)) == round((22 * 3600 + 12.5 - 18 + 10800 - 86400) * 1000)
    assert msm_epoch_field("C", t) == round((t.tow - 14.0) * 1000)


def test_epochs_across_the_week_rollover():
    # BeiDou time is 14 s behind: its MSM epoch field belongs to the previous week for 14 s
    t_start = GPSTime(2411, 0.0) - 3.0
    const = make_constellation(t_start, "GECR", seed=5)
    sim = ObservationSimulator(const, {"a": SITE}, ErrorModel(), seed=5)
    sims = [sim.step(t_start + k)["a"] for k in range(8)]
    assert msm_epoch_field("C", sims[4].epoch.time) == (604800 - 13) * 1000
    data = encode_1013(3, t_start) + b"".join(RtcmEncoder(3, 7).epoch(se.epoch) for se in sims)
    dec = StreamDecoder()
    objs = dec.feed(data) + dec.finish()
    assert not dec.problems()
    out = [o for o in objs if isinstance(o, Epoch)]
    assert [o.time for o in out] == [se.epoch.time for se in sims]
    assert all(set(o.sats) == set(se.epoch.sats) for o, se in zip(out, sims))


def test_more_than_64_cells_split_and_merge(sim_epochs):
    _, eps = sim_epochs
    ep = Epoch(T0)
    for prn in range(1, 21):          # 20 satellites x 4 signals = 80 cells
        for code in ("1C", "1W", "2W", "2L"):
            ep.add(f"G{prn:02d}", SignalObs(code, pr=2.1e7 + prn * 1e4, cp=1.1e8 + prn,
                                            dop=100.0, cn0=40.0, lock_s=10.0))
    data = RtcmEncoder(1, 7, "G").epoch(ep)
    frames = list(Framer().feed(data))
    assert len(frames) == 2
    _, objs = _decode(data)
    out = [o for o in objs if isinstance(o, Epoch)]
    assert len(out) == 1 and out[0].n_signals == 80
    with pytest.raises(ValueError, match="64 cells"):
        encode_msm(ep, "G")


def test_lock_time_indicators_match_the_standard():
    # RTCM 10403.3 table 3.5-76 fixes points of DF407, table 3.5-74 of DF402
    assert [lock_indicator_ext(t) for t in (0, 63, 64, 65, 66, 127, 128, 131, 256, 67108864)] == \
        [0, 63, 64, 64, 65, 95, 96, 96, 128, 704]
    for i in range(705):
        assert lock_indicator_ext(_LOCK_EXT_MS[i]) == i
        if i < 704:
            assert lock_indicator_ext(_LOCK_EXT_MS[i + 1] - 1) == i
    assert [lock_indicator(t) for t in (0, 31, 32, 63, 64, 1000, 524287, 524288, 1e9)] == \
        [0, 0, 1, 1, 2, 5, 14, 15, 15]
    for i in range(16):
        assert lock_indicator(_LOCK_IND_MS[i]) == i


def test_lock_restarts_on_lli_even_when_the_input_lock_grows():
    enc = RtcmEncoder(1, 7, "G")
    data = b""
    for k in range(5):
        ep = Epoch(T0 + k)
        ep.add("G01", SignalObs("1C", pr=2.1e7, cp=1.1e8 + k, dop=1.0, cn0=40.0,
                                lock_s=100.0 + k, lli=1 if k == 3 else 0))
        data += enc.epoch(ep)
    _, objs = _decode(data)
    lli = [o.signal("G01", "1C").lli for o in objs if isinstance(o, Epoch)]
    assert lli == [0, 0, 0, 1, 0]


def test_lock_without_input_lock_time_restarts_after_a_gap():
    enc = RtcmEncoder(1, 7, "G")
    data = b""
    for k in (0, 1, 2, 3, 6, 7):                  # the signal is missing at 4 and 5
        ep = Epoch(T0 + k)
        ep.add("G01", SignalObs("1C", pr=2.1e7, cp=1.1e8 + k, dop=1.0, cn0=40.0))
        data += enc.epoch(ep)
    _, objs = _decode(data)
    eps = [o for o in objs if isinstance(o, Epoch)]
    assert [o.signal("G01", "1C").lli for o in eps] == [0, 0, 0, 0, 1, 0]
    want = [_LOCK_EXT_MS[lock_indicator_ext(ms)] / 1e3 for ms in (0, 1e3, 2e3, 3e3, 0, 1e3)]
    assert [o.signal("G01", "1C").lock_s for o in eps] == want


def test_station_and_1013():
    data = encode_1013(9, T0) + encode_station(9, SITE) + encode_station(9, SITE, 1.2345)
    dec, objs = _decode(data)
    st = dec.rtcm.stations[9]
    assert np.allclose(st.ecef, SITE, atol=1e-4) and st.antenna_height_m == pytest.approx(1.2345)
    assert dec.rtcm.clock == T0 and dec.rtcm.clock_exact
    m = RTCMReader.parse(encode_station(9, SITE))
    assert (m.DF025, m.DF026, m.DF027, m.DF003) == pytest.approx((*SITE, 9))
    with pytest.raises(ValueError, match="DF025"):
        encode_station(9, (1e8, 0.0, 0.0))


def _orbit_diff(a, b, t0):
    d, dc = 0.0, 0.0
    for dt in np.arange(-7200.0, 7201.0, 900.0):
        sa, sb = satellite_states([a], t0, dt), satellite_states([b], t0, dt)
        d = max(d, float(np.linalg.norm(sa.pos - sb.pos)))
        dc = max(dc, float(abs(sa.clk - sb.clk)[0]))
    return d, dc


@pytest.mark.parametrize("sat,msg", [("G07", 1019), ("E11", 1046), ("E11", 1045), ("J02", 1044),
                                     ("C23", 1042)])
def test_ephemeris_roundtrip(sat, msg):
    const = make_constellation(T0, sat[0], seed=3)
    eph = const.ephemeris(sat, T0)
    if msg == 1045:
        eph = galileo_fnav(eph)
    raw = encode_ephemeris(eph, "fnav" if msg == 1045 else "inav")
    assert crc24q(raw) == 0
    m = RTCMReader.parse(raw)
    assert int(m.identity) == msg
    back = ephemeris_from_rtcm(m, T0)
    # the simulator quantises to the broadcast resolution: every field comes back equal
    for f in ("sqrt_a", "e", "i0", "omega0", "omega", "m0", "delta_n", "idot", "omega_dot",
              "cuc", "cus", "crc", "crs", "cic", "cis", "af0", "af1", "af2", "tgd", "toe_sys"):
        assert getattr(back, f) == pytest.approx(getattr(eph, f), rel=1e-12, abs=1e-20), f
    assert (back.sat, back.iode, back.toe, back.toc, back.health) == \
        (eph.sat, eph.iode, eph.toe, eph.toc, eph.health)
    assert back.ura_m == pytest.approx(eph.ura_m)
    d, dc = _orbit_diff(eph, back, T0)
    assert d < 1e-6 and dc < 1e-15
    # pyrtcm's own reading of a few fields (independent of our ephemeris code)
    sqa = {1019: "DF092", 1042: "DF504", 1044: "DF441", 1045: "DF303", 1046: "DF303"}[msg]
    assert getattr(m, sqa) == pytest.approx(eph.sqrt_a, rel=1e-12)


def test_unquantised_ephemeris_within_format_resolution():
    # Values off the broadcast grid come back within half a resolution step; the orbit then
    # differs by the broadcast format's own quantisation (cm at toe, <0.15 m and a few 1e-10 s over +-2 h).
    eph = kepler_eph("G12", omega0=1.0, m0=0.3, toe=T0, iode=17, iodc=17)
    back = ephemeris_from_rtcm(RTCMReader.parse(encode_ephemeris(eph)), T0)
    half = {"sqrt_a": 2.0 ** -20, "e": 2.0 ** -34, "m0": math.pi * 2.0 ** -32,
            "omega0": math.pi * 2.0 ** -32, "delta_n": math.pi * 2.0 ** -44,
            "crc": 2.0 ** -6, "cuc": 2.0 ** -30, "af0": 2.0 ** -32, "af1": 2.0 ** -44}
    for f, h in half.items():
        assert abs(getattr(back, f) - getattr(eph, f)) <= h * (1 + 1e-9), f
    d, dc = _orbit_diff(eph, back, T0)
    sa, sb = satellite_states([eph], T0), satellite_states([back], T0)
    assert np.linalg.norm(sa.pos - sb.pos) < 0.05 and d < 0.15 and dc < 5e-10


def test_glonass_1020_roundtrip():
    const = make_constellation(T0, "R", seed=4)
    for sat in const.sats:
        eph = const.ephemeris(sat, T0)
        raw = encode_ephemeris(eph)
        m = RTCMReader.parse(raw)
        assert int(m.identity) == 1020 and m.DF038 == int(sat[1:]) and m.DF040 == eph.fcn + 7
        back = ephemeris_from_rtcm(m, None)          # N4/NT date it without a hint
        assert replace(back, source=eph.source) == eph
        d, dc = _orbit_diff(eph, back, T0)
        assert d == 0.0 and dc == 0.0
    with pytest.raises(ValueError, match="tb"):
        encode_ephemeris(replace(eph, toe=eph.toe + 60.0))


def test_bad_values_name_the_field():
    eph = kepler_eph("G12", omega0=1.0, m0=0.3, toe=T0, af0=0.01)
    with pytest.raises(ValueError, match="af0"):
        encode_ephemeris(eph)
    with pytest.raises(ValueError, match="no ephemeris encoder"):
        encode_ephemeris(replace(eph, sat="I01"))
    with pytest.raises(ValueError, match="1023"):
        frame(bytes(1024))
