"""RTK matrix: ours vs RTKLIB demo5 vs RTKLIB 2.4.3 on every real rover/base pair in
../shared/data, plus two simulated u-blox pairs (the failure modes of issue 18), with the same
settings: elevation mask 15 deg, fix-and-hold, ratio 3, GLONASS AR auto (demo5: fix-and-hold,
2.4.3: autocal), BeiDou AR on, the same base position; static pairs also in static mode.

Sets (``--sets`` picks some by name):
  str24-str17        RTCM3 MSM4 rover / MSM7 base, 70 m, 1 Hz; truth: STR24's RTCM 1006
  rtklib-0759-3040   RINEX 2.10 L1/L2, 30 s, 3.3 km; no rover truth: wrong fixes are fixed
                     epochs > 10 cm from demo5's fixed epoch at the same time
  cssrlib-sept-3034  RINEX 3.04 G/E/J, 1 Hz, 60 s, 5.3 km; truth given
  geofis-ppk         RINEX 3.04 u-blox F9P pair, 15 s, 1.23 km; truth: the README's
                     consistency value (mean of demo5's last 200 static fixes)
  sim-m8p-static     simulated u-blox NEO-M8P pair (GPS+GLONASS L1), rover UBX RAWX, base UBX
                     RAWX + the receiver's own RTCM3 MSM7 in one file (phase-range rate with
                     the wrong sign, as the F9P base log in ../shared/data has it), 1.2 km
  sim-m8p-drive      the same with the rover in a car at 20 m/s, bridges, streets, slips
RTKLIB gets the raw logs through 2.4.3's convbin (RTCM3 dated by -tr; UBX: RAWX only). Times:
whole commands in child processes (interpreter start-up, reading, writing included): ours
``coopland post`` (tools.cli.main, this checkout's code); demo5 convbin + pyrtklib5 postpos;
CPU = user + system of the children. Processing CPU (what grows with the data: reading the
logs, solving every epoch, writing) is measured inside each child: ours from the call of the
command after the modules the command runs on are imported and the compiled LAMBDA kernels
loaded (start-up); demo5's postpos alone, plus the whole convbin runs. The children get the
environment without thread-count settings (OPENBLAS_NUM_THREADS ...): each program's default.

Per set and mode: epochs (rover epochs), fix_rate, peer_fix_rate (demo5), rtklib243_fix_rate,
wrong_fixes (ours; vs truth, else vs demo5), peer_wrong_fixes (demo5 vs truth), no_solution_epochs
(ours), no_solution_where_peer_has (epochs demo5 output and we did not), cpu_ratio_vs_demo5,
wall_ratio_vs_demo5 (whole commands), epoch_cpu_ratio_vs_demo5 (processing CPU per epoch),
startup_cpu_s (ours: whole CPU - processing), targets (fix rate >= demo5's, 0 wrong fixes, no
epoch without a solution where demo5 has one) and what fails; speed_targets (issue 22: processing
CPU per epoch <= 1.0x demo5's, whole-command wall <= 1.5x demo5's) and what fails. Last stdout
line: one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import rtklib_peers as peers  # noqa: E402

DATA = (ROOT / ".." / "shared" / "data").resolve()
WRONG_M = 0.10
EPOCH_CPU_TARGET = 1.0   # issue 22: processing CPU per epoch <= 1.0x demo5's
WALL_TARGET = 1.5        # issue 22: whole-command wall <= 1.5x demo5's


@dataclass
class PairSet:
    name: str
    rover: Path
    base: Path
    base_pos: tuple[float, float, float]
    modes: tuple[str, ...]
    freq: str = "l1+l2"
    navs: list[Path] = field(default_factory=list)
    raw: str | None = None          # convbin format for the peers ("rtcm3", "ubx")
    start: str | None = None        # convbin -tr for RTCM3
    truth: Callable | None = None   # t [GPST s] (n,) -> (n, 3) ECEF
    truth_label: str = ""


def _point(p):
    arr = np.asarray(p, float)
    return lambda t: np.tile(arr, (len(np.atleast_1d(t)), 1))


def real_sets() -> list[PairSet]:
    sw, rk, cs, gf = (DATA / d for d in ("swift-gnss-converters", "rtklib/rinex", "cssrlib",
                                         "geofis-ppk"))
    return [
        PairSet("str24-str17", sw / "week-rollover-STR24.rtcm3", sw / "week-rollover-STR17.rtcm3",
                (-4467102.3061, 2683039.5304, -3666949.9820), ("kinematic", "static"),
                raw="rtcm3", start="2018/07/14 23:50:00",
                truth=_point((-4467074.3577, 2683011.9038, -3667008.2845)),
                truth_label="STR24 RTCM 1006"),
        PairSet("rtklib-0759-3040", rk / "07590920.05o", rk / "30400920.05o",
                (-3978241.958, 3382840.234, 3649900.853), ("kinematic",),
                navs=[rk / "07590920.05n", rk / "30400920.05n"], truth_label="demo5 fixes"),
        PairSet("cssrlib-sept-3034", cs / "SEPT078M1.21O", cs / "3034078M1.21O",
                (-3959400.631, 3385704.533, 3667523.111), ("kinematic", "static"),
                navs=[cs / "SEPT078M.21P"],
                truth=_point((-3962108.673, 3381309.574, 3668678.638)), truth_label="README"),
        PairSet("geofis-ppk", gf / "rover_2022-02-25_13-26-06_GNSS-1.obs",
                gf / "base_2022-02-25_00-00-00_GNSS-1.obs",
                (2078720.6329, -5683487.5402, 2007608.6397), ("kinematic", "static"),
                navs=[gf / "base_2022-02-25_00-00-00_GNSS-1.nav"],
                truth=_point((2077971.2964, -5684020.9218, 2006789.7159)),
                truth_label="README consistency value"),
    ]


def sim_sets(work: Path, seconds: int) -> list[PairSet]:
    from gnss.sim.ublox_logs import write_ublox_pair

    out = []
    for kind, modes in (("static", ("kinematic", "static")), ("drive", ("kinematic",))):
        p = write_ublox_pair(work / f"sim-{kind}", kind, seconds)
        out.append(PairSet(f"sim-m8p-{kind}", p.rover, p.base,
                           tuple(float(v) for v in p.base_ecef), modes, freq="l1",
                           navs=[p.nav], raw="ubx", truth=p.truth_at,
                           truth_label="simulator"))
    return out


@dataclass
class Sol:
    t: np.ndarray
    xyz: np.ndarray
    q: np.ndarray


def read_ours(path: Path) -> tuple[Sol, int]:
    """Our .pos (llh) as ECEF, and the rover epochs (data lines + no-solution comments)."""
    from tools.report.posfile import read_pos

    p = read_pos(path)
    nosol = sum(1 for st, _ in p.reasons if st == "no solution")
    return Sol(p.t, p.xyz, p.q), len(p.t) + nosol


def read_rtklib(path: Path) -> Sol:
    rows = peers.pos_rows(path)
    if not rows:
        return Sol(np.zeros(0), np.zeros((0, 3)), np.zeros(0, int))
    return Sol(np.array([peers.gpst_s(r) for r in rows]),
               np.array([[float(v) for v in r[2:5]] for r in rows]),
               np.array([int(r[5]) for r in rows]))


def _keys(t: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(t) * 10.0).astype(np.int64)


def wrong(sol: Sol, truth, ref: Sol | None) -> int | None:
    fx = sol.q == 1
    if truth is not None:
        if not fx.any():
            return 0
        return int((np.linalg.norm(sol.xyz[fx] - truth(sol.t[fx]), axis=1) > WRONG_M).sum())
    if ref is None:
        return None
    rk = {k: x for k, x, q in zip(_keys(ref.t), ref.xyz, ref.q) if q == 1}
    return int(sum(1 for k, x in zip(_keys(sol.t[fx]), sol.xyz[fx])
                   if k in rk and np.linalg.norm(x - rk[k]) > WRONG_M))


# `coopland post ARGS` as the console script runs it (tools.cli.main), with the start-up that
# does not depend on the data done first and the CPU of the rest printed on stderr.
OURS_SCRIPT = """import sys, time
import numpy as np
import gnss.io.reader, gnss.rtk, gnss.solution.output, tools.cli.post, tools.cli.post_rtk
from gnss.ambiguity import lambda_search
from tools.cli import main
lambda_search(np.array([0.3, -0.2]), np.array([[0.02, 0.01], [0.01, 0.03]]))
c = time.process_time()
rc = main(sys.argv[1:])
print("coopland-processing-cpu", time.process_time() - c, file=sys.stderr)
sys.exit(rc)
"""


def run_ours(s: PairSet, mode: str, out: Path, solution: str = "forward"
             ) -> tuple[float, float, float]:
    """(wall, CPU) of the whole command, and its processing CPU [s]."""
    cmd = [sys.executable, "-c", OURS_SCRIPT, "post", str(s.rover), str(s.base), "--mode", mode,
           "--base-pos", *map(repr, s.base_pos), "--elev-mask", "15", "--ratio", "3",
           "--ar", "fix-and-hold", "--solution", solution, "--no-progress", "-o", str(out)]
    for n in s.navs:
        cmd += ["--nav", str(n)]
    # this checkout's code, not an installed one
    p, wall, cpu = peers.timed(cmd, cwd=ROOT, env=peers.child_env({"PYTHONPATH": str(ROOT)}))
    if p.returncode != 0:
        raise RuntimeError(f"ours on {s.name}: {p.stderr[-400:]}")
    words = p.stderr.split()
    return wall, cpu, float(words[words.index("coopland-processing-cpu") + 1])


def peer_inputs(s: PairSet, work: Path) -> tuple[list[Path], float, float]:
    """RINEX files for RTKLIB (converted with convbin when the logs are raw), and the
    conversion's wall/CPU seconds."""
    if s.raw is None:
        return [s.rover, s.base, *s.navs], 0.0, 0.0
    w = c = 0.0
    files = []
    for tag, src in (("rov", s.rover), ("base", s.base)):
        ww, cc = peers.convbin(src, s.raw, work / f"{tag}.obs", work / f"{tag}.nav", s.start)
        w, c = w + ww, c + cc
        files.append(work / f"{tag}.obs")
    navs = [work / "rov.nav", work / "base.nav"]
    return files + [n for n in navs if n.exists() and n.stat().st_size > 0] + s.navs, w, c


def evaluate(s: PairSet, mode: str, work: Path, inputs, conv, solution: str = "forward") -> dict:
    res: dict = {"mode": mode, "solution": solution, "truth": s.truth_label}
    ours_pos = work / f"ours-{mode}.pos"
    wall, cpu, proc = run_ours(s, mode, ours_pos, solution)
    ours, epochs = read_ours(ours_pos)
    res["epochs"] = epochs
    res["fixed"] = int((ours.q == 1).sum())
    res["fix_rate"] = round(res["fixed"] / epochs, 4)
    res["no_solution_epochs"] = epochs - len(ours.t)
    res["wall_s"], res["cpu_s"] = round(wall, 3), round(cpu, 3)
    res["processing_cpu_s"], res["startup_cpu_s"] = round(proc, 3), round(cpu - proc, 3)
    demo5 = None
    if peers.have_demo5():
        conf = peers.rtklib_conf(mode, s.freq, s.base_pos, "fix-and-hold", solution)
        w5, c5, p5 = peers.run_demo5(conf, inputs, work / f"demo5-{mode}.pos", work)
        demo5 = read_rtklib(work / f"demo5-{mode}.pos")
        res["peer_fix_rate"] = round(int((demo5.q == 1).sum()) / epochs, 4)
        res["peer_epochs_output"] = len(demo5.t)
        res["peer_wrong_fixes"] = wrong(demo5, s.truth, None)
        mine = set(_keys(ours.t).tolist())
        res["no_solution_where_peer_has"] = sum(1 for k in _keys(demo5.t).tolist()
                                                if k not in mine)
        res["demo5_wall_s"], res["demo5_cpu_s"] = round(conv[0] + w5, 3), round(conv[1] + c5, 3)
        res["wall_ratio_vs_demo5"] = round(wall / (conv[0] + w5), 3)
        res["cpu_ratio_vs_demo5"] = round(cpu / (conv[1] + c5), 3)
        res["demo5_processing_cpu_s"] = round(conv[1] + p5, 3)
        res["epoch_cpu_ratio_vs_demo5"] = round(proc / (conv[1] + p5), 3)
    if peers.have_rnx2rtkp():
        conf = peers.rtklib_conf(mode, s.freq, s.base_pos, "autocal", solution)
        peers.run_rnx2rtkp(conf, inputs, work / f"r243-{mode}.pos", work)
        r243 = read_rtklib(work / f"r243-{mode}.pos")
        res["rtklib243_fix_rate"] = round(int((r243.q == 1).sum()) / epochs, 4)
        res["rtklib243_wrong_fixes"] = wrong(r243, s.truth, None)
    res["wrong_fixes"] = wrong(ours, s.truth, demo5)
    fails = []
    if "peer_fix_rate" in res and res["fix_rate"] < res["peer_fix_rate"]:
        fails.append(f"fix rate {res['fix_rate']:.4f} < demo5 {res['peer_fix_rate']:.4f}")
    if res["wrong_fixes"]:
        fails.append(f"{res['wrong_fixes']} wrong fixes")
    if res.get("no_solution_where_peer_has"):
        fails.append(f"{res['no_solution_where_peer_has']} epochs without a solution where "
                     "demo5 has one")
    res["targets_met"] = not fails
    res["failures"] = fails
    slow = []
    if "epoch_cpu_ratio_vs_demo5" in res:
        if res["epoch_cpu_ratio_vs_demo5"] > EPOCH_CPU_TARGET:
            slow.append(f"processing CPU {res['epoch_cpu_ratio_vs_demo5']:.2f}x demo5 "
                        f"> {EPOCH_CPU_TARGET:g}x")
        if res["wall_ratio_vs_demo5"] > WALL_TARGET:
            slow.append(f"wall {res['wall_ratio_vs_demo5']:.2f}x demo5 > {WALL_TARGET:g}x")
        res["speed_targets_met"] = not slow
        res["speed_failures"] = slow
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sets", default="", help="comma-separated set names (default all)")
    ap.add_argument("--sim-seconds", type=int, default=1200,
                    help="length of the simulated pairs [s] (default 1200)")
    ap.add_argument("--solution", choices=["forward", "backward", "combined"],
                    default="forward", help="every program's solution type (RTKLIB's "
                    "pos1-soltype; ours --solution); default forward")
    a = ap.parse_args(argv)
    if not DATA.exists():
        print(json.dumps({"error": f"shared data not found under {DATA}"}))
        return 1
    if not peers.have_convbin():
        print("note: RTKLIB's convbin is not installed (apt install rtklib): raw-log sets "
              "get no peer", file=sys.stderr)
    load0 = peers.env_load()
    want = {x.strip() for x in a.sets.split(",") if x.strip()}
    tmp = Path(tempfile.mkdtemp(prefix="rtk_matrix_"))
    sets = real_sets()
    if not want or any(w.startswith("sim") for w in want):
        sets += sim_sets(tmp, a.sim_seconds)
    sets = [s for s in sets if not want or s.name in want]
    # warm-up (numba caches, imports) on the smallest set, not recorded
    cs = next((s for s in real_sets() if s.name == "cssrlib-sept-3034"), None)
    if cs is not None and cs.rover.exists():
        run_ours(cs, "kinematic", tmp / "warm.pos")
    out: dict = {}
    for s in sets:
        if not s.rover.exists() or not s.base.exists():
            out[s.name] = {"skipped": "data not present"}
            continue
        work = tmp / s.name
        work.mkdir(exist_ok=True)
        if s.raw is not None and not peers.have_convbin():
            inputs, conv = None, (0.0, 0.0)
        else:
            inputs, cw, cc = peer_inputs(s, work)
            conv = (cw, cc)
        for mode in s.modes:
            key = f"{s.name}/{mode}"
            if inputs is None:
                out[key] = {"skipped": "no convbin for the peers"}
                continue
            out[key] = evaluate(s, mode, work, inputs, conv, a.solution)
            r = out[key]
            print(f"{key:32s} {r['epochs']:5d} ep  fix {r['fix_rate']:.4f}  demo5 "
                  f"{r.get('peer_fix_rate', float('nan')):.4f}  2.4.3 "
                  f"{r.get('rtklib243_fix_rate', float('nan')):.4f}  wrong {r['wrong_fixes']} "
                  f"(demo5 {r.get('peer_wrong_fixes')})  no-sol {r['no_solution_epochs']} "
                  f"(where demo5 has {r.get('no_solution_where_peer_has')})  cpu x"
                  f"{r.get('cpu_ratio_vs_demo5')}  epoch cpu x{r.get('epoch_cpu_ratio_vs_demo5')}"
                  f"  wall x{r.get('wall_ratio_vs_demo5')}"
                  + ("" if r["targets_met"] else f"  FAILS: {'; '.join(r['failures'])}")
                  + ("" if r.get("speed_targets_met", True) else
                     f"  SLOW: {'; '.join(r['speed_failures'])}"),
                  flush=True)
    done = [v for v in out.values() if "targets_met" in v]
    shutil.rmtree(tmp, ignore_errors=True)
    timed = [v for v in done if "speed_targets_met" in v]
    summary = {"solution": a.solution, "sets": out, "all_targets_met": bool(done) and all(v["targets_met"] for v in done),
               "all_speed_targets_met": bool(timed) and all(v["speed_targets_met"] for v in timed),
               "thread_env_removed": sorted(k for k in peers.THREAD_ENV if k in os.environ),
               "load_avg_1min_start": load0, "load_avg_1min": peers.env_load(),
               "demo5": peers.have_demo5(),
               "rtklib243": peers.have_rnx2rtkp()}
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
