"""Running RTKLIB next to us in the benchmarks: 2.4.3's convbin/rnx2rtkp (Debian/Ubuntu
``apt install rtklib``) and demo5's postpos through the pyrtklib5 binding (``pip install
".[peers]"``), with one configuration text for both, each run in a child process so that its
wall and CPU time are measured alike (resource usage of the children).
"""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

# demo5 (RTKLIB EX 2.5.0, the pyrtklib5 binding) in a child process: its option tables are C
# globals. Prints the CPU seconds of postpos (reading, solving, writing: the process start-up
# and the binding's import excluded) as "cpu S", then the wall seconds it took (last token).
DEMO5_SCRIPT = """import sys, time, pyrtklib5 as p
conf, out, *files = sys.argv[1:]
p.resetsysopts()
if not p.loadopts(conf, p.sysopts[0]):
    sys.exit("demo5: cannot read " + conf)
po, so, fo = p.prcopt_t(), p.solopt_t(), p.filopt_t()
p.getsysopts(po, so, fo)
t, c = time.perf_counter(), time.process_time()
rc = p.postpos(p.gtime_t(), p.gtime_t(), 0.0, 0.0, po, so, fo, files, len(files), out, "", "")
print("cpu", time.process_time() - c)
print(time.perf_counter() - t)
sys.exit(rc)
"""


def rtklib_conf(mode: str, freq: str, base_pos, gloarmode: str,
                soltype: str = "forward") -> str:
    """RTKLIB options matching ours: ``mode`` kinematic/static, ``freq`` l1 / l1+l2, all
    systems (GPS+GLO+GAL+QZS+BDS), 15 deg mask, Saastamoinen, broadcast ionosphere,
    fix-and-hold with ratio 3, BeiDou AR on, base at ``base_pos`` (ECEF m), ECEF output;
    ``soltype`` forward / backward / combined."""
    x, y, z = base_pos
    return f"""pos1-posmode={mode}
pos1-frequency={freq}
pos1-soltype={soltype}
pos1-elmask=15
pos1-navsys=61
pos1-tropopt=saas
pos1-ionoopt=brdc
pos2-armode=fix-and-hold
pos2-gloarmode={gloarmode}
pos2-bdsarmode=on
pos2-arthres=3
out-solformat=xyz
ant2-postype=xyz
ant2-pos1={x!r}
ant2-pos2={y!r}
ant2-pos3={z!r}
"""


# Thread-count settings a user's shell may carry: removed from the children's environment, so
# that every figure is each program's own default behaviour (issue 22: OpenBLAS threads).
THREAD_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
              "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


def child_env(extra: dict | None = None) -> dict:
    """os.environ without :data:`THREAD_ENV`, plus ``extra``."""
    env = {k: v for k, v in os.environ.items() if k not in THREAD_ENV}
    env.update(extra or {})
    return env


def timed(cmd: list[str], timeout_s: float = 1800.0, cwd=None, env=None
          ) -> tuple[subprocess.CompletedProcess, float, float]:
    """Run ``cmd`` (environment ``env``, default :func:`child_env`); (result, wall s, CPU s of
    the child: user + system)."""
    env = child_env() if env is None else env
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, cwd=cwd, env=env)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return p, wall, cpu


def have_convbin() -> bool:
    return shutil.which("convbin") is not None


def have_rnx2rtkp() -> bool:
    return shutil.which("rnx2rtkp") is not None


def have_demo5() -> bool:
    try:
        import pyrtklib5  # noqa: F401
    except ImportError:
        return False
    return True


def convbin(src: Path, fmt: str, out_obs: Path, out_nav: Path, start: str | None = None
            ) -> tuple[float, float]:
    """RTKLIB 2.4.3 convbin of a raw log (``fmt`` "rtcm3" or "ubx") to RINEX 3.03; ``start``
    "YYYY/MM/DD hh:mm:ss" dates RTCM (no week number). Returns (wall, CPU) seconds."""
    cmd = ["convbin", "-r", fmt]
    if start:
        cmd += ["-tr", *start.split()]
    cmd += ["-v", "3.03", "-od", "-os", "-o", str(out_obs), "-n", str(out_nav), str(src)]
    p, wall, cpu = timed(cmd)
    if p.returncode != 0 or not out_obs.exists():
        raise RuntimeError(f"convbin {src}: {(p.stderr or p.stdout)[-300:]}")
    return wall, cpu


def run_demo5(conf: str, files: list[Path], out: Path, work: Path
              ) -> tuple[float, float, float]:
    """demo5 postpos on RINEX ``files`` (rover obs, base obs, nav...). (wall, CPU) seconds of
    the whole child process (interpreter start-up and pyrtklib5 import included), and the CPU
    seconds of postpos alone (reading, solving, writing)."""
    (work / "demo5.py").write_text(DEMO5_SCRIPT)
    (work / "demo5.conf").write_text(conf)
    p, wall, cpu = timed([sys.executable, str(work / "demo5.py"), str(work / "demo5.conf"),
                          str(out), *map(str, files)])
    if p.returncode != 0 or not out.exists():
        raise RuntimeError(f"demo5: {(p.stderr or p.stdout).strip()[-300:]}")
    words = p.stdout.split()
    return wall, cpu, float(words[words.index("cpu") + 1])


def run_rnx2rtkp(conf: str, files: list[Path], out: Path, work: Path) -> tuple[float, float]:
    """RTKLIB 2.4.3 rnx2rtkp on the same files and options."""
    (work / "r243.conf").write_text(conf)
    p, wall, cpu = timed(["rnx2rtkp", "-k", str(work / "r243.conf"), "-o", str(out),
                          *map(str, files)])
    if p.returncode != 0 or not out.exists():
        raise RuntimeError(f"rnx2rtkp: {(p.stderr or p.stdout).strip()[-300:]}")
    return wall, cpu


def pos_rows(path: Path) -> list[list[str]]:
    return [ln.split() for ln in Path(path).read_text().splitlines()
            if ln.strip() and not ln.startswith("%")]


def gpst_s(row: list[str]) -> float:
    """GPST [s since 1980-01-06] of a .pos row (calendar "YYYY/MM/DD hh:mm:ss" or "week tow")."""
    if "/" in row[0]:
        d = datetime.strptime(" ".join(row[0:2]), "%Y/%m/%d %H:%M:%S.%f")
        return (d - datetime(1980, 1, 6)).total_seconds()
    return int(row[0]) * 604800.0 + float(row[1])


def env_load() -> float:
    return round(os.getloadavg()[0], 2)
