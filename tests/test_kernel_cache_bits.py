"""A numba kernel freshly compiled in a process gives the bits the same kernel loaded from
numba's cache gives. Otherwise the first run on a machine lands differently from the next
ones, and a Dask worker or a --jobs process that loads the cache differently from the
process that compiled it (what tests/test_cluster.py compares run for run). The interior-point
QP did not: fast-math reassociation in its Riccati factorization (control/qp/ipm_riccati.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# Hash of the interior-point QP's solutions of 12 random stage QPs (those of test_control_ipm).
QP_HASH = """
import hashlib
import numpy as np
from tests.test_control_ipm import IPM, random_problem
from control.mpc.linear_mpc import LinearMPC
h = hashlib.sha1()
for seed in range(12):
    rng = np.random.default_rng(seed)
    p = random_problem(rng, nx=4 - seed % 2, nu=2 + seed % 2, ltv=seed % 3 == 0)
    nx, nu = p["A"].shape[1], p["B"].shape[1]
    G = np.vstack([np.eye(nx)[:2], rng.normal(size=(1, nx))])
    mpc = LinearMPC(p["N"], nx, nu, G, p["soft"], settings=IPM, slack_l1=50.0, slack_l2=1.0)
    res = mpc.solve(p["x0"], p["A"], p["B"], p["Q"], p["R"], p["QN"], p["xr"], p["ur"], p["c"],
                    -0.6 * np.ones(nu), np.array([0.6] + [np.inf] * (nu - 1)), p["g_lb"], p["g_ub"])
    assert res.u_pred.size, res.status
    h.update(res.u_pred.tobytes()); h.update(res.x_pred.tobytes())
print(h.hexdigest())
"""


def _qp_hash(cache: Path) -> tuple[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    p = subprocess.run([sys.executable, "-c", QP_HASH], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=900)
    assert p.returncode == 0, p.stderr[-1500:]
    return p.stdout.split()[-1], p.stderr


def test_qp_compiled_in_this_process_gives_the_bits_of_the_cached_kernel(tmp_path):
    compiled, _ = _qp_hash(tmp_path)          # an empty cache: compiles, and fills it
    assert any(tmp_path.rglob("*ipm_kernels*.nbi")), "the first run filled no cache"
    cached, _ = _qp_hash(tmp_path)            # loads every kernel from that cache
    assert compiled == cached
