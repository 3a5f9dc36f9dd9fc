"""Decode CPU per epoch of the receiver logs, as the live engine decodes them.

Each log of ../shared/data (STR24 MSM4 rover, STR17 MSM7 base, the u-blox RAWX logs, the F9P
base log of RTCM3 + UBX) and the two simulated u-blox M8P pairs of benchmarks/rtk_matrix.py
(written into a temporary directory, ``--sim-seconds``) is fed to
``gnss.io.reader.StreamDecoder`` in 4096-byte chunks; process CPU time (``time.process_time``)
over the whole log divided by the epochs it gives, best of ``--repeat`` runs in one child
process per checkout. ``--against DIR`` measures another checkout (e.g. a worktree of main) in
the same run, the children alternating ``--rounds`` times, and gives the ratio per log; quote
it with the load average printed beside it (absolute CPU times vary with the machine's load).

Last stdout line: one JSON object {"load_avg_1min": [min, max], "logs": {name: {"epochs",
"cpu_ms_per_epoch", ["against_cpu_ms_per_epoch", "ratio"]}}}.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DATA = (ROOT / ".." / "shared" / "data").resolve()
LOGS = ["swift-gnss-converters/week-rollover-STR24.rtcm3",
        "swift-gnss-converters/week-rollover-STR17.rtcm3",
        "rtklibexplorer-gnss-imu/gnss_1730.ubx", "pygnssutils/pygpsdata_testobsnavdata.log",
        "pygnssutils/pygpsdata-rtcm3.log"]
CHUNK = 4096


def measure(paths: list[str], repeat: int) -> dict[str, tuple[float, int]]:
    """(best CPU seconds, epochs) of StreamDecoder over each log, in this process."""
    from gnss.io.reader import StreamDecoder
    from gnss.obs import Epoch

    out = {}
    for p in paths:
        data = Path(p).read_bytes()
        best, epochs = None, 0
        for _ in range(repeat):
            t0 = time.process_time()
            dec = StreamDecoder(None)
            n = 0
            for i in range(0, len(data), CHUNK):
                n += sum(1 for o in dec.feed(data[i:i + CHUNK]) if type(o) is Epoch)
            n += sum(1 for o in dec.finish() if type(o) is Epoch)
            dt = time.process_time() - t0
            best, epochs = (dt if best is None else min(best, dt)), n
        out[p] = (best, epochs)
    return out


def child(tree: Path, paths: list[str], repeat: int) -> dict[str, tuple[float, int]]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    res = subprocess.run([sys.executable, __file__, "--child", str(repeat), *paths], env=env,
                         capture_output=True, text=True, timeout=1800, check=True)
    return {p: tuple(v) for p, v in json.loads(res.stdout.strip().splitlines()[-1]).items()}


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        print(json.dumps(measure(sys.argv[3:], int(sys.argv[2]))))
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", type=Path, help="another checkout's root, measured alike")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=2, help="runs per log in each child")
    ap.add_argument("--sim-seconds", type=int, default=1200)
    args = ap.parse_args()
    missing = [p for p in LOGS if not (DATA / p).exists()]
    if missing:
        raise SystemExit(f"benchmark data missing: {DATA / missing[0]}")
    sys.path.insert(0, str(ROOT))
    from gnss.sim.ublox_logs import write_ublox_pair

    with tempfile.TemporaryDirectory() as tmp:
        paths = {p: str(DATA / p) for p in LOGS}
        for kind in ("static", "drive"):
            pair = write_ublox_pair(Path(tmp) / f"sim-{kind}", kind, args.sim_seconds)
            paths[f"sim-m8p-{kind}/rover.ubx"] = str(pair.rover)
            paths[f"sim-m8p-{kind}/base.ubx"] = str(pair.base)
        trees = {"ours": ROOT} | ({"against": args.against.resolve()} if args.against else {})
        best: dict[str, dict[str, tuple[float, int]]] = {k: {} for k in trees}
        loads = []
        for _ in range(args.rounds):
            for name, tree in trees.items():
                loads.append(os.getloadavg()[0])
                for p, (t, n) in child(tree, list(paths.values()), args.repeat).items():
                    if p not in best[name] or t < best[name][p][0]:
                        best[name][p] = (t, n)
    logs = {}
    for label, p in paths.items():
        t, n = best["ours"][p]
        row = {"epochs": n, "cpu_ms_per_epoch": round(1e3 * t / max(n, 1), 4)}
        if "against" in best:
            ta, na = best["against"][p]
            row["against_epochs"] = na
            row["against_cpu_ms_per_epoch"] = round(1e3 * ta / max(na, 1), 4)
            row["ratio"] = round(t / ta, 3) if ta else None
        logs[label] = row
        print(f"{label:48s} {n:6d} epochs  {row['cpu_ms_per_epoch']:.3f} ms/epoch"
              + (f"  against {row['against_cpu_ms_per_epoch']:.3f}  ratio {row['ratio']}"
                 if "against" in best else ""))
    print(json.dumps({"load_avg_1min": [round(min(loads), 2), round(max(loads), 2)],
                      "logs": logs}))


if __name__ == "__main__":
    main()
