"""Benchmark of gnss.rtk on the STR24 (rover) / STR17 (base) pair, straight from the raw RTCM.

Measures, in one run:
  str_wall_s        bytes -> .pos: read both .rtcm3 logs, kinematic fix-and-hold RTK of every
                    rover epoch, .pos written (imports and numba cache load excluded: a warm-up
                    run on 30 epochs first)
  str_cpu_s         the same in process CPU time (less sensitive to other load on the
                    machine; load_avg_1min is printed alongside)
  read_s, solve_s   the two parts of it (read_cpu_s, solve_cpu_s in CPU time)
  epoch_ms_p50/p99  latency of RtkSolver.update per rover epoch with base data
  spp_ms_p50        in the same run, SPP of the same rover epochs (peer inside the project;
                    rtk_vs_spp = epoch_ms_p50 / spp_ms_p50).
  fix_rate          fixed / rover epochs that have base data (the first 9 rover epochs
                    precede the base log); fix_rate_all: fixed / all rover epochs
  wrong_fixes       fixed epochs > 10 cm from the STR24 1006 position
  fix_h_rms_m, fix_u_mean_m   horizontal RMS and mean up error of the fixed epochs
  mb_fix_rate, mb_len_err_mm  moving-base mode: fix rate and mean baseline length - 70.310 m
  kin_len_err_mm    the same length error of the kinematic (known-base) fixed epochs: equal
                    to mb_len_err_mm means the moving base's own SPP position costs nothing
                    and the bias is common to both modes (antenna phase centres, site)
  demo5_mb_len_err_mm  RTKLIB demo5's moving-base length error from its .pos in
                    ../shared/data/reference (hand-patched base log), read in the same run
  inst_fix_rate, inst_wrong_fixes   instantaneous (single-epoch) AR
  rtklib_*          when RTKLIB's convbin and rnx2rtkp are on PATH (apt install rtklib): the
                    same raw files through convbin -> rnx2rtkp (kinematic, settings as ours) in
                    this run: wall time, epochs output, fixed, wrong fixes; ms_per_epoch and
                    ratio_per_epoch_vs_rtklib compare the wall time per output epoch (RTKLIB
                    outputs only the 621 epochs before STR17's BeiDou time glitch),
                    ratio_wall_vs_rtklib the whole runs; rtklib_len_err_mm its mean fixed
                    rover-base length - 70.310 m, kin_len_err_mm_rtklib_epochs ours over the
                    same epochs (the antenna phase-centre bias is common to both)
  demo5_raw_*       when also the pyrtklib5 binding of RTKLIB demo5 (EX 2.5.0) is installed
                    (pip install ".[peers]"): demo5's postpos on the same RINEX, kinematic
                    (demo5_raw_kin_*) and moving base (demo5_raw_mb_*, base position unknown);
                    demo5_wall_s convbin + postpos, ratio_per_epoch_vs_demo5; ours over the
                    epochs demo5 fixed: kin_len_err_mm_demo5_raw_kin_epochs,
                    mb_len_err_mm_demo5_raw_mb_epochs
  glonass_ar_on_epoch, glonass_icb_g1/g2   when GLONASS AR ("auto") began, and the inter-
                    channel bias difference it calibrated [cycles per channel]
  lambda_ms_nN      median gnss.ambiguity.lambda_search time on the float DD ambiguity
                    covariance of this data's first RTK epoch (3 frequencies; leading N x N
                    block), N = 10..max available
Last stdout line: one JSON object.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from gnss.ambiguity import lambda_search  # noqa: E402
from gnss.geodesy import ecef_to_enu  # noqa: E402
from gnss.io.reader import read_log  # noqa: E402
from gnss.rtk import RtkOptions, RtkSolver, post_process  # noqa: E402
from gnss.rtk.ar import dd_ambiguity_map  # noqa: E402
from gnss.spp.solver import SppSolver  # noqa: E402
from tools.cli.post_rtk import write_rtk_pos  # noqa: E402

DATA = (ROOT / ".." / "shared" / "data" / "swift-gnss-converters").resolve()
ROVER = DATA / "week-rollover-STR24.rtcm3"
BASE = DATA / "week-rollover-STR17.rtcm3"
TRUTH = np.array([-4467074.3577, 2683011.9038, -3667008.2845])


class TimedSolver(RtkSolver):
    def __init__(self, opts):
        super().__init__(opts)
        self.ms: list[float] = []

    def update(self, rover, base, nav):
        t = time.perf_counter()
        sol = super().update(rover, base, nav)
        self.ms.append((time.perf_counter() - t) * 1e3)
        return sol


def evaluate(sols, t_base0):
    with_base = [s for s in sols if s.time.seconds >= t_base0 - 0.01]
    fixed = [s for s in with_base if s.status == 1]
    enu = np.array([ecef_to_enu(s.pos, TRUTH) for s in fixed]) if fixed else np.zeros((0, 3))
    err = np.linalg.norm(enu, axis=1)
    return with_base, fixed, enu, int((err > 0.10).sum())


def lambda_times(rover, base):
    """DD ambiguity covariance of the first float epoch (3 frequencies), timed by size."""
    opts = RtkOptions(frequencies=3, ar="off")
    solver = RtkSolver(opts)
    solver.set_base_position(base.station_ecef)
    from gnss.rtk import merged_nav

    nav = merged_nav(rover, base)
    k = next(i for i, e in enumerate(rover.epochs) if abs(e.time - base.epochs[0].time) < 0.01)
    for j in range(3):  # three epochs: a float solution, not the code-only first one
        solver.update(rover.epochs[k + j], base.epochs[j], nav)
    st = solver.st
    keys = [key for key in st.amb if key[0][0] != "R"]
    cols = np.array([st.amb[key] for key in keys])
    groups = {}
    gid = np.array([groups.setdefault((key[0][0].replace("J", "G"), key[1]), len(groups))
                    for key in keys])
    T, _ = dd_ambiguity_map(cols, gid, np.arange(len(cols), dtype=float), st.x.size)
    a = T @ st.x
    Q = T @ st.P @ T.T
    Q = 0.5 * (Q + Q.T)
    out = {}
    for n in (10, 20, 30, 40, 50, 60):
        if n > len(a):
            break
        lambda_search(a[:n], Q[:n, :n])  # warm
        ts = []
        for _ in range(15):
            t = time.perf_counter()
            lambda_search(a[:n], Q[:n, :n])
            ts.append((time.perf_counter() - t) * 1e3)
        out[f"lambda_ms_n{n}"] = round(float(np.median(ts)), 3)
    out["lambda_n_available"] = int(len(a))
    return out


# RTKLIB's settings closest to ours (RtkOptions defaults): kinematic, L1+L2, GPS+GLO+GAL+QZS+BDS
# (navsys 1+4+8+16+32), 15 deg mask, Saastamoinen, fix-and-hold, ratio 3; the base position from the
# RINEX header (which convbin fills from RTCM 1006). GLONASS AR with the receivers' inter-channel
# biases calibrated, as our glonass_ar="auto" does on this mixed pair: 2.4.3's autocal, demo5's
# fix-and-hold (its default). demo5 leaves BeiDou AR at its default, off.
RTKLIB_CONF = """pos1-posmode=kinematic
pos1-frequency=l1+l2
pos1-soltype=forward
pos1-elmask=15
pos1-navsys=61
pos1-tropopt=saas
pos1-ionoopt=brdc
pos2-armode=fix-and-hold
pos2-gloarmode=GLOARMODE
pos2-arthres=3
out-solformat=xyz
ant2-postype=rinexhead
"""
# moving base: base position unknown (its own SPP each epoch), ENU baseline out
RTKLIB_MB_CONF = RTKLIB_CONF.replace("pos1-posmode=kinematic", "pos1-posmode=movingbase").replace(
    "out-solformat=xyz", "out-solformat=enu").replace("ant2-postype=rinexhead", "ant2-postype=single")

from rtklib_peers import DEMO5_SCRIPT as _DEMO5  # noqa: E402
from rtklib_peers import gpst_s as _gpst_s  # noqa: E402
from rtklib_peers import pos_rows as _pos_rows  # noqa: E402


def _peer_stats(prefix: str, rows: list[list[str]], base_ecef, enu_out: bool) -> dict:
    """Epochs, fixed, wrong fixes and mean fixed length - 70.310 m of one peer .pos; the
    fixed epochs' GPST under ``_<prefix>_fixed_s`` for the same-epoch comparison."""
    fixed = [r for r in rows if r[5] == "1"]
    v = np.array([[float(x) for x in r[2:5]] for r in fixed]) if fixed else np.zeros((0, 3))
    out = {f"{prefix}_epochs": len(rows), f"{prefix}_fixed": len(fixed)}
    if enu_out:   # ENU baseline: length only (no absolute rover position)
        lengths = np.linalg.norm(v, axis=1)
    else:
        enu = np.array([ecef_to_enu(x, TRUTH) for x in v]) if fixed else np.zeros((0, 3))
        out[f"{prefix}_wrong_fixes"] = int((np.linalg.norm(enu, axis=1) > 0.10).sum())
        lengths = np.linalg.norm(v - base_ecef, axis=1)
    if fixed:
        out[f"{prefix}_len_err_mm"] = round(float((lengths.mean() - 70.310) * 1e3), 3)
        out[f"_{prefix}_fixed_s"] = [_gpst_s(r) for r in fixed]
    return out


def rtklib_peers(base_ecef) -> dict:
    """RTKLIB's C on the same raw files, in this run: convbin RTCM3 -> RINEX for both logs
    (Debian/Ubuntu: apt install rtklib), then RTKLIB 2.4.3's rnx2rtkp (kinematic) and, when the
    pyrtklib5 binding is installed (pip install pyrtklib5), demo5's postpos (kinematic and moving
    base) on the same RINEX. Wall times; empty when convbin is absent."""
    import shutil
    import subprocess
    convbin, rnx2rtkp = shutil.which("convbin"), shutil.which("rnx2rtkp")
    if not convbin:
        return {}
    d = Path(tempfile.mkdtemp())
    for name, text in (("kin", RTKLIB_CONF), ("mb", RTKLIB_MB_CONF)):
        (d / f"{name}.conf").write_text(text.replace("GLOARMODE", "autocal"))
        (d / f"{name}5.conf").write_text(text.replace("GLOARMODE", "fix-and-hold"))
    t0 = time.perf_counter()
    for name, src in (("rov", ROVER), ("base", BASE)):
        # -tr: the logs' approximate start, RTCM3 carries no week number
        subprocess.run([convbin, "-r", "rtcm3", "-tr", "2018/07/14", "23:50:00", "-v", "3.03", "-od", "-os",
                        "-o", str(d / f"{name}.obs"), "-n", str(d / f"{name}.nav"), str(src)],
                       check=True, capture_output=True)
    t1 = time.perf_counter()
    files = [str(d / f) for f in ("rov.obs", "base.obs", "rov.nav", "base.nav")]
    out: dict = {"rtklib_convbin_s": round(t1 - t0, 3)}
    if rnx2rtkp:
        subprocess.run([rnx2rtkp, "-k", str(d / "kin.conf"), "-o", str(d / "kin.pos"), *files],
                       check=True, capture_output=True)
        t2 = time.perf_counter()
        rows = _pos_rows(d / "kin.pos")
        out.update(_peer_stats("rtklib", rows, base_ecef, enu_out=False))
        out["rtklib_wall_s"] = round(t2 - t0, 3)
        out["rtklib_ms_per_epoch"] = round(1e3 * (t2 - t0) / max(len(rows), 1), 3)
    try:
        import pyrtklib5  # noqa: F401
    except ImportError:
        out["demo5_raw"] = "not installed (pip install pyrtklib5)"
    else:
        (d / "demo5.py").write_text(_DEMO5)
        for mode, conf in (("kin", "kin5.conf"), ("mb", "mb5.conf")):
            p = subprocess.run([sys.executable, str(d / "demo5.py"), str(d / conf), str(d / f"d5{mode}.pos"),
                                *files], capture_output=True, text=True)
            if p.returncode != 0:
                out[f"demo5_raw_{mode}"] = f"failed: {(p.stderr or p.stdout).strip()[-200:]}"
                continue
            rows = _pos_rows(d / f"d5{mode}.pos")
            out.update(_peer_stats(f"demo5_raw_{mode}", rows, base_ecef, enu_out=mode == "mb"))
            if mode == "kin":
                postpos_s = float(p.stdout.split()[-1])
                out["demo5_wall_s"] = round(t1 - t0 + postpos_s, 3)
                out["demo5_ms_per_epoch"] = round(1e3 * (t1 - t0 + postpos_s) / max(len(rows), 1), 3)
    shutil.rmtree(d, ignore_errors=True)
    return out


def _same_epochs(sols, lengths, times_s) -> float:
    """Our mean fixed length - 70.310 m [mm] over the epochs a peer fixed."""
    want = np.round(np.asarray(times_s))
    ours = np.round(np.array([s.time.seconds for s in sols]))
    keep = np.isin(ours, want)
    return round(float((np.asarray(lengths)[keep].mean() - 70.310) * 1e3), 3) if keep.any() else float("nan")


def main() -> int:
    if not ROVER.exists() or not BASE.exists():
        print(json.dumps({"error": f"shared data not found under {DATA}"}))
        return 1
    res: dict = {}
    # Warm-up: imports, numba cache load of the LAMBDA kernels.
    r = read_log(ROVER)
    b = read_log(BASE)
    r30 = type(r)(**{**r.__dict__, "epochs": r.epochs[:30]})
    post_process(r30, b, RtkOptions())

    out = Path(tempfile.mkdtemp()) / "str.pos"
    c0 = time.process_time()
    t0 = time.perf_counter()
    rover = read_log(ROVER)
    base = read_log(BASE)
    t1 = time.perf_counter()
    c1 = time.process_time()
    opts = RtkOptions()
    solver = TimedSolver(opts)
    sols = post_process(rover, base, opts, solver=solver)
    write_rtk_pos(out, sols, opts, inputs=[str(ROVER), str(BASE)])
    t2 = time.perf_counter()
    res["str_wall_s"] = round(t2 - t0, 3)
    c2 = time.process_time()
    res["str_cpu_s"] = round(c2 - c0, 3)
    res["read_cpu_s"] = round(c1 - c0, 3)
    res["solve_cpu_s"] = round(c2 - c1, 3)
    res["load_avg_1min"] = round(os.getloadavg()[0], 2)
    res["read_s"] = round(t1 - t0, 3)
    res["solve_s"] = round(t2 - t1, 3)
    t_b0 = base.epochs[0].time.seconds
    ms = np.array([m for m, s in zip(solver.ms, sols) if s.time.seconds >= t_b0 - 0.01])
    res["epoch_ms_p50"] = round(float(np.percentile(ms, 50)), 3)
    res["epoch_ms_p99"] = round(float(np.percentile(ms, 99)), 3)
    with_base, fixed, enu, wrong = evaluate(sols, t_b0)
    res["epochs"] = len(sols)
    res["epochs_with_base"] = len(with_base)
    res["fixed"] = len(fixed)
    res["fix_rate"] = round(len(fixed) / len(with_base), 4)
    res["fix_rate_all"] = round(len(fixed) / len(sols), 4)
    res["wrong_fixes"] = wrong
    res["glonass_ar_on_epoch"] = solver.stats.get("glonass_ar_on_epoch")
    for slot, c in (solver.glonass.icb or {}).items():
        res[f"glonass_icb_g{slot + 1}"] = round(c, 4)
    res["fix_h_rms_m"] = round(float(np.sqrt(np.mean(enu[:, 0] ** 2 + enu[:, 1] ** 2))), 4)
    res["fix_u_mean_m"] = round(float(enu[:, 2].mean()), 4)
    kin_len = np.array([np.linalg.norm(s.pos - s.base_pos) for s in fixed])
    res["kin_len_err_mm"] = round(float((kin_len.mean() - 70.310) * 1e3), 3)
    res["pos_lines"] = sum(1 for ln in out.read_text().splitlines() if not ln.startswith("%"))
    os.remove(out)

    spp = SppSolver(rover.nav)
    ts = []
    for ep in rover.epochs[9:309]:
        t = time.perf_counter()
        spp.solve(ep)
        ts.append((time.perf_counter() - t) * 1e3)
    res["spp_ms_p50"] = round(float(np.median(ts)), 3)
    res["rtk_vs_spp"] = round(res["epoch_ms_p50"] / res["spp_ms_p50"], 3)

    mb = post_process(rover, base, RtkOptions(mode="moving-base"))
    mb_base, mb_fixed, _, _ = evaluate(mb, t_b0)
    lengths = np.array([np.linalg.norm(s.pos - s.base_pos) for s in mb_fixed])
    res["mb_fix_rate"] = round(len(mb_fixed) / len(mb_base), 4)
    res["mb_len_err_mm"] = round(float((lengths.mean() - 70.310) * 1e3), 3)
    ref = DATA.parent / "reference" / "str24-str17_moving-base-enu_rtklib-demo5_patched.pos"
    if ref.exists():
        rows = _pos_rows(ref)
        enu_fix = np.array([[float(v) for v in r[2:5]] for r in rows if r[5] == "1"])
        res["demo5_mb_len_err_mm"] = round(
            float((np.linalg.norm(enu_fix, axis=1).mean() - 70.310) * 1e3), 3)

    inst = post_process(rover, base, RtkOptions(ar="instantaneous"))
    i_base, i_fixed, _, i_wrong = evaluate(inst, t_b0)
    res["inst_fix_rate"] = round(len(i_fixed) / len(i_base), 4)
    res["inst_wrong_fixes"] = i_wrong

    res.update(lambda_times(rover, base))
    peer = rtklib_peers(np.asarray(base.station_ecef, float))
    res["ms_per_epoch"] = round(1e3 * res["str_wall_s"] / res["epochs"], 3)
    # Same-epoch length comparisons: the peers stop at STR17's BeiDou time glitch (621 epochs).
    for key, ours_sols, ours_len in (("rtklib", fixed, kin_len), ("demo5_raw_kin", fixed, kin_len),
                                     ("demo5_raw_mb", mb_fixed, lengths)):
        times = peer.pop(f"_{key}_fixed_s", None)
        if times:
            mode = "mb" if key == "demo5_raw_mb" else "kin"
            res[f"{mode}_len_err_mm_{key}_epochs"] = _same_epochs(ours_sols, ours_len, times)
    res.update(peer)
    if "rtklib_ms_per_epoch" in peer:
        # per output epoch: RTKLIB from the raw files outputs only the epochs before the base
        # log's BeiDou time glitch (README of ../shared/data); the whole-file ratio is given too
        res["ratio_per_epoch_vs_rtklib"] = round(res["ms_per_epoch"] / peer["rtklib_ms_per_epoch"], 3)
        res["ratio_wall_vs_rtklib"] = round(res["str_wall_s"] / peer["rtklib_wall_s"], 3)
    if "demo5_ms_per_epoch" in peer:
        res["ratio_per_epoch_vs_demo5"] = round(res["ms_per_epoch"] / peer["demo5_ms_per_epoch"], 3)
    for k, v in res.items():
        print(f"{k:>20s}: {v}")
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
