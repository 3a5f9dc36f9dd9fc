"""Random stage-structured QPs for the VH-MPC tests, and the stock osqp reference solve."""
import numpy as np
import osqp
import scipy.sparse as sp

from control.vhmpc import StageData


def random_stage_qp(K, nx=3, nu=2, m=4, seed=0, eq_rows=0, infeasible=False):
    """Dynamics-coupled random QP: x_0 fixed, x_{k+1} = A_k w_k, random box rows C_k w_k."""
    rng = np.random.default_rng(seed)
    nv = nx + nu
    P = np.zeros((K, nv, nv))
    for k in range(K):
        M = rng.normal(size=(nv, nv))
        P[k] = M @ M.T / nv + 0.1 * np.eye(nv)
    q = rng.normal(size=(K, nv))
    C = rng.normal(size=(K, m, nv))
    E = np.zeros((K, nx, nv))
    E[:, :, :nx] = np.eye(nx)
    F = np.zeros((K, nx, nv))
    F[1:] = -rng.normal(size=(K - 1, nx, nv)) * 0.5
    lc = np.zeros((K, nx))
    lc[0] = rng.normal(size=nx)
    # a feasible point by construction: roll the dynamics out with random inputs
    w = np.zeros((K, nv))
    w[0, :nx] = lc[0]
    for k in range(K):
        w[k, nx:] = rng.normal(size=nu)
        if k + 1 < K:
            w[k + 1, :nx] = -F[k + 1] @ w[k]
    Cw = np.einsum("kij,kj->ki", C, w)
    l = Cw - rng.uniform(0.1, 1, size=(K, m))
    u = Cw + rng.uniform(0.1, 1, size=(K, m))
    l[:, 0] = -np.inf
    if eq_rows:
        l[:, 1:1 + eq_rows] = u[:, 1:1 + eq_rows] = Cw[:, 1:1 + eq_rows]
    if infeasible:
        # two rows on the same combination with disjoint intervals at the middle stage
        k = K // 2
        C[k, 2] = C[k, 3]
        l[k, 2], u[k, 2] = 1.0, 2.0
        l[k, 3], u[k, 3] = -2.0, -1.0
    return StageData(P, q, C, l, u, P.copy(), q.copy(), C.copy(), l.copy(), u.copy(), E, F, lc, lc.copy())


def run_osqp(P, q, A, l, u, **kw):
    """Stock osqp on the flattened problem (upper triangle of P, as osqp expects)."""
    m = osqp.OSQP()
    m.setup(sp.triu(P, format="csc"), q, A, l, u, verbose=False, **kw)
    return m.solve(raise_error=False)
