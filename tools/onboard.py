"""The drone-side wiring the simulator (tools.sim.engine) and the flight runtime (tools.fly)
share: the cooperative EKF's published estimate turned into the landing controller's state and
the supervisor's input (thesis 6.2: estimator at 50 Hz, supervisor + controller at 10 Hz).

Frames: the EKF works in ENU (m, m/s, rad; yaw from east, counter-clockwise). The controller's
horizontal state is that of control.quadboat.controller.QuadBoatState, in a frame whose x axis
points at ``frame_yaw`` (rad, ENU) — 0 in the simulator, the platform's course when the flight
runtime flies with the platform predicted instead of commanded (the controller then sees a
platform sailing straight along its psi0). Body attitudes and rates do not depend on the frame.
"""
from __future__ import annotations

import math

import numpy as np

from control.quadboat.controller import QuadBoatState
from control.quadboat.supervisor_types import SupervisorInput


def max_eig2(cov: np.ndarray) -> float:
    """Largest eigenvalue of the symmetric 2x2 block cov[0:2, 0:2] (m^2), in closed form:
    the same value as np.linalg.eigvalsh to round-off, without a LAPACK call per 10 Hz step."""
    (a, b), (_, d) = cov[0:2, 0:2].tolist()
    return 0.5 * (a + d) + math.hypot(0.5 * (a - d), b)


def relative_sigma(rel_cov: np.ndarray) -> float:
    """Horizontal 1-sigma (m) of the relative position along its worst direction."""
    return math.sqrt(max(max_eig2(rel_cov), 0.0))


def controller_state(out, gyro, psi0: float, heave0: float = 0.0, frame_yaw: float = 0.0) -> QuadBoatState:
    """The controller's state from an EKF output (estimation.FilterOutput): relative position,
    drone velocity, roll/pitch and body rates ``gyro`` (FLU rad/s, the IMU's), the platform's
    speed and course offset from psi0; h is the relative height plus the predicted deck heave
    ``heave0`` at this sample (m above the mean deck level)."""
    rel, dr, bo = out.relative, out.drone, out.boat
    vb = bo.vel
    px, py, vx, vy = rel.pos[0], rel.pos[1], dr.vel[0], dr.vel[1]
    psi = float(dr.euler[2])
    chi = math.atan2(vb[1], vb[0])
    if frame_yaw:
        c, s = math.cos(frame_yaw), math.sin(frame_yaw)
        px, py = c * px + s * py, -s * px + c * py
        vx, vy = c * vx + s * vy, -s * vx + c * vy
        psi -= frame_yaw
        chi = math.remainder(chi - frame_yaw, 2.0 * math.pi)
    x_h = np.array([px, py, vx, vy, dr.euler[0], dr.euler[1], gyro[0], gyro[1], math.hypot(vb[0], vb[1]),
                    chi - psi0])
    return QuadBoatState(x_h, float(rel.pos[2]) + heave0, float(dr.vel[2]), psi)


def supervisor_input(t: float, out, gyro, psi0: float, other_age_s: float, heave=None, heave_rate=None,
                     gnss_quality: str = "", state_t: float | None = None,
                     frame_yaw: float = 0.0) -> SupervisorInput:
    """What the supervisor sees at time t (s) from the EKF output ``out``. state_t: the time
    stamp of the estimate (default the filter's own time); other_age_s: age (s) of the newest
    data from the other vehicle; heave/heave_rate: the predicted deck for stages 0..N or None.
    The relative-position quality is the filter's own (its covariance), not a sensor's."""
    h0 = 0.0 if heave is None else float(heave[0])
    state = controller_state(out, gyro, psi0, h0, frame_yaw)
    return SupervisorInput(t, state, out.t if state_t is None else state_t, bool(out.other_reliable),
                           relative_sigma(out.relative.cov), heave, heave_rate, other_age_s=other_age_s,
                           gnss_quality=gnss_quality)
