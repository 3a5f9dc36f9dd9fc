"""The RTK filter's time update, and the same update made ahead of its epoch (live).

In real time a rover epoch arrives while its base epoch is still on the way. With a known
base position the time update and the rover's range model at the predicted position need
nothing of the base epoch, so :class:`Ahead` makes them then; the update takes them only if
nothing they depend on changed in between (the same epoch, rows, filter arrays, previous
time and base position), else it computes them itself. The bits are the same either way:
the same operations on the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gnss.geodesy import ecef_to_geodetic, enu_rotation
from gnss.obs import Epoch
from gnss.rtk.options import RtkOptions
from gnss.rtk.state import FilterState, process_noise_cv
from gnss.rtk.zd import ZdModel, ZdObs

VAR_POS_INIT = 30.0 ** 2     # [m^2] position from SPP


def predicted(st: FilterState, dt: float, opt: RtkOptions, base_xyz: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """(x, P) of ``st`` propagated over ``dt`` [s] (new arrays; ``st`` is left as it is):
    static, no change of the baseline; kinematic with velocity, constant velocity driven by
    white acceleration (``opt.accel_h_mps2``/``accel_v_mps2``, ENU at the rover, whose ECEF
    is ``base_xyz`` + baseline); kinematic without, the position's variance reset; the
    ambiguities a random walk of ``opt.amb_process_noise`` [cycles/sqrt(s)]."""
    x, P = st.x.copy(), st.P.copy()
    if opt.mode != "static":
        if st.npos == 6:
            F = np.eye(6)
            F[:3, 3:] = np.eye(3) * dt
            x6 = F @ x[:6]
            P[:6, :] = F @ P[:6, :]
            P[:, :6] = P[:, :6] @ F.T
            lat, lon, _ = ecef_to_geodetic(base_xyz + x[:3])
            q = np.array([opt.accel_h_mps2 ** 2, opt.accel_h_mps2 ** 2, opt.accel_v_mps2 ** 2])
            P[:6, :6] += process_noise_cv(abs(dt), q, enu_rotation(lat, lon))
            x[:6] = x6
        else:
            P[:3, :] = 0.0
            P[:, :3] = 0.0
            P[:3, :3] = np.eye(3) * VAR_POS_INIT
    n = st.npos
    if x.size > n:
        idx = np.arange(n, x.size)
        P[idx, idx] += opt.amb_process_noise ** 2 * abs(dt)
    return x, P


@dataclass
class Ahead:
    """A time update and rover model made before the update of ``rover`` (rows ``rows``):
    from filter arrays ``x0``/``P0`` at previous time ``t_prev`` [s] with base ECEF
    ``base_xyz`` [m], giving ``x``/``P`` and ``model`` at ``base_xyz + x[:3]`` with rover
    antenna ``antenna``."""

    rover: Epoch
    rows: ZdObs
    t_prev: float
    x0: np.ndarray
    P0: np.ndarray
    base_xyz: np.ndarray
    x: np.ndarray
    P: np.ndarray
    model: ZdModel
    antenna: object

    def valid_for(self, rover: Epoch, st: FilterState, t_prev: float,
                  base_xyz: np.ndarray) -> bool:
        """Whether the update of ``rover`` from this state would compute these: the filter
        arrays are the same objects (every change of the state replaces them)."""
        return (rover is self.rover and st.x is self.x0 and st.P is self.P0
                and t_prev == self.t_prev and np.array_equal(base_xyz, self.base_xyz))

    def model_for(self, rows: ZdObs, antenna) -> ZdModel | None:
        """The model, if the update's rows and rover antenna are those it was made with."""
        return self.model if rows is self.rows and antenna is self.antenna else None
