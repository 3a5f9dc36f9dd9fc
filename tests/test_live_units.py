"""coopland live, the parts without streams: SPECs, the NTRIP chunk decoder and request,
the base-epoch rule, pacing, raw-log rotation, outputs."""

from __future__ import annotations

import datetime as dt
import json
import math

import numpy as np
import pytest

from gnss.obs import Epoch
from gnss.time import GPSTime
from tools.live.matching import BaseMatcher
from tools.live.ntrip import Dechunker, request, sourcetable_mounts
from tools.live.rawlog import RawLog
from tools.live.spec import SpecError, parse_input, parse_output


def test_input_specs_parse_with_defaults():
    s = parse_input("serial:/dev/ttyACM0:115200")
    assert (s.kind, s.path, s.baud) == ("serial", "/dev/ttyACM0", 115200)
    assert parse_input("serial:/dev/ttyUSB1").baud == 115200
    s = parse_input("tcp://10.0.0.2:5000")
    assert (s.kind, s.host, s.port) == ("tcp", "10.0.0.2", 5000)
    s = parse_input("tcpsrv://:6000")
    assert (s.kind, s.host, s.port) == ("tcpsrv", "", 6000)
    assert parse_input("udp://:7000").port == 7000
    s = parse_input("ntrip://me:pa%40ss@caster.example/MOUNT1?v=1&gga=10")
    assert (s.user, s.password, s.host, s.port, s.mount, s.ntrip_version, s.gga_s) == \
        ("me", "pa@ss", "caster.example", 2101, "MOUNT1", 1, 10.0)
    assert parse_input("ntrip://h:2102/M").ntrip_version == 0
    s = parse_input("file:logs/a.rtcm3?speed=max")
    assert s.kind == "file" and math.isinf(s.speed) and not s.realtime
    assert parse_input("file:a.ubx?speed=10").speed == 10.0
    assert parse_input("file:a.ubx").speed == 1.0 and parse_input("file:a.ubx").realtime


def test_output_specs_formats_and_transports():
    assert (parse_output("file:out.pos").fmt, parse_output("file:out.pos").kind) == ("pos", "file")
    s = parse_output("nmea+tcpsrv://:2948")
    assert (s.fmt, s.kind, s.port) == ("nmea", "tcpsrv", 2948)
    s = parse_output("json+udp://127.0.0.1:5600")
    assert (s.fmt, s.kind, s.host) == ("json", "udp", "127.0.0.1")
    assert parse_output("stdout").kind == "stdout"
    assert parse_output("json+stdout").fmt == "json"
    assert parse_output("nmea+serial:/dev/ttyS1:38400").baud == 38400


def test_password_never_shown():
    s = parse_input("ntrip://alice:s3cr3t@127.0.0.1:2101/RTCM3")
    for text in (s.redacted(), str(s), repr(s)):
        assert "s3cr3t" not in text
    assert "alice:***@127.0.0.1:2101/RTCM3" in s.redacted()
    with pytest.raises(SpecError) as e:
        parse_input("ntrip://alice:s3cr3t@127.0.0.1:2101")  # no mount point
    assert "s3cr3t" not in str(e.value) and "alice:***@" in str(e.value)


@pytest.mark.parametrize("text,why", [
    ("bogus:thing", "no stream type"), ("tcp://nohost", "HOST:PORT"), ("tcpsrv://:99999", "port"),
    ("ntrip://host:2101", "mount"), ("file:x?speed=fast", "speed"), ("file:x?spead=1", "speed"),
    ("stdout", "output"), ("", "empty"), ("ntrip://h/M?v=3", "version"),
])
def test_bad_input_spec_names_it_and_lists_the_forms(text, why):
    with pytest.raises(SpecError) as e:
        parse_input(text)
    msg = str(e.value)
    assert repr(text) in msg and why in msg
    for form in ("serial:DEVICE[:BAUD]", "ntrip://", "file:PATH[?speed=1|10|max]", "tcpsrv://"):
        assert form in msg


def test_bad_output_spec():
    with pytest.raises(SpecError) as e:
        parse_output("kml+file:x.kml")
    assert "kml" in str(e.value) and "json" in str(e.value)
    with pytest.raises(SpecError):
        parse_output("ntrip://h:1/M")


def test_dechunker_any_split():
    body = b"".join(f"{len(p):x}\r\n".encode() + p + b"\r\n"
                    for p in (b"\xd3\x00\x13" + bytes(range(40)), b"x" * 300, b"\r\n\r\n"))
    body += b"0\r\n\r\n"
    want = b"\xd3\x00\x13" + bytes(range(40)) + b"x" * 300 + b"\r\n\r\n"
    for step in (1, 2, 7, 64, len(body)):
        d = Dechunker()
        got = b"".join(d.feed(body[i:i + step]) for i in range(0, len(body), step))
        assert got == want and d.ended
    with pytest.raises(ConnectionError):
        Dechunker().feed(b"zz\r\n")


def test_ntrip_request_versions():
    s = parse_input("ntrip://u:p@127.0.0.1:2101/M")
    v1, v2 = request(s, 1).decode(), request(s, 2).decode()
    assert v1.startswith("GET /M HTTP/1.0\r\n") and "Ntrip-Version" not in v1
    assert v2.startswith("GET /M HTTP/1.1\r\n") and "Ntrip-Version: Ntrip/2.0" in v2
    assert "Authorization: Basic dTpw" in v1 and v1.endswith("\r\n\r\n")
    assert sourcetable_mounts("STR;A;x\r\nCAS;c\r\nSTR;B;y\r\nENDSOURCETABLE") == ["A", "B"]


def _ep(t: float) -> Epoch:
    return Epoch(time=GPSTime.from_seconds(t))


def test_base_matcher_is_posts_rule_in_arrival_order():
    from gnss.rtk import match_base

    base_t = [100.0, 101.0, 102.0, 104.0, 105.0]   # 103 missing
    rover_t = [100.0, 100.5, 101.0, 102.0, 103.0, 104.002, 106.0]
    m = BaseMatcher()
    want = match_base(rover_t, base_t)
    got, bi = [], 0
    for t in rover_t:
        while bi < len(base_t) and not m.final_for(t):
            m.add(_ep(base_t[bi]))
            bi += 1
        b, matched = m.select(t)
        got.append(base_t.index(matched.time.seconds) if matched else -1)
    assert got == want
    # the 1 s interval makes 100.5 final on base 100 alone; 103 waits for 104
    m2 = BaseMatcher()
    for t in (100.0, 101.0):
        m2.add(_ep(t))
    assert m2.final_for(101.5) and not m2.final_for(102.0)
    assert not m2.add(_ep(100.5)) and m2.out_of_order == 1


def test_base_matcher_hands_a_base_epoch_once():
    m = BaseMatcher()
    m.add(_ep(10.0))
    b1, _ = m.select(10.0)
    b2, matched = m.select(10.5)
    assert b1 is not None and b2 is None and matched is b1


def test_raw_log_rotates_each_utc_hour(tmp_path):
    clock = [dt.datetime(2024, 5, 1, 11, 59, 58, tzinfo=dt.timezone.utc)]
    log = RawLog(tmp_path, "rover", now=lambda: clock[0])
    log.write(b"abc")
    clock[0] += dt.timedelta(seconds=1)
    log.write(b"def")
    clock[0] += dt.timedelta(seconds=2)   # 12:00:01
    log.write(b"ghi")
    log.close()
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["rover_20240501T115958Z.raw", "rover_20240501T120001Z.raw"]
    assert b"".join((tmp_path / n).read_bytes() for n in names) == b"abcdefghi"


def test_pacing_peeks_one_time_per_epoch(shared):
    from gnss.io.reader import read_log
    from tools.live.transports import epoch_bursts

    path = shared("swift-gnss-converters/week-rollover-STR24.rtcm3")
    with open(path, "rb") as f:
        bursts = list(epoch_bursts(f))
    assert b"".join(b for _, b in bursts) == path.read_bytes()
    times = [t for t, _ in bursts if t is not None]
    assert all(b > a for a, b in zip(times, times[1:]))   # across midnight too
    n = len(read_log(path).epochs)
    assert abs(len(times) - n) <= 1
    steps = np.diff(times)
    assert np.median(steps) == pytest.approx(1.0)


def test_json_and_nmea_outputs(tmp_path):
    from gnss.solution.model import Q_FIX, Solution
    from tools.live.outputs import OutputContext, make_output
    from tools.live.status import LiveSolution

    base = np.array([-4467102.3061, 2683039.5304, -3666949.982])
    from gnss.geodesy import enu_rotation, ecef_to_geodetic

    lat, lon, _ = ecef_to_geodetic(base)
    R = enu_rotation(lat, lon)
    rover = base + R.T @ np.array([3.0, 4.0, 0.5])   # 36.87 deg east of north
    sol = Solution(time=GPSTime(2009, 604300.0), status=Q_FIX, pos=rover,
                   cov=np.eye(3) * 1e-6, ns=20, sats=("G01", "G02"), ratio=12.5, age_s=0.4,
                   base_pos=base)
    ls = LiveSolution(sol, 0, "moving-base", 1.0, 0.0, 1.0125)
    ctx = OutputContext(mode="moving-base")
    outs = [make_output(f"json+file:{tmp_path / 'a.json'}", ctx),
            make_output(f"nmea+file:{tmp_path / 'a.nmea'}", ctx)]
    for o in outs:
        o.open()
        o.write(ls)
        o.close()
    rec = json.loads((tmp_path / "a.json").read_text())
    assert rec["status"] == "fix" and rec["q"] == 1 and rec["ns"] == 20
    assert rec["enu"] == pytest.approx([3.0, 4.0, 0.5], abs=1e-4)
    assert rec["heading_deg"] == pytest.approx(36.87, abs=0.01)
    assert rec["latency_ms"] == pytest.approx(12.5) and rec["age_s"] == 0.4
    assert np.allclose(rec["ecef"], rover, atol=1e-9)
    lines = (tmp_path / "a.nmea").read_bytes().decode().split("\r\n")
    assert lines[0].startswith("$GPGGA,") and lines[1].startswith("$GPRMC,")
    assert lines[2].startswith("$GPHDT,36.870,T*")
    for ln in lines[:3]:
        body, cs = ln[1:].split("*")
        x = 0
        for ch in body.encode():
            x ^= ch
        assert f"{x:02X}" == cs


def test_gga_upstream_falls_back_to_the_rover_receivers_nav_pvt():
    """Before our first solution, the GGA for a network caster is the rover receiver's own
    fix: from its UBX NAV-PVT when its stream has no NMEA GGA (u-blox UBX-only output)."""
    from gnss.io.events import ReceiverPvt
    from tools.live import LiveSession

    s = LiveSession("file:r.ubx", "ntrip://127.0.0.1:2101/VRS?gga=5")
    assert s._gga() is None                       # nothing known yet: nothing sent
    s._rover_pvt = ReceiverPvt(GPSTime(2410, 36000.0), 63.44, 10.4, 42.0, (0.0, 0.0, 0.0), 3, 0, 11)
    f = s._gga().split(",")
    assert f[0] == "$GPGGA" and f[2] == "6326.4000000" and f[3] == "N" and f[4] == "01024.0000000"
    assert f[6] == "1" and f[7] == "11"


def test_a_serial_device_the_user_may_not_open_names_the_remedy(monkeypatch):
    """EACCES on a serial device (Linux: the user is not in 'dialout') is retried for ever and
    said at each retry: the message says what cures it. (Run as root here, so the OS refusal is
    stood in for by pyserial's own exception, as it raises it.)"""
    import errno

    import serial

    from tools.live.transports import SerialSource

    def refuse(*a, **k):
        raise serial.SerialException(errno.EACCES, "could not open port /dev/ttyACM0: [Errno 13] "
                                                   "Permission denied: '/dev/ttyACM0'")

    monkeypatch.setattr(serial, "Serial", refuse)
    with pytest.raises(ConnectionError, match=r"Permission denied.*add it to the device's group, "
                                              r"usually 'dialout'"):
        SerialSource(parse_input("serial:/dev/ttyACM0:115200")).open()
