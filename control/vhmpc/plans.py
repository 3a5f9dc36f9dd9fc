"""Plans in time for the VH-MPC: the time-optimal rendezvous estimate behind a first
horizon guess, a plan extended by the LQR it is handed over to, and a plan stretched to
another horizon (the warm start of a neighbouring candidate)."""
from __future__ import annotations

import numpy as np

from control.mpc.linear_mpc import _recursion


def rendezvous_time(dist: float, closing_speed: float, a_max: float, v_max: float) -> float:
    """Least time (s) for a double integrator with |a| <= a_max and |v| <= v_max to cover
    ``dist`` (m) and arrive at rest, starting at ``closing_speed`` (m/s, > 0 towards the
    target): bang-bang, with a cruise at v_max when the peak would exceed it, and when the
    stopping distance is longer than ``dist`` the overshoot and the way back."""
    if not (a_max > 0 and v_max > 0):
        raise ValueError("rendezvous_time: a_max and v_max must be positive")
    p, v, a = max(float(dist), 0.0), float(np.clip(closing_speed, -v_max, v_max)), float(a_max)
    if v > 0 and v * v / (2 * a) > p:  # cannot stop in time: stop past the target, then come back
        return v / a + rendezvous_time(v * v / (2 * a) - p, 0.0, a, v_max)
    peak = np.sqrt(a * p + 0.5 * v * v)  # accelerate to the peak, then brake at a_max
    if peak <= v_max:
        return (2 * peak - v) / a
    run = p - (v_max ** 2 - v * v) / (2 * a) - v_max ** 2 / (2 * a)  # cruise distance at v_max
    return (2 * v_max - v) / a + run / v_max


def initial_horizon(dist: float, closing_speed: float, a_max: float, v_max: float, dt: float, margin: float = 1.3,
                    N_min: int = 2, N_max: int = 200) -> int:
    """Time-to-rendezvous estimate (samples): ``margin`` times rendezvous_time over the
    distance ``dist`` (m) from the closing speed (m/s)."""
    if not (a_max > 0 and v_max > 0 and dt > 0):
        raise ValueError("initial_horizon: a_max, v_max and dt must be positive")
    t = rendezvous_time(dist, closing_speed, a_max, v_max)
    return int(np.clip(np.ceil(margin * t / dt), N_min, N_max))


def lqr_extend(X, U, n, A, B, K, x_ref, u_ref):
    """A plan (X (m+1, nx), U (m, nu)) extended to n inputs by the LQR u = u_ref - K (x - x_ref)
    on the LTI model x+ = A x + B u (the hand-over a plan's tail is flown with); (X (n+1, nx), U (n, nu))."""
    X, U = np.asarray(X, float), np.asarray(U, float)
    m = U.shape[0]
    if m >= n:
        return X[: n + 1], U[:n]
    k = n - m
    # new writable arrays (np.repeat): a read-only one is another numba specialization, compiled in the loop
    Acl = np.repeat((A - B @ K)[None], k, axis=0)
    w = np.repeat((B @ (u_ref + K @ x_ref))[None], k, axis=0)
    Xt = _recursion(Acl, w, np.array(X[-1]))
    Ut = u_ref - (Xt[:-1] - x_ref) @ K.T
    return np.vstack([X, Xt[1:]]), np.vstack([U.reshape(m, Ut.shape[1]), Ut])


def interp_columns(a, tn, tr):
    """Columns of a (len(tr), n) sampled at tr, interpolated at tn."""
    return np.stack([np.interp(tn, tr, a[:, i]) for i in range(a.shape[1])], axis=1)


def stretch(U, N):
    """Input sequence U (n, nu) stretched in time to N samples (the same manoeuvre, slower or faster)."""
    n = U.shape[0]
    if n == N:
        return U
    if n == 0:
        return np.zeros((N, U.shape[1]))
    return interp_columns(U, np.arange(N) * (n / N), np.arange(n)) if n > 1 else np.repeat(U, N, axis=0)
