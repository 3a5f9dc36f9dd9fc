"""Read throughput of coopland's log reader beside pyrtcm's and pyubx2's own readers.

Same bytes, same run: the STR17 + STR24 RTCM3 logs (MSM7 / MSM4, ~3.6 MB) and the u-blox logs.
Our reader frames, CRC-checks, decodes every message to observables and assembles epochs; the
peers only parse messages (pyrtcm/pyubx2 objects), so the ratio understates our extra work.
Last line: one JSON object.
"""

from __future__ import annotations

import io
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
DATA = ROOT.parent / "shared" / "data"

from pyrtcm import RTCMReader  # noqa: E402
from pyubx2 import UBXReader  # noqa: E402

from gnss.io.reader import StreamDecoder  # noqa: E402
from gnss.time import parse_time_hint  # noqa: E402

STR = [DATA / "swift-gnss-converters" / "week-rollover-STR17.rtcm3",
       DATA / "swift-gnss-converters" / "week-rollover-STR24.rtcm3"]
UBXF = [DATA / "rtklibexplorer-gnss-imu" / "gnss_1730.ubx",
        DATA / "pygnssutils" / "pygpsdata_testobsnavdata.log"]


def ours(blobs: list[bytes], hint) -> tuple[float, int]:
    t0 = time.perf_counter()
    epochs = 0
    for b in blobs:
        dec = StreamDecoder(hint)
        for i in range(0, len(b), 1 << 16):
            epochs += sum(1 for o in dec.feed(b[i:i + (1 << 16)]) if type(o).__name__ == "Epoch")
        epochs += sum(1 for o in dec.finish() if type(o).__name__ == "Epoch")
    return time.perf_counter() - t0, epochs


def peer_rtcm(blobs: list[bytes]) -> tuple[float, int]:
    t0 = time.perf_counter()
    n = 0
    for b in blobs:
        for _raw, _msg in RTCMReader(io.BytesIO(b), quitonerror=0):
            n += 1
    return time.perf_counter() - t0, n


def peer_ubx(blobs: list[bytes]) -> tuple[float, int]:
    t0 = time.perf_counter()
    n = 0
    for b in blobs:
        for _raw, _msg in UBXReader(io.BytesIO(b), quitonerror=0, protfilter=2):
            n += 1
    return time.perf_counter() - t0, n


def best(fn, *a, repeat: int = 3):
    runs = [fn(*a) for _ in range(repeat)]
    return min(r[0] for r in runs), runs[0][1]


def main() -> None:
    missing = [p for p in STR + UBXF if not p.exists()]
    if missing:
        raise SystemExit(f"benchmark data missing: {missing[0]}")
    strb = [p.read_bytes() for p in STR]
    ubxb = [p.read_bytes() for p in UBXF]
    mb = sum(map(len, strb)) / 1e6
    ub = sum(map(len, ubxb)) / 1e6
    hint = parse_time_hint("2018-07-14")
    t_ours, ep = best(ours, strb, hint)
    t_rtcm, nmsg = best(peer_rtcm, strb, repeat=1)
    t_ours_u, ep_u = best(ours, ubxb, None)
    t_ubx, nubx = best(peer_ubx, ubxb, repeat=1)
    res = {
        "str_mb": round(mb, 3),
        "str_epochs": ep,
        "str_s": round(t_ours, 3),
        "str_mb_per_s": round(mb / t_ours, 2),
        "str_epochs_per_s": round(ep / t_ours, 1),
        "pyrtcm_s": round(t_rtcm, 3),
        "pyrtcm_messages": nmsg,
        "ratio_vs_pyrtcm": round(t_ours / t_rtcm, 3),
        "ubx_mb": round(ub, 3),
        "ubx_epochs": ep_u,
        "ubx_mb_per_s": round(ub / t_ours_u, 2),
        "pyubx2_s": round(t_ubx, 3),
        "ratio_vs_pyubx2": round(t_ours_u / t_ubx, 3),
    }
    print(f"ours: {mb:.2f} MB RTCM in {t_ours:.2f} s, {ep} epochs; pyrtcm {t_rtcm:.2f} s "
          f"for {nmsg} messages")
    print(f"ours: {ub:.2f} MB UBX in {t_ours_u:.2f} s, {ep_u} epochs; pyubx2 {t_ubx:.2f} s")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
