"""Identification of the C.1 course model (3.7g form, states chi and x3) for the JSBSim
Rascal 110 with the autopilots of tools.sim.fixedwing.autopilot, as thesis 7.3 did for its
FlightGear autopilots: least squares (scipy) of the model's response to a course-command
sequence against the plant's.

Why: the thesis' C.1 values describe the FlightGear autopilot; on this JSBSim autopilot they
give 0.12 rad rms course error on the identification sequence (vs 0.02 rad refitted), and the
MPC planning with them drives the landing into a +-2..5 m lateral limit cycle (measured, 4 of 4
starts aborted). The speed and flight-path-angle responses match C.1 closely (rms 0.04 m/s^2
and 0.016 rad; refits gain little), so only the course parameters are replaced.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from control.models.fixedwing import FixedWingParams

# identify_rascal_course() on jsbsim 1.3.3 with the Rascal110-JSBSim of ../shared/jsbsim
# (rms 0.0206 rad over the sequence; the C.1 values: 0.122 rad)
RASCAL_JSBSIM_COURSE = (-1.31069321, 3.5667182, 2.37673308, -3.42158847)
DT = 0.025


def course_sequence(t: float) -> float:
    """The course-command doublet of the identification (rad, t in s, 9 s long)."""
    return 0.15 if t < 3 else (-0.1 if t < 6 else 0.05)


def simulate_course(k, seq, n: int, dt: float = DT) -> np.ndarray:
    """Course response of the C.1 model (k1..k4) to seq(t), ZOH per dt, 4 Euler substeps."""
    k1, k2, k3, k4 = k
    chi = x3 = 0.0
    out = np.empty(n)
    h = dt / 4
    for i in range(n):
        c = seq(i * dt)
        for _ in range(4):
            chi, x3 = chi + h * (-k1 * chi + k2 * x3 + k1 * c), x3 + h * (-k3 * chi + k4 * x3 + k3 * c)
        out[i] = chi
    return out


def identify_rascal_course(plant, v: float = 20.0) -> tuple[np.ndarray, float, float]:
    """(k1..k4, rms of the fit, rms of the C.1 values) from the plant's response (rad)."""
    plant.reset(0.0, 0.0, 100.0, v, 0.0)
    n = int(round(9.0 / DT))
    chi = np.array([plant.step(0.0, 0.0, course_sequence(i * DT), DT).chi for i in range(n)])
    p0 = FixedWingParams()
    k0 = [p0.k1, p0.k2, p0.k3, p0.k4]
    sol = least_squares(lambda k: simulate_course(k, course_sequence, n) - chi, k0)
    rms0 = float(np.sqrt(np.mean((simulate_course(k0, course_sequence, n) - chi) ** 2)))
    return sol.x, float(np.sqrt(np.mean(sol.fun ** 2))), rms0


def rascal_jsbsim_params() -> FixedWingParams:
    """C.1 parameters with the course model identified on the JSBSim plant."""
    k1, k2, k3, k4 = RASCAL_JSBSIM_COURSE
    return FixedWingParams(k1=k1, k2=k2, k3=k3, k4=k4)
