"""SPP benchmark: ``coopland post --mode single`` on STR24 end to end (RTCM bytes -> .pos), and
the SPP baseline mode STR24 - STR17 (surveyed 70.310 m apart).

Prints per-configuration lines and, as the LAST line, one JSON object with ``epochs_per_s``
(wall time of read + solve + write), ``rms_3d_m``, ``rms_enu_m`` and ``cep95_m`` (95th
percentile of the horizontal error) vs. the STR24 1006 position for the default configuration
(carrier-smoothed code), the same figures without smoothing (``unsmoothed``), the statistics of
RTKLIB demo5's SPP of the same data (reference .pos, read in the same run) and the ratios of
ours to RTKLIB's per axis (``rms_enu_ratio_vs_rtklib``, < 1 = better), in 3-D and for CEP95.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
SHARED = (ROOT / ".." / "shared" / "data").resolve()
STR24 = SHARED / "swift-gnss-converters" / "week-rollover-STR24.rtcm3"
STR17 = SHARED / "swift-gnss-converters" / "week-rollover-STR17.rtcm3"
BASELINE_M = 70.310  # README: STR17-STR24 surveyed baseline
RTKLIB_POS = SHARED / "reference" / "str24_single_rtklib-demo5.pos"
TRUTH = np.array([-4467074.3577, 2683011.9038, -3667008.2845])  # STR24 1006 ARP (README)


def _stats(xyz: np.ndarray) -> dict:
    from gnss.geodesy import ecef_to_enu

    enu = ecef_to_enu(xyz, TRUTH)
    rms = np.sqrt(np.mean(enu ** 2, axis=0))
    return {"epochs": int(len(xyz)), "rms_enu_m": [round(float(v), 3) for v in rms],
            "mean_enu_m": [round(float(v), 3) for v in enu.mean(axis=0)],
            "std_enu_m": [round(float(v), 3) for v in enu.std(axis=0)],
            "cep95_m": round(float(np.percentile(np.linalg.norm(enu[:, :2], axis=1), 95)), 3),
            "rms_3d_m": round(float(np.sqrt(np.mean(np.sum(enu ** 2, axis=1)))), 3),
            "max_3d_m": round(float(np.max(np.linalg.norm(enu, axis=1))), 3)}


def _read_pos_xyz(path: Path) -> np.ndarray:
    rows = []
    for line in path.read_text().splitlines():
        if line.startswith("%") or not line.strip():
            continue
        t = line.split()
        rows.append([float(t[2]), float(t[3]), float(t[4])])
    return np.array(rows)


def run_post(extra: list[str], out: Path) -> tuple[float, int]:
    from tools.cli import post as cmd_post

    p = argparse.ArgumentParser()
    sub = p.add_subparsers()
    cmd_post.register(sub)
    fmt = [] if "--mode" in extra else ["--pos-format", "xyz"]
    args = p.parse_args(["post", str(STR24), "--time-hint", "2018-07-14", "--no-progress",
                         "-o", str(out)] + fmt + extra)
    t0 = time.perf_counter()
    rc = args.func(args)
    return time.perf_counter() - t0, rc


def main() -> int:
    if not STR24.exists():
        print(json.dumps({"error": f"shared data not present: {STR24}"}))
        return 1
    result: dict = {"file": STR24.name, "bytes": STR24.stat().st_size}
    configs = {"all5_auto": [], "all5_auto_unsmoothed": ["--no-smoothing"],
               "all5_klobuchar": ["--iono", "klobuchar"],
               "GECJ_auto": ["--systems", "G,E,C,J"], "all5_auto_mask15": ["--elev-mask", "15"]}
    with tempfile.TemporaryDirectory() as d:
        for name, extra in configs.items():
            out = Path(d) / f"{name}.pos"
            wall, rc = run_post(extra, out)
            st = _stats(_read_pos_xyz(out))
            st["wall_s"] = round(wall, 3)
            st["epochs_per_s"] = round(st["epochs"] / wall, 1)
            print(f"{name}: {st}")
            result[name] = st
        out = Path(d) / "baseline.pos"
        wall, rc = run_post(["--mode", "baseline", "--base", str(STR17)], out)
        enu = _read_pos_xyz(out)
        length = np.linalg.norm(enu, axis=1)
        result["spp_baseline_str24_str17"] = {
            "epochs": int(len(enu)), "wall_s": round(wall, 3),
            "length_mean_m": round(float(length.mean()), 3),
            "length_rms_error_m": round(float(np.sqrt(np.mean((length - BASELINE_M) ** 2))), 3)}
        print(f"spp baseline: {result['spp_baseline_str24_str17']}")
    main_cfg = result["all5_auto"]
    raw_cfg = result["all5_auto_unsmoothed"]
    result["epochs_per_s"] = main_cfg["epochs_per_s"]
    result["rms_3d_m"] = main_cfg["rms_3d_m"]
    result["rms_enu_m"] = main_cfg["rms_enu_m"]
    result["cep95_m"] = main_cfg["cep95_m"]
    result["std_enu_m"] = main_cfg["std_enu_m"]
    result["unsmoothed"] = {k: raw_cfg[k] for k in ("rms_enu_m", "std_enu_m", "rms_3d_m",
                                                     "cep95_m", "epochs_per_s")}
    if RTKLIB_POS.exists():
        ref = _stats(_read_pos_xyz(RTKLIB_POS))
        result["rtklib_demo5"] = ref

        def ratios(cfg):
            return {"rms_enu_ratio_vs_rtklib": [round(a / b, 3) for a, b in
                                                zip(cfg["rms_enu_m"], ref["rms_enu_m"])],
                    "rms_3d_ratio_vs_rtklib": round(cfg["rms_3d_m"] / ref["rms_3d_m"], 3),
                    "cep95_ratio_vs_rtklib": round(cfg["cep95_m"] / ref["cep95_m"], 3),
                    # noise about the mean (what smoothing acts on), separately from the bias
                    "std_enu_ratio_vs_rtklib": [round(a / b, 3) for a, b in
                                                zip(cfg["std_enu_m"], ref["std_enu_m"])]}

        result.update(ratios(main_cfg))
        result["unsmoothed"].update(ratios(raw_cfg))
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
