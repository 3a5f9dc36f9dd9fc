"""The decoders' per-layout and per-satellite caches change no decoded value: an MSM decoded with
its layout cached equals the same MSM decoded from a cold cache, and the lock-time state is one
per signal whichever entry point (per key, per satellite) updates it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from gnss.io.framing import Framer
from gnss.io.rtcm import msm
from gnss.io.slips import LockTracker, slipped_in

SW = "swift-gnss-converters/"


def _msm_payloads(data: bytes) -> list[bytes]:
    out = []
    for f in Framer().feed(data):
        p = f.data[3:-3]
        k = msm.msm_kind((p[0] << 4) | (p[1] >> 4))
        if f.kind == "RTCM3" and k and k[1] >= 4:
            out.append(p)
    return out


def _same(a: msm.MsmMessage, b: msm.MsmMessage) -> bool:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
                return False
        elif x != y:
            return False
    return True


def test_msm_decoded_alike_with_warm_and_cold_layout_cache(shared):
    for rel in (SW + "week-rollover-STR17.rtcm3", SW + "week-rollover-STR24.rtcm3"):
        payloads = _msm_payloads(shared(rel).read_bytes()[:400000])
        assert len(payloads) > 500
        warm = [msm.decode_msm(p) for p in payloads]  # layouts reused from message to message
        for p, w in zip(payloads, warm):
            msm._msm_layout.cache_clear()
            assert _same(msm.decode_msm(p), w)
        assert msm._msm_layout.cache_info().hits == 0
        # the arrays shared by the messages of a layout cannot be changed by a consumer
        assert not warm[0].cell_sat.flags.writeable and not warm[0].prn.flags.writeable


def test_lock_state_shared_by_key_and_by_satellite():
    t = LockTracker()
    assert not t.slipped((7, "G01", "1C"), 100.0, 50.0)
    # the same signal through the per-satellite state: the lock time went down -> slip
    assert slipped_in(t.signals((7, "G01")), "1C", 101.0, 2.0, math.inf)
    assert not t.slipped((7, "G01", "1C"), 102.0, 3.0)
    # a gap longer than the upper bound of the lock time is a slip; another station is not
    assert t.slipped((7, "G01", "1C"), 110.0, 4.0, 5.0)
    assert not t.slipped((8, "G01", "1C"), 110.0, 4.0, 5.0)
    # NaN lock time: nothing to judge, but the time is remembered
    assert not slipped_in(t.signals((7, "G01")), "1C", 111.0, math.nan)
    assert not t.slipped((7, "G01", "1C"), 111.0, 0.0)  # dt = 0: not judged
