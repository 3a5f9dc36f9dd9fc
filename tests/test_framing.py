"""The framer: every verified frame recovered around damage; every other byte accounted for."""

import random

import pytest
from pyubx2 import UBXMessage

from gnss.io.crc import crc24q, ubx_checksum
from gnss.io.framing import NMEA, RTCM3, UBX, Framer


def rtcm_frame(payload: bytes) -> bytes:
    head = bytes([0xD3, (len(payload) >> 8) & 0x03, len(payload) & 0xFF]) + payload
    return head + crc24q(head).to_bytes(3, "big")


def nmea(body: str) -> bytes:
    ck = 0
    for c in body.encode():
        ck ^= c
    return f"${body}*{ck:02X}\r\n".encode()


def sample_frames():
    ubx = UBXMessage("NAV", "NAV-CLOCK", 0, iTOW=1000, clkB=5, clkD=-2, tAcc=3, fAcc=4).serialize()
    r1 = rtcm_frame(bytes.fromhex("3ed00000") + bytes(range(16)))        # a 1005-like payload
    r2 = rtcm_frame(bytes.fromhex("43f00000") + bytes(range(40, 80)))
    n1 = nmea("GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,")
    return [ubx, r1, n1, r2]


def feed_all(data: bytes, chunk: int | None = None):
    fr = Framer()
    frames = []
    if chunk:
        for i in range(0, len(data), chunk):
            frames += fr.feed(data[i:i + chunk])
    else:
        frames = fr.feed(data)
    frames += fr.finish()
    return fr, frames


def test_crc24q_known_vector():
    # CRC-24Q of "123456789" (the RTCM / Qualcomm check value)
    assert crc24q(b"123456789") == 0xCDE703


def test_ubx_checksum_matches_pyubx2():
    raw = UBXMessage("CFG", "CFG-MSG", 1, msgClass=0x02, msgID=0x15, rateUART1=1).serialize()
    assert ubx_checksum(raw, 2, len(raw) - 2) == (raw[-2], raw[-1])


@pytest.mark.parametrize("chunk", [None, 1, 7, 64])
def test_mixed_stream_with_garbage_all_frames_and_bytes_accounted(chunk):
    frames = sample_frames()
    junk = [b"\x00\x01garbage", b"\xd3\x00", b"$GP\x00\xff", b"\xb5\x62\x99"]
    data = b"".join(j + f for j, f in zip(junk, frames)) + b"tail"
    fr, got = feed_all(data, chunk)
    assert [g.data for g in got] == frames
    assert [g.kind for g in got] == [UBX, RTCM3, NMEA, RTCM3]
    # every byte is either in a frame or in a reject range, and ranges don't overlap frames
    covered = sum(len(g.data) for g in got) + fr.rejected_bytes
    assert covered == len(data)
    spans = sorted([(g.offset, g.offset + len(g.data)) for g in got] +
                   [(r.offset, r.offset + r.length) for r in fr.rejects])
    assert all(a[1] <= b[0] for a, b in zip(spans, spans[1:]))


def test_bad_crc_advances_one_byte_and_recovers_the_next_frame():
    frames = sample_frames()
    bad = bytearray(frames[1])
    bad[10] ^= 0x40                       # flip a payload bit: CRC fails
    data = frames[0] + bytes(bad) + frames[3]
    fr, got = feed_all(data)
    assert [g.data for g in got] == [frames[0], frames[3]]
    assert fr.rejects[0].offset == len(frames[0]) and fr.rejects[0].length == len(bad)
    assert fr.rejects[0].reason.startswith("RTCM3 CRC")


def test_wrong_length_field_does_not_swallow_following_frames():
    frames = sample_frames()
    bad = bytearray(frames[1])
    bad[2] = 0xFF                          # claims 1023-ish bytes: would eat the rest
    data = bytes(bad) + frames[0] + frames[2] + frames[3]
    fr, got = feed_all(data)
    assert [g.data for g in got] == [frames[0], frames[2], frames[3]]


def test_truncated_last_frame_reported():
    frames = sample_frames()
    data = frames[0] + frames[1][:-5]
    fr, got = feed_all(data)
    assert [g.data for g in got] == [frames[0]]
    assert fr.rejects[-1].reason == "truncated frame at end of data"
    assert fr.rejects[-1].length == len(frames[1]) - 5


def test_nmea_dollar_followed_by_binary_is_not_fatal():
    frames = sample_frames()
    data = b"$\x80\x81\xfe" + frames[2] + b"$GPGSV,bad*00\r\n" + frames[3]
    fr, got = feed_all(data)
    assert [g.data for g in got] == [frames[2], frames[3]]
    assert {r.reason for r in fr.rejects} >= {"NMEA checksum mismatch"}


def test_random_garbage_and_empty():
    fr, got = feed_all(b"")
    assert got == [] and fr.rejects == []
    rnd = random.Random(1)
    data = bytes(rnd.getrandbits(8) for _ in range(20000))
    fr, got = feed_all(data)
    # random bytes almost never form a frame with a valid 24-bit CRC / 16-bit checksum
    assert sum(len(g.data) for g in got) + fr.rejected_bytes == len(data)
    assert len(got) <= 2


def test_a_live_view_of_the_buffer_does_not_stop_the_framer():
    """A sampling profiler (a Dask worker's) or a traceback can keep the frame of crc24q alive,
    with its numpy view of the framer's buffer: feeding and scanning must not resize that buffer
    (BufferError: Existing exports of data: object cannot be re-sized)."""
    data = b"".join(sample_frames())
    fr = Framer()
    frames = fr.feed(data[:30])
    view = memoryview(fr._buf)       # what such a frame holds
    frames += fr.feed(data[30:])
    frames += fr.finish()
    assert b"".join(f.data for f in frames) == data and not fr.rejects
    view.release()
