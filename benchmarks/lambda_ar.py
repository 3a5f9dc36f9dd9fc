"""Benchmark of gnss.ambiguity: LAMBDA time (decorrelation + search) vs number of ambiguities.

Covariances are float DD ambiguity covariances from a simulated multi-GNSS dual-frequency
kinematic RTK geometry (GPS/Galileo/BeiDou/GLONASS-like wavelengths, a reference satellite per
system and frequency, elevation-weighted code 1 m and phase 3 mm zenith sigmas, a few 1 s
epochs, position re-estimated each epoch), so they have the strong correlation and condition
numbers (~1e6, printed) of an RTK float solution after a few epochs. Float ambiguities are
drawn around integer truth with that covariance. A second, harder set ("stress") uses random
SPD covariances: random orthogonal eigenvectors, 4 eigenvalues of 10-100 cycles^2 and the rest
log-uniform in 1e-5..1e-3 cycles^2 (cond ~1e6-1e7): after decorrelation every conditional
variance is tiny, the second-best candidate is far away (ratio ~100) and the exact search for
it has to visit many nodes; it shows the worst case rather than the typical one.

Prints human-readable lines, then ONE JSON object as the last line:
  lambda_ms_nN          median time of lambda_search (input checks, LtDL, reduction, search,
                        back-transform) for n = N ambiguities, compiled kernels, after the
                        one-time JIT load (excluded)
  jit_compile_s         first call in a fresh process with an empty numba cache (compile)
  jit_cache_load_s      first call in this process (loads numba's on-disk cache if present)
  resolve_ms_nN         median time of resolve() (search, success-rate gate, ratio test with
                        threshold 3; the rival is only searched inside 3 * s1) on the DD set
  stress_ms_nN          median lambda_search time on the stress set (5 problems, one run each);
                        stress_loop_limit_nN: fraction that hit the 10M-node search budget
  stress_resolve_ms_nN  median resolve() time on the stress set; stress_fixed_nN: fraction fixed
  stress_peer_ms_nN     cssrlib on the stress set, n <= 20 (it takes ~1 s at n = 30)
  interp_ms_nN          same pipeline with the kernels run by the interpreter (``py_func``),
                        the "pure numpy" alternative to numba; n <= 30 only (it is slow)
  peer_ms_nN, peer_ratio_nN   cssrlib 1.2.1 ``mlambda`` (pure numpy LAMBDA, RTKLIB port)
                        if installed (``pip install --no-deps cssrlib==1.2.1``), and our time /
                        its time (< 1: we are faster); agreement of best candidates in peer_agree
  bruteforce_agree      fraction of n = 4 problems where our two best match exhaustive search
  cond_median_nN        median condition number of the simulated Q
  fix_ok_nN             fraction of problems whose best candidate is the simulated truth
"""

from __future__ import annotations

import importlib.util
import itertools
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

T_IMPORT = time.perf_counter()
from gnss.ambiguity import _kernels as K  # noqa: E402
from gnss.ambiguity import lambda_search, resolve  # noqa: E402
from gnss.ambiguity.lambda_ import check_inputs  # noqa: E402

# Wavelengths (m) of two frequencies per system: GPS L1/L2, Galileo E1/E5b, BeiDou B1I/B2I,
# GLONASS G1/G2 (channel 0).
WAVELENGTHS = [(0.190294, 0.244210), (0.190294, 0.248349), (0.192039, 0.248349),
               (0.187136, 0.240603)]
# DD ambiguities per system (one frequency); total n = 2 * sum.
SPLITS = {10: [5], 20: [5, 5], 30: [5, 5, 5], 40: [5, 5, 5, 5], 50: [7, 6, 6, 6],
          60: [8, 8, 7, 7]}
SIG_CODE, SIG_PHASE = 1.0, 0.003  # zenith, m, undifferenced


def _sky(rng, nsat):
    az = rng.uniform(0, 2 * np.pi, nsat)
    el = np.arcsin(rng.uniform(math.sin(math.radians(15)), 1.0, nsat))
    return az, el


def _los(az, el):
    return np.column_stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)])


def simulate_q(rng, n, epochs=3):
    """Float DD ambiguity covariance (cycles^2) for n ambiguities; kinematic, `epochs` epochs."""
    groups = []  # (system, freq, sat az, el)
    skies = [_sky(rng, k + 1) for k in SPLITS[n]]
    info = np.zeros((n, n))
    rate = np.radians(0.008)  # ~0.5 deg/min apparent satellite motion
    for t in range(epochs):
        rows_b, rows_n, covs = [], [], []
        col = 0
        for s, (az, el) in enumerate(skies):
            az_t, el_t = az + rate * t, np.clip(el + rate * t * 0.3, 0.2, 1.5)
            u = _los(az_t, el_t)
            k = len(az) - 1
            ref = int(np.argmax(el_t))
            others = [i for i in range(k + 1) if i != ref]
            Dm = np.zeros((k, k + 1))
            Dm[np.arange(k), others] = 1.0
            Dm[:, ref] = -1.0
            G = Dm @ u
            w = 1.0 / np.sin(el_t) ** 2  # elevation weighting of variances
            for f in range(2):
                lam = WAVELENGTHS[s][f]
                for sig, is_phase in ((SIG_PHASE, True), (SIG_CODE, False)):
                    C = Dm @ np.diag(2 * sig ** 2 * w) @ Dm.T  # 2: two receivers
                    An = np.zeros((k, n))
                    if is_phase:
                        An[:, col:col + k] = lam * np.eye(k)
                    rows_b.append(G)
                    rows_n.append(An)
                    covs.append(C)
                col += k
        Ab = np.vstack(rows_b)
        An = np.vstack(rows_n)
        W = np.linalg.inv(_blockdiag(covs))
        Nbb = Ab.T @ W @ Ab
        Nbn = Ab.T @ W @ An
        info += An.T @ W @ An - Nbn.T @ np.linalg.solve(Nbb, Nbn)
    Q = np.linalg.inv(info)
    return 0.5 * (Q + Q.T)


def _blockdiag(blocks):
    m = sum(b.shape[0] for b in blocks)
    out = np.zeros((m, m))
    i = 0
    for b in blocks:
        k = b.shape[0]
        out[i:i + k, i:i + k] = b
        i += k
    return out


def problems(n, count, seed):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        Q = simulate_q(rng, n)
        N = rng.integers(-100000, 100000, n)
        a = N + np.linalg.cholesky(Q) @ rng.normal(size=n)
        out.append((a, Q, N))
    return out


def interpreted_lambda(a_float, Q, m=2):
    """lambda_search with every kernel run by the interpreter (numpy + Python loops)."""
    a, Qs = check_inputs(a_float, Q)
    jit_helpers = K._gauss, K._perm
    K._gauss, K._perm = K._gauss.py_func, K._perm.py_func  # reduction.py_func looks them up
    try:
        L, D, perm, _ = K.ltdl.py_func(Qs, True)
        Z = np.ascontiguousarray(np.eye(a.size)[:, perm])
        K.reduction.py_func(L, D, Z, Z.T.copy())  # Z^-1 of a permutation, not a view of Z
    finally:
        K._gauss, K._perm = jit_helpers
    a0 = np.floor(a + 0.5)
    zf = Z.T @ (a - a0)
    z0 = np.floor(zf + 0.5)
    radius = K.initial_radius.py_func(L, D, zf - z0, m) * (1 + 1e-9) + 1e-12
    zn, s, _ = K.search.py_func(L, D, zf - z0, m, 10_000_000, radius)
    return np.rint(np.linalg.solve(Z.T, (zn + z0).T)).T + a0, s


def load_peer():
    """cssrlib's mlambda module, loaded by file so cssrlib's heavy package init is skipped."""
    spec = importlib.util.find_spec("cssrlib")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(list(spec.submodule_search_locations)[0]) / "mlambda.py"
    mspec = importlib.util.spec_from_file_location("cssrlib_mlambda", path)
    mod = importlib.util.module_from_spec(mspec)
    mspec.loader.exec_module(mod)
    return mod


def _median_ms(fn, probs, repeat=3):
    times = []
    for a, Q, _ in probs:
        best = math.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn(a, Q)
            best = min(best, time.perf_counter() - t0)
        times.append(best)
    return float(np.median(times) * 1e3)


def stress_q(rng, n):
    """Random SPD covariance (cycles^2), 4 large and n - 4 small log-uniform eigenvalues."""
    U, _ = np.linalg.qr(rng.normal(size=(n, n)))
    ev = np.r_[rng.uniform(10, 100, 4), np.exp(rng.uniform(np.log(1e-5), np.log(1e-3), n - 4))]
    Q = (U * ev) @ U.T
    return 0.5 * (Q + Q.T)


def cold_compile_seconds():
    """First lambda_search call in a fresh interpreter with an empty numba cache."""
    code = ("import time, numpy as np; t = time.perf_counter(); "
            "from gnss.ambiguity import lambda_search; "
            "lambda_search(np.array([0.3, 1.2]), np.array([[2.0, 1.0], [1.0, 2.0]])); "
            "print(time.perf_counter() - t)")
    root = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(root))
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env=env, cwd=root, timeout=600, check=True)
    return float(res.stdout.strip().splitlines()[-1])


def brute_force_check(count=30, seed=9):
    """Our two best vs exhaustive enumeration on n = 4 simulated-like problems."""
    rng = np.random.default_rng(seed)
    agree = 0
    for _ in range(count):
        A = rng.normal(size=(4, 4))
        Q = 0.05 * (0.97 * np.ones((4, 4)) + 0.03 * (A @ A.T / 4 + 0.1 * np.eye(4)))
        a = rng.normal(size=4) * 3
        Qi = np.linalg.inv(Q)
        grid = np.array(list(itertools.product(
            *[np.arange(math.floor(x) - 6, math.floor(x) + 8) for x in a])))
        r = grid - a
        d = np.einsum("ij,jk,ik->i", r, Qi, r)
        idx = np.argsort(d)[:2]
        res = lambda_search(a, Q)
        agree += bool(np.array_equal(res.candidates, grid[idx]))
    return agree / count


def main():
    out = {}
    t0 = time.perf_counter()
    lambda_search(np.array([0.3, 1.2, -0.4]), np.array([[2.0, 1.0, 0.5], [1.0, 2.0, 0.4],
                                                         [0.5, 0.4, 1.5]]))
    out["jit_cache_load_s"] = round(time.perf_counter() - t0, 3)
    out["jit_compile_s"] = round(cold_compile_seconds(), 3)
    print(f"JIT compile (empty cache): {out['jit_compile_s']} s; "
          f"first call here: {out['jit_cache_load_s']} s")

    peer = load_peer()
    peer_agree = []
    for n in SPLITS:
        probs = problems(n, 15, seed=n)
        conds = [np.linalg.cond(Q) for _, Q, _ in probs]
        ok = [np.array_equal(lambda_search(a, Q).candidates[0], N) for a, Q, N in probs]
        out[f"cond_median_n{n}"] = float(f"{np.median(conds):.3g}")
        out[f"fix_ok_n{n}"] = round(float(np.mean(ok)), 3)
        ms = _median_ms(lambda a, Q: lambda_search(a, Q, 2), probs)
        out[f"lambda_ms_n{n}"] = round(ms, 4)
        out[f"resolve_ms_n{n}"] = round(_median_ms(resolve, probs), 4)
        line = (f"n={n:2d}  cond~{np.median(conds):.1e}  lambda {ms:8.4f} ms  "
                f"resolve {out[f'resolve_ms_n{n}']:8.4f} ms")
        if n <= 30:
            sub = probs[:5]
            for a, Q, _ in sub:
                c, s = interpreted_lambda(a, Q)
                assert np.array_equal(c, lambda_search(a, Q).candidates), "interp mismatch"
            ims = _median_ms(interpreted_lambda, sub, repeat=1)
            out[f"interp_ms_n{n}"] = round(ims, 3)
            line += f"  interpreted {ims:8.3f} ms ({ims / ms:5.0f}x slower)"
        if peer is not None:
            pms = _median_ms(lambda a, Q: peer.mlambda(a, Q, 2), probs)
            out[f"peer_ms_n{n}"] = round(pms, 4)
            out[f"peer_ratio_n{n}"] = round(ms / pms, 4)
            for a, Q, _ in probs:
                afix, _, _, _ = peer.mlambda(a, Q, 2)
                peer_agree.append(np.array_equal(np.rint(afix[:, 0]),
                                                 lambda_search(a, Q).candidates[0]))
            line += f"  cssrlib {pms:8.3f} ms (ratio ours/peer {ms / pms:.3f})"
        print(line)
    for n in SPLITS:
        rng = np.random.default_rng(1000 + n)
        probs = []
        for _ in range(5):
            Q = stress_q(rng, n)
            probs.append((np.linalg.cholesky(Q) @ rng.normal(size=n), Q, None))
        ms = _median_ms(lambda a, Q: lambda_search(a, Q, 2), probs, repeat=1)
        out[f"stress_ms_n{n}"] = round(ms, 3)
        out[f"stress_loop_limit_n{n}"] = float(np.mean(
            [not lambda_search(a, Q).ok for a, Q, _ in probs]))
        rms = _median_ms(resolve, probs, repeat=1)
        out[f"stress_resolve_ms_n{n}"] = round(rms, 3)
        out[f"stress_fixed_n{n}"] = float(np.mean([resolve(a, Q).fixed for a, Q, _ in probs]))
        line = (f"stress n={n:2d}  cond~{np.median([np.linalg.cond(q) for _, q, _ in probs]):.1e}"
                f"  lambda {ms:9.3f} ms (loop limit {out[f'stress_loop_limit_n{n}']:.0%})"
                f"  resolve {rms:7.3f} ms")
        if peer is not None and n <= 20:
            pms = _median_ms(lambda a, Q: peer.mlambda(a, Q, 2), probs, repeat=1)
            out[f"stress_peer_ms_n{n}"] = round(pms, 3)
            line += f"  cssrlib {pms:9.3f} ms"
        print(line)
    out["peer"] = "cssrlib 1.2.1 mlambda" if peer is not None else "none installed"
    if peer_agree:
        out["peer_agree"] = round(float(np.mean(peer_agree)), 3)
    out["bruteforce_agree"] = brute_force_check()
    print(f"brute-force agreement (n=4): {out['bruteforce_agree']}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
