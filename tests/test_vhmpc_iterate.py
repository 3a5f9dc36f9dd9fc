"""The stage-vectorized ADMM iteration (control.vhmpc.sweeps) against the reference iteration of
control.vhmpc.kernels (substitutions with L_k, one pass per ADMM step): same iterates
after k iterations up to round-off, on the landing problem and on random stage QPs,
also after a horizon change and a model update (which regrow the factor patterns)."""
import numpy as np
import pytest

from control.quadboat.vhmpc import quadboat_vh
from control.vhmpc import ADMMSettings, StageOSQP, to_sparse
from control.vhmpc import sweeps as sw
from control.vhmpc import kernels as kn
from control.vhmpc.outer import VHConfig
from vhmpc_helpers import random_stage_qp

STATE = ("x", "zl", "zc", "yl", "yc")


def _perturbed_state(s, seed):
    rng = np.random.default_rng(seed)
    return [getattr(s, n) + 0.1 * rng.normal(size=getattr(s, n).shape) * (np.abs(getattr(s, n)).max() + 1e-3)
            for n in STATE]


def _run(s, state, n, fused):
    for name, v in zip(STATE, state):
        getattr(s, name)[:] = v
    st, N = s.settings, s.N
    Pc, qc, Cc, Cpi, Cpj, E, Epi, Epj, F, Fpi, Fpj = s._args()
    rli, rci = 1.0 / s.rl, 1.0 / s.rc
    if fused:
        sw.admm_iterate(N, n, st.sigma, st.alpha, *s._problem_t(), *s._fargs,
                        s.x, s.zl, s.zc, s.yl, s.yc, s.xp, s.ylp, s.ycp)
    else:
        kn.admm_iterate(N, n, st.sigma, st.alpha, Pc, qc, Cc, Cpi, Cpj, E, Epi, Epj, F, Fpi, Fpj, s.lo, s.up,
                        s.rl, rli, s.lcs, s.ucs, s.rc, rci, s.Lint, s.WT, s.WTt, s.Lterm, s.ecols, s.Lfirst,
                        s.Wlo, s.Whi, s.x, s.zl, s.zc, s.yl, s.yc, s.xp, s.ylp, s.ycp, s.xt, s.ztl, s.ztc, s.b,
                        s.tl, s.tc)
    return [getattr(s, name).copy() for name in STATE + ("xp", "ylp", "ycp")]


def _assert_same_iterates(s, seed=0, ks=(1, 7, 40)):
    state = _perturbed_state(s, seed)
    for k in ks:
        ref = _run(s, state, k, fused=False)
        new = _run(s, state, k, fused=True)
        for name, a, b in zip(STATE + ("xp", "ylp", "ycp"), ref, new):
            scale = max(1.0, np.abs(a).max())
            assert np.abs(a - b).max() <= 1e-10 * scale, f"{name} after {k} iterations"
        # the iteration really moved (a test that cannot fail otherwise)
        assert np.abs(ref[0] - state[0]).max() > 1e-6


def test_fused_iterates_equal_reference_on_landing_problem():
    prob = quadboat_vh(cfg=VHConfig(N_max=70, settings=ADMMSettings(eps_abs=1e-4, eps_rel=1e-4)))
    s = prob.mpc.solver
    x0 = prob.xs.copy()
    x0[0], x0[1] = -15.0, 6.0  # 15 m behind, 6 m beside the boat
    lc, uc = prob.mpc.stages.coupling_bounds(x0)
    s.update_vectors(lc=lc, uc=uc)
    s.set_horizon(55)
    assert s.solve().ok
    _assert_same_iterates(s, seed=1)
    # extend (stages 55..61 factored), shrink (the old terminal-link slots must turn back
    # into interior links when the horizon grows again), extend past the old horizon
    for seed, N in enumerate((62, 61, 59, 60, 64), start=2):
        s.set_horizon(N)
        s.factorize()
        _assert_same_iterates(s, seed=seed, ks=(1, 12))


@pytest.mark.parametrize("seed,eq", [(0, 0), (4, 2)])
def test_fused_iterates_equal_reference_on_random_qps(seed, eq):
    d = random_stage_qp(16, seed=seed, eq_rows=eq)
    s = StageOSQP(d, ADMMSettings(eps_abs=1e-6, eps_rel=1e-6), N=15)
    s.factorize()
    _assert_same_iterates(s, seed=seed)
    # a model change from stage 6 (new dynamics, denser pattern) refactors from stage 5
    rng = np.random.default_rng(seed + 100)
    Fn = -0.5 * rng.normal(size=d.F[6:].shape)
    s.update_model(6, F=Fn)
    s.factorize()
    _assert_same_iterates(s, seed=seed + 1)


def test_inverted_factor_solve_matches_dense_solve():
    d = random_stage_qp(13, seed=3, eq_rows=1)
    s = StageOSQP(d, ADMMSettings(scaling=0, adaptive_rho=False), N=12)
    s.factorize()
    P, _, A, _, _, mp = to_sparse(
        type(d)(s.Pc, s.qc, s.Cc, s.lo, s.up, s.Pc, s.qc, s.Cc, s.lo, s.up, s.E, s.F, s.lcs, s.ucs), 12)
    r = mp.stage_to_y(s.rl, s.rc)
    A = A.toarray()
    M = P.toarray() + s.settings.sigma * np.eye(P.shape[0]) + A.T @ np.diag(r) @ A
    b = np.random.default_rng(1).normal(size=(d.K, d.nv))
    ref = np.linalg.solve(M, mp.stage_to_x(b))
    x = np.zeros_like(b)
    sw.kkt_solve_t(12, *s._fargs, b.copy(), x)
    assert np.abs(mp.stage_to_x(x) - ref).max() < 1e-9 * max(1.0, np.abs(ref).max())


def test_transposed_residuals_equal_reference():
    """loop.residuals_t (branch-free bounds, transposed, two-stage) against kernels.residuals
    on a mid-solve iterate of the landing problem (finite and infinite bounds, equalities)."""
    from control.vhmpc import loop as lp
    prob = quadboat_vh(cfg=VHConfig(N_max=60, settings=ADMMSettings(eps_abs=1e-4, eps_rel=1e-4, max_iter=15)))
    s = prob.mpc.solver
    x0 = prob.xs.copy()
    x0[0], x0[1] = -10.0, 4.0
    lc, uc = prob.mpc.stages.coupling_bounds(x0)
    s.update_vectors(lc=lc, uc=uc)
    s.set_horizon(45)
    s.solve()  # 15 iterations: far from converged, multipliers of both signs
    N, n = s.N, s.N + 1
    el = s._elc()
    ref = np.zeros(12)
    kn.residuals(N, s.c, s.Pv, s.Ppi, s.Ppj, s.qc, s.Cv, s.Cpi, s.Cpj, s.Ev, s.Epi, s.Epj, s.Fv, s.Fpi, s.Fpj,
                 s.lo, s.up, s.lcs, s.ucs, s.Dc, el, s.Ec, s.x, s.zl, s.zc, s.yl, s.yc,
                 np.zeros_like(s.zl), np.zeros_like(s.zc), np.zeros_like(s.x), np.zeros_like(s.x), ref)
    T = lambda a: sw._tr(a, n)
    m, nc, nv = s.zl.shape[1], s.zc.shape[1], s.x.shape[1]
    bl = tuple(np.zeros((m, n)) for _ in range(4))
    bc = tuple(np.zeros((nc, n)) for _ in range(4))
    lp.bound_parts(T(s.lo), T(s.up), n, *bl)
    lp.bound_parts(T(s.lcs), T(s.ucs), n, *bc)
    assert np.isinf(s.up).any() and np.isfinite(s.up).any()
    out = np.zeros(13)
    work = [np.zeros((r, n)) for r in (m, nc, nv, nv)]
    full = lp.residuals_t(N, s.c, T(s.Pv), s.Ppi, s.Ppj, T(s.qc), T(s.Cv), s.Cpi, s.Cpj, T(s.Ev), s.Epi, s.Epj,
                          T(s.Fv), s.Fpi, s.Fpj, bl[0], bl[1], bc[0], bc[1], 1.0 / (T(s.Dc) * s.c), 1.0 / T(el),
                          1.0 / T(s.Ec), T(s.x), T(s.zl), T(s.zc), T(s.yl), T(s.yc), *work, out,
                          np.array([np.inf, 0.0]), True)
    assert full
    assert ref[0] > 1e-3 and abs(ref[7]) > 1e-6  # not converged: the comparison is not between zeros
    np.testing.assert_allclose(out[:12], ref, rtol=1e-9, atol=1e-12)
    # the shortcut: a primal tolerance it fails skips the dual part but keeps the primal entries
    assert not lp.residuals_t(N, s.c, T(s.Pv), s.Ppi, s.Ppj, T(s.qc), T(s.Cv), s.Cpi, s.Cpj, T(s.Ev), s.Epi,
                              s.Epj, T(s.Fv), s.Fpi, s.Fpj, bl[0], bl[1], bc[0], bc[1], 1.0 / (T(s.Dc) * s.c),
                              1.0 / T(el), 1.0 / T(s.Ec), T(s.x), T(s.zl), T(s.zc), T(s.yl), T(s.yc), *work, out,
                              np.array([0.0, 0.0]), False)
    np.testing.assert_allclose(out[:3], ref[:3], rtol=1e-9)
    assert np.isinf(out[3])
