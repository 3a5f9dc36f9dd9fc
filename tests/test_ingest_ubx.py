"""u-blox logs: RXM-RAWX observables checked against pyubx2's own decoding; NAV-PVT read."""

import math

import numpy as np
import pytest
from pyubx2 import UBXReader

from gnss.io.framing import Framer
from gnss.io.reader import read_log
from gnss.io.ubx import SIGNAL_CODE, UbxDecoder, decode_rawx
from gnss.obs import LLI_HALF_CYCLE


@pytest.mark.parametrize("rel,epochs,pvt", [
    ("pygnssutils/pygpsdata_testobsnavdata.log", 75, 0),
    ("pyubx2/pygpsdata-RXMRAWX.log", 14, 0),
    ("rtklibexplorer-gnss-imu/gnss_1730.ubx", 536, 536),
])
def test_rawx_epochs_and_counts(shared, rel, epochs, pvt):
    d = read_log(shared(rel))
    assert len(d.epochs) == epochs == d.messages["UBX RXM-RAWX"]
    assert len(d.pvt) == pvt
    assert d.rejected_bytes == 0
    ts = np.array([e.time.seconds for e in d.epochs])
    assert np.all(np.diff(ts) > 0)


def test_rawx_values_match_pyubx2(shared):
    data = shared("pygnssutils/pygpsdata_testobsnavdata.log").read_bytes()
    n = 0
    for f in Framer().feed(data):
        if f.data[2:4] != b"\x02\x15":
            continue
        t, leap, _, meas = decode_rawx(f.data[6:-2])
        ref = UBXReader.parse(f.data)
        assert t.week == ref.week and t.tow == pytest.approx(ref.rcvTow)
        for i, m in enumerate(meas, start=1):
            assert m["pr"] == getattr(ref, f"prMes_{i:02d}")
            assert m["cp"] == getattr(ref, f"cpMes_{i:02d}")
            assert m["do"] == pytest.approx(getattr(ref, f"doMes_{i:02d}"))
            assert m["cno"] == getattr(ref, f"cno_{i:02d}")
            assert m["lock"] == getattr(ref, f"locktime_{i:02d}")
            assert bool(m["trk"] & 2) == bool(getattr(ref, f"cpValid_{i:02d}"))
            n += 1
    assert n > 2000


def test_rawx_observation_model(shared):
    d = read_log(shared("pygnssutils/pygpsdata_testobsnavdata.log"))
    ep = d.epochs[0]
    assert ep.time.week == 2414 and ep.time.tow == pytest.approx(138487.999)
    assert ep.systems == {"G", "R", "E", "C"}
    g01 = ep.sats["G01"].signals["1C"]
    assert g01.pr == pytest.approx(20763485.05675401) and g01.cp == pytest.approx(109112856.698)
    # RAWX std indices scaled: prStd 3 -> 0.08 m, cpStd 1 -> 0.004 cycles
    assert g01.pr_std == pytest.approx(0.08) and g01.cp_std == pytest.approx(0.004)
    assert g01.lock_s == pytest.approx(64.5)
    # cpValid=0 -> no phase; no half-cycle flag where halfCyc is resolved
    g08 = ep.sats["G08"].signals["1C"]
    assert math.isnan(g08.cp) and not g01.lli & LLI_HALF_CYCLE
    # GLONASS frequency channel from freqId
    assert all(-7 <= so.glo_fcn <= 6 for s, so in ep.sats.items() if s[0] == "R")
    # dual frequency: the signal codes are RINEX 3
    codes = {c for so in ep.sats.values() for c in so.signals}
    assert codes <= set(SIGNAL_CODE.values()) and {"1C", "2I"} <= codes


def test_nav_pvt_time_and_position(shared):
    d = read_log(shared("rtklibexplorer-gnss-imu/gnss_1730.ubx"))
    p = d.pvt[0]
    assert p.lat_deg == pytest.approx(40.0966916, abs=1e-6) and p.fix_type == 3
    assert p.carr_soln == 2 and p.num_sv == 25
    # NAV-PVT is UTC; GPST = UTC + 18 s in 2025; the 4 Hz RAWX epochs line up to the ms
    assert min(abs(e.time - p.time) for e in d.epochs[:8]) < 0.01


def test_relposned_decoded_with_high_precision_parts():
    # u-blox F9 NAV-RELPOSNED v1 laid out by hand (pyubx2 cannot build the HP bytes)
    import struct
    from gnss.io.crc import ubx_checksum
    flags = 1 | 2 | 4 | (2 << 3) | (1 << 5)       # fixOK, diff, valid, carrSoln=2, isMoving
    payload = struct.pack("<BBHIiiiiiIbbbbIIIIIII", 1, 0, 3, 1000, 123, -45, 6, 131,
                          34010000, 0, 5, -3, 2, 4, 12, 20, 31, 20, 100000, 0, flags)
    body = bytes([0x01, 0x3C]) + struct.pack("<H", len(payload)) + payload
    raw = b"\xb5\x62" + body + bytes(ubx_checksum(body, 0, len(body)))
    (rp,) = UbxDecoder().decode(raw)
    # cm + 0.1 mm parts
    assert rp.ned == pytest.approx((1.2305, -0.4503, 0.0602), abs=1e-7)
    assert rp.length_m == pytest.approx(1.3104, abs=1e-7)
    assert rp.acc_ned == pytest.approx((0.0012, 0.0020, 0.0031), abs=1e-6)
    assert rp.heading_deg == pytest.approx(340.1)
    assert rp.fixed and rp.valid and rp.is_moving_base and rp.ref_station_id == 3


def test_corrupt_rawx_length_is_a_problem_not_a_crash():
    dec = UbxDecoder()
    # a RAWX whose numMeas disagrees with its length, with a valid checksum
    payload = bytes(16)
    payload = payload[:11] + bytes([3]) + payload[12:]
    body = bytes([0x02, 0x15, len(payload), 0]) + payload
    from gnss.io.crc import ubx_checksum
    ck = ubx_checksum(body, 0, len(body))
    frame = b"\xb5\x62" + body + bytes(ck)
    assert dec.decode(frame, offset=77) == []
    assert dec.problems and dec.problems[0][0] == 77 and "numMeas" in dec.problems[0][1]
