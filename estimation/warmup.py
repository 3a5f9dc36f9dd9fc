"""The filter's compiled kernels loaded (or, without a numba cache, compiled) ahead of use."""
from __future__ import annotations

import numpy as np

from estimation.ekf import CooperativeEKF, EkfConfig, VehicleInit
from estimation.measurements import GnssFix, HeadingFix, ImuSample, SharedState


def compile_kernels() -> None:
    """Load (or, without a numba cache, compile) the filter's kernels -- prediction, update,
    publication -- on made-up data, with the argument types of every filter (one signature
    each): a flight runtime does it before its landing loop starts, the demo's compile helper
    ahead of the demo (tools.jit.BESIDE)."""
    cov = np.full(15, 0.1)
    init = VehicleInit(np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), cov)
    ekf = CooperativeEKF(0.0, init, init, EkfConfig(own="drone"))
    c3, c6 = np.eye(3) * 0.01, np.eye(6) * 0.01
    for k in (1, 2, 3):
        t = 0.02 * k
        ekf.step(t, imu_drone=ImuSample.trusted(t, np.array([0.0, 0.0, 9.81]), np.zeros(3)),
                 measurements=[GnssFix.trusted(t - 0.03, "drone", np.zeros(3), c3, np.zeros(3), c3),
                               SharedState(t - 0.01, "boat", np.zeros(3), np.zeros(3), c6),
                               HeadingFix(t, "drone", 0.0, 0.01)])
    ekf.output()
