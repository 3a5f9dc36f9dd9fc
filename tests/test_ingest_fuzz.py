"""Property test: any mutation of a real log is read without an exception, every byte is in a
verified frame or a reported reject range, and frames away from the damage all survive."""

from collections import Counter

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gnss.io.framing import Framer
from gnss.io.reader import StreamDecoder

from conftest import SHARED

LOGS = [SHARED / "pygnssutils" / "pygpsdata-rtcm3.log",              # RTCM + UBX + NMEA mixed
        SHARED / "pyrtcm" / "pygpsdata-NTRIP-USCL00CHL0.log",
        SHARED / "pygnssutils" / "pygpsdata_testobsnavdata.log"]
BLOBS = [p.read_bytes()[:60000] for p in LOGS if p.exists()]


def frames_of(data: bytes):
    fr = Framer()
    out = fr.feed(data) + fr.finish()
    return fr, out


mutation = st.tuples(st.integers(0, 2), st.integers(0, 59999), st.integers(0, 255),
                     st.integers(1, 40))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(which=st.integers(0, max(len(BLOBS) - 1, 0)), muts=st.lists(mutation, min_size=1,
                                                                        max_size=6),
       chunk=st.sampled_from([1 << 16, 517, 33]))
def test_mutated_logs(which, muts, chunk):
    if not BLOBS:
        return
    data = bytearray(BLOBS[which])
    damaged = []
    for kind, off, val, n in muts:
        off %= len(data)
        if kind == 0:                      # flip a byte
            data[off] ^= val or 1
            damaged.append((off, off + 1))
        elif kind == 1:                    # delete a run
            del data[off:off + n]
            damaged.append((off, off + 1))
        else:                              # insert garbage
            data[off:off] = bytes([val]) * n
            damaged.append((off, off + n))
    data = bytes(data)
    dec = StreamDecoder()
    for i in range(0, len(data), chunk):
        dec.feed(data[i:i + chunk])        # must not raise
    dec.finish()
    # chunking changes nothing: the stream decoder framed exactly what a one-shot framer does
    assert dec.framer.frame_counts == frames_of(data)[0].frame_counts
    # accounting: frames + rejects == all bytes
    fr2 = Framer()
    fs = fr2.feed(data) + fr2.finish()
    assert sum(len(f.data) for f in fs) + fr2.rejected_bytes == len(data)
    # frames of the original wholly before the first damage are all recovered, byte-identical
    first = min(a for a, _ in damaged)
    orig = [f.data for f in frames_of(BLOBS[which])[1] if f.offset + len(f.data) <= first]
    assert [f.data for f in fs[:len(orig)]] == orig


@settings(max_examples=80, deadline=None)
@given(which=st.integers(0, max(len(BLOBS) - 1, 0)), off=st.integers(0, 59999),
       bit=st.integers(0, 7))
def test_single_bit_flip_loses_only_the_frame_it_hits(which, off, bit):
    if not BLOBS:
        return
    orig = frames_of(BLOBS[which])[1]
    off %= len(BLOBS[which])
    data = bytearray(BLOBS[which])
    data[off] ^= 1 << bit
    fr, got = frames_of(bytes(data))
    hit = [f for f in orig if f.offset <= off < f.offset + len(f.data)]
    expect = [f.data for f in orig if f not in hit]
    assert [f.data for f in got] == expect
    if hit:  # the damaged frame's bytes are reported, starting at its offset
        assert any(r.offset <= hit[0].offset < r.offset + r.length for r in fr.rejects)


def test_original_logs_have_no_rejects():
    for b in BLOBS:
        fr, _ = frames_of(b)
        # the slices end mid-frame: only the tail may be rejected
        assert all(r.reason == "truncated frame at end of data" for r in fr.rejects)
        assert Counter(r.reason for r in fr.rejects)["truncated frame at end of data"] <= 1
