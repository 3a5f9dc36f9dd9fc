"""Logs coopland cannot read say why: a receiver format it does not decode (Javad, NovAtel,
Septentrio SBF, RTCM 2) and u-blox 5/6 RXM-RAW/RXM-SFRB logs, in `info` and in `post`'s error,
instead of an unexplained "no observation epochs found"."""

import random

from gnss.io.reader import read_log
from gnss.io.ubx_encode import ubx_frame
from tools.cli import main


def _rxm_raw_log(tmp_path):
    # RXM-RAW: rcvTow (ms), week, numSV, reserved, then 24 bytes per satellite
    raw = ubx_frame(0x02, 0x10, (123456000).to_bytes(4, "little", signed=True) + (1480).to_bytes(2, "little")
                    + bytes([1, 0]) + bytes(24))
    sfrb = ubx_frame(0x02, 0x11, bytes(42))
    p = tmp_path / "lea6t.ubx"
    p.write_bytes((raw + sfrb + sfrb) * 3)
    return p


def test_ublox6_raw_messages_are_named_not_decoded(tmp_path, capsys):
    p = _rxm_raw_log(tmp_path)
    d = read_log(p)
    assert not d.epochs and d.messages == {"UBX RXM-RAW": 3, "UBX RXM-SFRB": 6}
    reasons = [pr.reason for pr in d.problems]
    assert any(r.startswith("UBX RXM-RAW: 3 messages not decoded") for r in reasons)
    assert any(r.startswith("UBX RXM-SFRB: 6 messages not decoded") for r in reasons)
    assert main(["post", str(p), "--no-progress", "-o", str(tmp_path / "o.pos")]) == 2
    err = capsys.readouterr().err
    assert "lea6t.ubx: no observation epochs found (UBX RXM-RAW: 3 messages not decoded" in err


def test_a_foreign_binary_format_is_named_as_such(tmp_path, capsys):
    p = tmp_path / "javad.jps"
    p.write_bytes(bytes(random.Random(7).randrange(256) for _ in range(3000)).replace(b"\xb5b", b"").replace(b"\xd3", b"").replace(b"$", b""))
    d = read_log(p)
    assert d.format == "unknown"
    assert d.problems[0].reason.startswith("no UBX, RTCM3, NMEA or RINEX content: not a format")
    assert main(["post", str(p), "--no-progress", "-o", str(tmp_path / "o.pos")]) == 2
    assert "javad.jps: no observation epochs found (no UBX, RTCM3, NMEA or RINEX content" in capsys.readouterr().err


def test_a_rinex_header_after_blank_lines_is_read_and_the_lines_counted(shared, tmp_path):
    src = shared("rtklib/rinex/07590920.05o")
    p = tmp_path / "blank1st.05o"
    p.write_bytes(b"\n  \r\n" + src.read_bytes())
    d, ref = read_log(p), read_log(src)
    assert len(d.epochs) == len(ref.epochs) == 120
    assert [e.sats for e in d.epochs] == [e.sats for e in ref.epochs]
    assert d.problems[0].reason == ("line 1: 2 blank lines before the RINEX VERSION / TYPE line "
                                    "skipped")


def test_text_before_a_rinex_header_is_named(shared, tmp_path):
    p = tmp_path / "text1st.05o"
    p.write_bytes(b"converted by hand\n" + shared("rtklib/rinex/07590920.05o").read_bytes())
    d = read_log(p)
    assert not d.epochs
    assert d.problems[0].reason == ("the RINEX VERSION / TYPE line is line 2, not line 1: "
                                    "remove the lines before it")


def test_a_log_of_positions_only_says_what_it_holds(tmp_path, capsys):
    def nmea(body):
        ck = 0
        for c in body.encode():
            ck ^= c
        return f"${body}*{ck:02X}\r\n"
    p = tmp_path / "nav.nmea"
    p.write_text(nmea("GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,") * 3)
    assert main(["post", str(p), "--no-progress", "-o", str(tmp_path / "o.pos")]) == 2
    err = capsys.readouterr().err
    assert "nav.nmea: no observation epochs found (it holds NMEA GGA x3: no raw measurements" in err


def test_an_android_gnsslogger_log_is_named(tmp_path, capsys):
    body = "GPGGA,101530.00,4807.038000,N,01131.000000,E,1,20,0.5,545.4,M,46.9,M,,"
    ck = 0
    for c in body.encode():
        ck ^= c
    p = tmp_path / "gnss_log_2024_05_01.txt"
    p.write_text("# Version: v3.0.6.0 Platform: 14\n"
                 f"NMEA,${body}*{ck:02X},1714558530000\n"
                 "Fix,GPS,48.1173,11.5167,545.4,0.0,3.9,0.0,1714558530000\n" * 3)
    d = read_log(p)
    assert not d.epochs and d.problems[0].reason.startswith("an Android GnssLogger log")
    assert main(["post", str(p), "--no-progress", "-o", str(tmp_path / "o.pos")]) == 2
    assert "gnss_log_2024_05_01.txt: no observation epochs found (an Android GnssLogger log" \
        in capsys.readouterr().err
