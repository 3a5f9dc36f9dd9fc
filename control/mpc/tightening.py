"""Constraint tightening against a bounded additive disturbance (thesis 2.12-2.14, Algorithm 8).

For a box disturbance set W = {w : |w_i| <= w_max_i} the Pontryagin difference
of Algorithm 8 has a closed form: maximising a row r over W_i (a Minkowski sum
of linear images of the box) is sum_j |r L_j| w_max, so no LP or vertex
enumeration is needed.
"""
from __future__ import annotations

import numpy as np


def tightening_margins(A, B, K_seq, G, w_max, N: int, E=None):
    """Per-stage margins nu (N+1, ng) for state rows and (N, nu) for input rows.

    Candidate feedback u = u_nom + K_j e (K_seq a list of gains, the last one
    repeated, e.g. a nilpotent sequence or the LQR gain -K). Stage i state rows
    G x_i <= g - nu_x[i]; input rows u_i <= ub - nu_u[i] (and symmetrically below).
    E maps w into the state (default identity).
    """
    A, B, G = np.asarray(A, float), np.asarray(B, float), np.atleast_2d(np.asarray(G, float))
    nx = A.shape[0]
    E = np.eye(nx) if E is None else np.asarray(E, float)
    w_max = np.asarray(w_max, float)
    Ks = [np.asarray(K, float) for K in (K_seq if isinstance(K_seq, (list, tuple)) else [K_seq])]
    nu_x = np.zeros((N + 1, G.shape[0]))
    nu_u = np.zeros((N, B.shape[1]))
    if len(Ks) == 1:
        # constant feedback: the error m steps after its injection is Acl^m E w,
        # so the margins are cumulative sums over m (O(N) instead of O(N^2))
        K = Ks[0]
        Acl = A + B @ K
        L = E.copy()
        gx, gu = np.zeros((N, G.shape[0])), np.zeros((N, B.shape[1]))
        for m in range(N):
            gx[m] = np.abs(G @ L) @ w_max
            gu[m] = np.abs(K @ L) @ w_max
            L = Acl @ L
        nu_x[1:] = np.cumsum(gx, axis=0)
        nu_u[1:] = np.cumsum(gu[: N - 1], axis=0)
        return nu_x, nu_u
    # Error of the disturbance w_j injected at step j, propagated by the candidate law.
    for j in range(N):
        L = E.copy()
        for i in range(j + 1, N + 1):
            K = Ks[min(i - j - 1, len(Ks) - 1)]
            nu_x[i] += np.abs(G @ L) @ w_max
            if i < N:
                nu_u[i] += np.abs(K @ L) @ w_max
            L = (A + B @ K) @ L
    return nu_x, nu_u
