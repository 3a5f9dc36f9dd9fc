"""GLONASS broadcast orbit: RK4 integration of the PZ-90 equations of motion (GLONASS ICD 2008
A.3.1.2, as RTKLIB's glorbit) with J2, centrifugal/Coriolis terms and the broadcast luni-solar
acceleration held constant. Vectorized: every satellite takes the same number of steps, each of
at most ``max_step_s`` (``integrate``), or, for the solver, states cached on a 60 s grid from
toe plus one final step (``glonass_states``).

PZ-90.11 and WGS84 (G1762) agree to a few cm, below broadcast-orbit accuracy: no transformation.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from gnss.models.ephemeris import GlonassEphemeris
from gnss.time import GPSTime

MU_GLO = 3.9860044e14      # [m^3/s^2]
J2_GLO = 1.0826257e-3
RE_GLO = 6378136.0         # [m]
OMGE_GLO = 7.292115e-5     # [rad/s]
MAX_STEP_S = 60.0


def _deriv(x: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """d/dt of states (n,6) [m, m/s] in the rotating PZ-90 frame."""
    r2 = np.einsum("ij,ij->i", x[:, :3], x[:, :3])
    r3 = r2 * np.sqrt(r2)
    a = 1.5 * J2_GLO * MU_GLO * RE_GLO ** 2 / r2 / r3
    b = 5.0 * x[:, 2] ** 2 / r2
    c = -MU_GLO / r3 - a * (1.0 - b)
    w2 = OMGE_GLO ** 2
    out = np.empty_like(x)
    out[:, :3] = x[:, 3:]
    out[:, 3] = (c + w2) * x[:, 0] + 2.0 * OMGE_GLO * x[:, 4] + acc[:, 0]
    out[:, 4] = (c + w2) * x[:, 1] - 2.0 * OMGE_GLO * x[:, 3] + acc[:, 1]
    out[:, 5] = (c - 2.0 * a) * x[:, 2] + acc[:, 2]
    return out


def ecef_acceleration(pos: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """Acceleration (n,3) [m/s^2] in the rotating Earth-fixed frame of bodies at ``pos`` (n,3)
    [m] moving at ``vel`` (n,3) [m/s]: central gravity with J2, centrifugal and Coriolis
    terms (no luni-solar part: ~1e-6 m/s^2). Any system's satellites, e.g. to move a state a
    few milliseconds to second order."""
    x = np.hstack([pos, vel])
    return _deriv(x, np.zeros((len(x), 3)))[:, 3:]


def integrate(x0: np.ndarray, acc: np.ndarray, tk: np.ndarray,
              max_step_s: float = MAX_STEP_S) -> np.ndarray:
    """Propagate states ``x0`` (n,6) by ``tk`` (n,) [s] (either sign) with RK4."""
    x = np.array(x0, dtype=float)
    tk = np.asarray(tk, dtype=float)
    if x.size == 0:
        return x
    nsteps = max(1, int(math.ceil(np.max(np.abs(tk)) / max_step_s - 1e-9)))
    h = (tk / nsteps)[:, None]
    for _ in range(nsteps):
        k1 = _deriv(x, acc)
        k2 = _deriv(x + 0.5 * h * k1, acc)
        k3 = _deriv(x + 0.5 * h * k2, acc)
        k4 = _deriv(x + h * k3, acc)
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


# States on a 60 s grid from each ephemeris' toe, so that consecutive epochs (and the transmit-
# time iterations) need one RK4 step from the nearest grid point instead of integrating from toe
# again: identical step sequence to integrating from toe in 60 s steps plus a remainder (RTKLIB).
_GRID: dict[tuple, dict[int, np.ndarray]] = {}
_GRID_MAX_EPHS = 4096


def _rk4_step(x: np.ndarray, acc: np.ndarray, h) -> np.ndarray:
    h = np.asarray(h, dtype=float).reshape(-1, 1)
    k1 = _deriv(x, acc)
    k2 = _deriv(x + 0.5 * h * k1, acc)
    k3 = _deriv(x + 0.5 * h * k2, acc)
    k4 = _deriv(x + h * k3, acc)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _grid_of(eph: GlonassEphemeris, max_step_s: float) -> dict[int, np.ndarray]:
    """The cached grid of one ephemeris: grid index -> state (1,6) at toe + index * step."""
    key = (eph.sat, eph.iode, eph.toe.seconds, eph.pos, eph.vel, eph.acc, max_step_s)
    grid = _GRID.get(key)
    if grid is None:
        if len(_GRID) >= _GRID_MAX_EPHS:
            _GRID.clear()
        grid = _GRID[key] = {0: np.array([eph.pos + eph.vel], dtype=float)}
    return grid


def _grid_rows(ephs: Sequence[GlonassEphemeris], ks: list[int], max_step_s: float
               ) -> np.ndarray:
    """Grid states (n,6) of ``ephs`` at grid indices ``ks``. Missing grid points are
    integrated for every satellite at once, one 60 s step per round, each chain from the
    ephemeris' nearest known point as a per-satellite integration would (the same step
    sequence; the row-wise arithmetic does not depend on the number of rows): stepping one
    satellite at a time was most of the orbit time of a 15 s log."""
    grids: dict[int, dict[int, np.ndarray]] = {}
    out = []
    for e, ki in zip(ephs, ks):
        g = grids.get(id(e))
        if g is None:
            g = grids[id(e)] = _grid_of(e, max_step_s)
        out.append(g.get(ki))
    if all(r is not None for r in out):   # the usual case: every point known
        return np.vstack(out)
    while True:
        # per ephemeris and direction the farthest missing point: its chain passes the
        # nearer ones (a grid's points are contiguous from 0; another pass if not)
        far: dict[tuple[int, int], tuple] = {}
        for e, ki in zip(ephs, ks):
            if ki not in grids[id(e)]:
                step = 1 if ki > 0 else -1
                hit = far.get((id(e), step))
                if hit is None or ki * step > hit[1] * step:
                    far[(id(e), step)] = (e, ki, step)
        if not far:
            break
        todo = []   # [grid, ephemeris, current index, target index, step]
        for e, ki, step in far.values():
            g = grids[id(e)]
            j = max((i for i in g if 0 <= i * step <= ki * step), key=abs)
            todo.append([g, e, j, ki, step])
        _step_chains(todo, max_step_s)
    return np.vstack([grids[id(e)][ki] for e, ki in zip(ephs, ks)])


def _step_chains(todo: list, max_step_s: float) -> None:
    """Advance every chain [grid, ephemeris, index, target, step] to its target, one RK4 step
    of all chains per round, storing each new grid point."""
    while todo:
        x = np.vstack([g[j] for g, _, j, _, _ in todo])
        acc = np.array([e.acc for _, e, _, _, _ in todo], dtype=float).reshape(-1, 3)
        h = np.array([step * max_step_s for *_, step in todo], dtype=float)
        x = _rk4_step(x, acc, h)
        nxt = []
        for r, item in enumerate(todo):
            item[2] += item[4]
            item[0][item[2]] = x[r:r + 1].copy()
            if item[2] != item[3]:
                nxt.append(item)
        todo = nxt


def glonass_states(ephs: Sequence[GlonassEphemeris], t: GPSTime, dt=0.0,
                   max_step_s: float = MAX_STEP_S):
    """Position (n,3) [m], velocity (n,3) [m/s], clock bias (n,) [s] and drift (n,) [s/s] of
    GLONASS satellites at ``t + dt[i]`` (GPST). Clock: dts = -taun + gamn (t - toe).
    Integration: 60 s RK4 steps from toe (cached) and one final step for the remainder."""
    n = len(ephs)
    dt = np.broadcast_to(np.asarray(dt, dtype=float), (n,))
    ts = [t] * n if isinstance(t, GPSTime) else t   # one time, or one per ephemeris
    tk = np.array([ti - e.toe for ti, e in zip(ts, ephs)], dtype=float) + dt
    k = np.trunc(tk / max_step_s).astype(int)
    acc = np.array([e.acc for e in ephs], dtype=float).reshape(n, 3)
    # A state vector inside the Earth (corrupt ephemeris) would divide by ~0: NaN rows instead.
    # A batch of many epochs (build_zd_many) asks for the same few grid states again and
    # again: each (ephemeris, grid point) is looked up once.
    with np.errstate(all="ignore"):
        x = _grid_rows(ephs, k.tolist(), max_step_s) if n else np.zeros((0, 6))
        x = _rk4_step(x, acc, tk - k * max_step_s)
    bad = np.array([sum(c * c for c in e.pos) < 1e12 for e in ephs], dtype=bool)
    x[bad] = np.nan
    taun = np.array([e.taun for e in ephs], dtype=float)
    gamn = np.array([e.gamn for e in ephs], dtype=float)
    clk = -taun + gamn * tk
    return x[:, :3], x[:, 3:], clk, gamn.copy()
