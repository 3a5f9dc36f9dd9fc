"""The forward-recursive stage factorization: exact solves, and horizon/model
changes refactor only the stages they touch (thesis 5.5, 5.7)."""
import numpy as np
import pytest

from control.vhmpc import ADMMSettings, StageData, StageOSQP, to_sparse
from control.vhmpc import kernels as kn
from vhmpc_helpers import random_stage_qp

SET = ADMMSettings(scaling=0, adaptive_rho=False)


def dense_kkt(s: StageOSQP):
    """Reduced KKT matrix P + sigma I + A' diag(rho) A of the solver's current scaled data."""
    N = s.N
    d = StageData(s.Pc, s.qc, s.Cc, s.lo, s.up, s.Pc, s.qc, s.Cc, s.lo, s.up, s.E, s.F, s.lcs, s.ucs)
    P, _, A, _, _, mp = to_sparse(d, N)
    r = mp.stage_to_y(s.rl, s.rc)
    A = A.toarray()
    return P.toarray() + s.settings.sigma * np.eye(P.shape[0]) + A.T @ np.diag(r) @ A, mp


def kkt_apply_inverse(s, b):
    x = np.zeros_like(b)
    kn.kkt_solve(s.N, s.Lint, s.WT, s.WTt, s.Lterm, s.ecols, s.Lfirst, s.Wlo, s.Whi, b, x)
    return x


def test_stage_solve_matches_dense_solve():
    d = random_stage_qp(13, seed=3, eq_rows=1)
    s = StageOSQP(d, SET, N=12)
    s.factorize()
    M, mp = dense_kkt(s)
    b = np.random.default_rng(1).normal(size=(d.K, d.nv))
    x = kkt_apply_inverse(s, b)
    ref = np.linalg.solve(M, mp.stage_to_x(b))
    assert np.abs(mp.stage_to_x(x) - ref).max() < 1e-9 * max(1.0, np.abs(ref).max())


def test_full_kkt_solution_recovers_osqp_system():
    """The reduced solve gives the solution of the quasi-definite KKT system (5.4)."""
    d = random_stage_qp(8, seed=5)
    s = StageOSQP(d, SET, N=7)
    s.factorize()
    sd = StageData(s.Pc, s.qc, s.Cc, s.lo, s.up, s.Pc, s.qc, s.Cc, s.lo, s.up, s.E, s.F, s.lcs, s.ucs)
    P, _, A, _, _, mp = to_sparse(sd, 7)
    r = mp.stage_to_y(s.rl, s.rc)
    n, m = P.shape[0], A.shape[0]
    K = np.block([[P.toarray() + s.settings.sigma * np.eye(n), A.T.toarray()], [A.toarray(), -np.diag(1 / r)]])
    rng = np.random.default_rng(2)
    r1, r2 = rng.normal(size=n), rng.normal(size=m)
    sol = np.linalg.solve(K, np.concatenate([r1, r2]))
    # eliminate nu = rho (A x - r2): (P + sigma I + A' R A) x = r1 + A' R r2
    b = mp.x_to_stage(r1 + A.T @ (r * r2))
    x = mp.stage_to_x(kkt_apply_inverse(s, np.vstack([b, np.zeros((d.K - b.shape[0], d.nv))])))
    assert np.abs(x - sol[:n]).max() < 1e-8
    assert np.abs(r * (A @ x - r2) - sol[n:]).max() < 1e-6


@pytest.mark.parametrize("N0,N1", [(20, 23), (20, 17), (5, 30), (30, 1)])
def test_horizon_change_refactors_only_the_end(N0, N1):
    d = random_stage_qp(31, seed=7)
    s = StageOSQP(d, SET, N=N0)
    s.factorize()
    before = s.stages_factored
    s.set_horizon(N1)
    s.factorize()
    n = s.stages_factored - before
    # extension: the new interior stages N0..N1-1 plus the terminal one; truncation: the terminal only
    assert n == (N1 - N0 + 1 if N1 > N0 else 1)
    fresh = StageOSQP(d, SET, N=N1)
    fresh.factorize()
    b = np.random.default_rng(0).normal(size=(d.K, d.nv))
    assert np.allclose(kkt_apply_inverse(s, b)[: N1 + 1], kkt_apply_inverse(fresh, b)[: N1 + 1], rtol=1e-10,
                       atol=1e-10)
    # going back to N0 after a truncation reuses the stored Schur complements: 1 stage
    s.set_horizon(N0)
    before = s.stages_factored
    s.factorize()
    assert s.stages_factored - before == 1


def test_model_change_refactors_from_the_changed_stage():
    d = random_stage_qp(26, seed=11)
    N, j = 25, 18
    s = StageOSQP(d, SET, N=N)
    s.factorize()
    newF = d.F.copy()
    newF[j + 1:] *= 0.7  # dynamics of stages j.. (coupling blocks j+1..)
    before = s.stages_factored
    s.update_model(j + 1, F=newF[j + 1:])
    s.factorize()
    assert s.stages_factored - before == N - j + 1
    d2 = d.copy()
    d2.F[:] = newF
    fresh = StageOSQP(d2, SET, N=N)
    fresh.factorize()
    b = np.random.default_rng(4).normal(size=(d.K, d.nv))
    assert np.allclose(kkt_apply_inverse(s, b)[: N + 1], kkt_apply_inverse(fresh, b)[: N + 1], rtol=1e-10, atol=1e-10)


def test_not_positive_semidefinite_cost_is_reported():
    d = random_stage_qp(6, seed=1)
    d.P[2] = -10 * np.eye(d.nv)
    s = StageOSQP(d, SET, N=5)
    with pytest.raises(ValueError, match="stage 2"):
        s.factorize()


def test_bad_shapes_are_rejected():
    d = random_stage_qp(6, seed=1)
    with pytest.raises(ValueError, match="StageData.q"):
        StageData(d.P, d.q[:, :2], d.C, d.l, d.u, d.Pt, d.qt, d.Ct, d.lt, d.ut, d.E, d.F, d.lc, d.uc)
    s = StageOSQP(d, SET, N=5)
    with pytest.raises(ValueError, match="horizon"):
        s.set_horizon(6)
