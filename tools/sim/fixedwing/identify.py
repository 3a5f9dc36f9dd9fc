"""Step-response identification of the closed loop autopilot + Rascal 110 in
JSBSim, in the model forms of thesis appendix C.1 / (3.7):

    acceleration       a'     = (k_a a_cmd - a) / tau_a
    flight-path angle  gamma' = (k_gamma gamma_cmd - gamma) / tau_gamma
    course             [chi', x3']^T = [[-k1, k2], [-k3, k4]] [chi, x3]^T + [k1, k3]^T chi_cmd,
                       x3 = g tan(phi) / v (course-rate proxy, ENU sign)

Each fit is least squares (scipy.optimize.least_squares) of the model's
simulated response to the recorded command sequence (exact ZOH
discretization at the sample rate) against the JSBSim response, the same
output-error criterion as the thesis (appendix C: minimize the MSE).
Units: s, m/s^2, rad.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, asdict

import numpy as np
from scipy.linalg import expm
from scipy.optimize import least_squares
from scipy.signal import lfilter

# appendix C.1 (FlightGear/JSBSim autopilots of the thesis)
THESIS_C1 = {"tau_a_s": 0.6, "k_a": 0.98, "tau_gamma_s": 0.87, "k_gamma": 1.0,
             "k1": 2.2, "k2": 2.98, "k3": 2.1, "k4": 0.85}


@dataclass
class StepRecord:
    """One closed-loop step test sampled at the FDM rate: command and response."""

    t: np.ndarray      # s
    cmd: np.ndarray    # command held during each sample interval
    y: np.ndarray      # response (a m/s^2, gamma rad or chi rad - course at start)
    y2: np.ndarray     # second output (course tests: x3 rad/s), else zeros


@dataclass
class FirstOrderFit:
    tau: float   # s
    k: float     # gain
    rmse: float  # fit residual, units of the response


@dataclass
class CourseFit:
    k1: float
    k2: float
    k3: float
    k4: float
    rmse_chi: float  # rad
    rmse_x3: float   # rad/s


@dataclass
class Identified:
    tau_a_s: float
    k_a: float
    rmse_a: float
    tau_gamma_s: float
    k_gamma: float
    rmse_gamma: float
    k1: float
    k2: float
    k3: float
    k4: float
    rmse_chi: float
    rmse_x3: float
    sim_s: float      # simulated seconds of all step tests
    wall_s: float     # wall time of the step tests (not the fits)

    def as_dict(self) -> dict:
        return asdict(self)


def _schedule(segments: list[tuple[float, float]], dt: float) -> np.ndarray:
    """Piecewise-constant command: [(value, duration s), ...] sampled at dt."""
    return np.concatenate([np.full(int(round(d / dt)), v, float) for v, d in segments])


def step_test(plant, channel: str, segments: list[tuple[float, float]], v0: float = 25.0,
              h0: float = 100.0) -> StepRecord:
    """Fly one test from trim at (0, 0, h0), ground speed v0, course 0.

    ``channel`` 'a' (a_cmd m/s^2), 'gamma' (gamma_cmd rad) or 'course'
    (chi_cmd rad relative to the start course); the other two commands hold
    trim (a 0, gamma 0, course 0)."""
    if channel not in ("a", "gamma", "course"):
        raise ValueError(f"channel must be 'a', 'gamma' or 'course', got {channel!r}")
    dt = 1.0 / plant.rate_hz
    cmd = _schedule(segments, dt)
    tr = plant.reset(0.0, 0.0, h0, v0, 0.0)
    t = np.zeros(cmd.size + 1)
    y = np.zeros(cmd.size + 1)
    y2 = np.zeros(cmd.size + 1)

    def outs(tr):
        if channel == "a":
            return tr.a, 0.0
        if channel == "gamma":
            return tr.gamma, 0.0
        return tr.chi, tr.chi_dot

    y[0], y2[0] = outs(tr)
    for i, c in enumerate(cmd):
        if channel == "a":
            tr = plant.step(c, 0.0, 0.0, dt)
        elif channel == "gamma":
            tr = plant.step(0.0, c, 0.0, dt)
        else:
            tr = plant.step(0.0, 0.0, c, dt)
        t[i + 1] = tr.t
        y[i + 1], y2[i + 1] = outs(tr)
    if channel == "course":
        y = np.unwrap(y)
    return StepRecord(t=t, cmd=np.append(cmd, cmd[-1]), y=y, y2=y2)


def fit_first_order(rec: StepRecord, tau0: float = 0.7, k0: float = 1.0) -> FirstOrderFit:
    """tau, k of y' = (k u - y)/tau minimizing the output error over the record."""
    dt = float(np.median(np.diff(rec.t)))
    u = rec.cmd[:-1]
    y = rec.y

    def model(p):
        tau, k = p
        e = math.exp(-dt / tau)
        out = np.empty_like(y)
        out[0] = y[0]
        # exact ZOH recursion y[n+1] = e y[n] + (1-e) k u[n], vectorized by lfilter
        out[1:], _ = lfilter([(1.0 - e) * k], [1.0, -e], u, zi=np.array([e * y[0]]))
        return out

    res = least_squares(lambda p: model(p) - y, x0=[tau0, k0], bounds=([0.02, 0.1], [10.0, 5.0]))
    return FirstOrderFit(tau=float(res.x[0]), k=float(res.x[1]), rmse=float(np.sqrt(np.mean(res.fun ** 2))))


def _course_sim(k: np.ndarray, u: np.ndarray, x0: np.ndarray, dt: float) -> np.ndarray:
    k1, k2, k3, k4 = k
    A = np.array([[-k1, k2], [-k3, k4]])
    B = np.array([k1, k3])
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2] = A * dt, B * dt
    E = expm(M)
    Ad, Bd = E[:2, :2], E[:2, 2]
    X = np.empty((u.size + 1, 2))
    X[0] = x0
    for n in range(u.size):
        X[n + 1] = Ad @ X[n] + Bd * u[n]
    return X


def fit_course(rec: StepRecord, x3_weight: float = 1.0) -> CourseFit:
    """k1..k4 of the C.1 course model fitted to chi and x3 together (chi alone
    fixes only k1, k4 and the product k2 k3)."""
    dt = float(np.median(np.diff(rec.t)))
    u = rec.cmd[:-1]
    x0 = np.array([rec.y[0], rec.y2[0]])

    def resid(k):
        X = _course_sim(k, u, x0, dt)
        return np.concatenate([X[:, 0] - rec.y, x3_weight * (X[:, 1] - rec.y2)])

    # k1 is left free in sign: a bank-to-turn aircraft's course first moves
    # the wrong way (adverse yaw) and only then follows the bank, which this
    # form can only express with k1 < 0 (C.1's k1 > 0 is an instant course rate)
    res = least_squares(resid, x0=[2.0, 3.0, 2.0, 0.5], bounds=([-20.0] * 4, [20.0] * 4))
    n = rec.y.size
    return CourseFit(*(float(v) for v in res.x), rmse_chi=float(np.sqrt(np.mean(res.fun[:n] ** 2))),
                     rmse_x3=float(np.sqrt(np.mean((res.fun[n:] / x3_weight) ** 2))))


# default test programmes: doublets that return near trim, so one trim serves
# the whole test and the speed/height excursions stay in the linear range
A_TEST = [(0.0, 1.0), (1.0, 4.0), (-1.0, 4.0), (0.0, 4.0)]
GAMMA_TEST = [(0.0, 1.0), (0.05, 5.0), (-0.05, 5.0), (0.0, 5.0)]
COURSE_TEST = [(0.0, 1.0), (0.3, 8.0), (0.0, 8.0)]


def identify(plant=None, root: str | None = None, v0: float = 25.0) -> Identified:
    """Fly the three step tests on ``plant`` (a RascalPlant; made from ``root``
    if None) and fit the C.1 model forms."""
    if plant is None:
        from tools.sim.fixedwing.jsbsim_plant import RascalPlant
        plant = RascalPlant(root=root)
    t0 = time.perf_counter()
    ra = step_test(plant, "a", A_TEST, v0)
    rg = step_test(plant, "gamma", GAMMA_TEST, v0)
    rc = step_test(plant, "course", COURSE_TEST, v0)
    wall = time.perf_counter() - t0
    fa, fg, fc = fit_first_order(ra), fit_first_order(rg), fit_course(rc)
    sim = float(ra.t[-1] + rg.t[-1] + rc.t[-1])
    return Identified(tau_a_s=fa.tau, k_a=fa.k, rmse_a=fa.rmse, tau_gamma_s=fg.tau, k_gamma=fg.k,
                      rmse_gamma=fg.rmse, k1=fc.k1, k2=fc.k2, k3=fc.k3, k4=fc.k4, rmse_chi=fc.rmse_chi,
                      rmse_x3=fc.rmse_x3, sim_s=sim, wall_s=wall)


@dataclass
class StepMetrics:
    rise_s: float       # 10 % -> 90 % of the step
    overshoot: float    # peak above the step, fraction of the step
    settle_s: float     # last time outside +-5 % of the step, after the step


def step_metrics(t: np.ndarray, y: np.ndarray, t_step: float, amp: float, window_s: float = 8.0) -> StepMetrics:
    """Rise time, overshoot and 5 % settling time of ``y`` for a step of ``amp``
    at ``t_step`` (y measured from its pre-step value)."""
    m = (t >= t_step) & (t < t_step + window_s)
    tt, yy = t[m] - t_step, (y[m] - y[np.searchsorted(t, t_step)]) / amp
    if not np.any(yy >= 0.9):
        return StepMetrics(float("inf"), float(yy.max() - 1.0), float("inf"))
    r10, r90 = tt[np.argmax(yy >= 0.1)], tt[np.argmax(yy >= 0.9)]
    out = np.nonzero(np.abs(yy - 1.0) > 0.05)[0]
    return StepMetrics(float(r90 - r10), float(yy.max() - 1.0), float(tt[out[-1]]) if out.size else 0.0)


def c1_course_response(rec: StepRecord, k=(THESIS_C1["k1"], THESIS_C1["k2"], THESIS_C1["k3"], THESIS_C1["k4"])):
    """chi of the C.1 course model driven by the recorded course command."""
    dt = float(np.median(np.diff(rec.t)))
    return _course_sim(np.asarray(k, float), rec.cmd[:-1], np.array([rec.y[0], rec.y2[0]]), dt)[:, 0]


# --- the course model the model-based controllers use on the JSBSim plant ------------------
# Why: the thesis' C.1 values describe the FlightGear autopilot; on this JSBSim autopilot they
# give 0.10 rad rms course error on the identification doublet (0.011 rad refitted), and the MPC
# planning with them drives the landing into a +-2..5 m lateral limit cycle (measured, 4 of 4
# starts aborted). The speed and flight-path-angle responses match C.1 closely (see identify()),
# so only the course parameters are replaced, as thesis 7.3 did for its FlightGear autopilots.

# identify_rascal_course() on jsbsim 1.3.3 with the Rascal110-JSBSim of ../shared/jsbsim;
# tests/test_sim_fixedwing.py re-identifies and checks these
RASCAL_JSBSIM_COURSE = (-1.05468049, 3.32655889, 2.91366019, -4.18547182)
COURSE_ID_DT = 0.025  # s


def course_sequence(t: float) -> float:
    """The course-command doublet of the identification (rad, t in s, 9 s long)."""
    return 0.15 if t < 3 else (-0.1 if t < 6 else 0.05)


def _course_residual(plant, v: float):
    """Residual function k -> model course minus the plant's course [rad] over course_sequence."""
    dt = COURSE_ID_DT
    plant.reset(0.0, 0.0, 100.0, v, 0.0)
    n = int(round(9.0 / dt))
    u = np.array([course_sequence(i * dt) for i in range(n)])
    chi = np.array([plant.step(0.0, 0.0, c, dt).chi for c in u])
    return lambda k: _course_sim(np.asarray(k, float), u, np.zeros(2), dt)[1:, 0] - chi


def identify_rascal_course(plant, v: float = 20.0) -> tuple[np.ndarray, float, float]:
    """(k1..k4, rms course fit error [rad], rms error of the C.1 values [rad]) from the
    plant's course response to course_sequence at speed v [m/s]."""
    from control.fixedwing.model import FixedWingParams

    resid = _course_residual(plant, v)
    p0 = FixedWingParams()
    k0 = np.array([p0.k1, p0.k2, p0.k3, p0.k4])
    sol = least_squares(resid, k0)
    rms0 = float(np.sqrt(np.mean(resid(k0) ** 2)))
    return sol.x, float(np.sqrt(np.mean(sol.fun ** 2))), rms0


def course_fit_rms(plant, k, v: float = 20.0) -> float:
    """rms course error [rad] of the model with constants k against the plant's response."""
    return float(np.sqrt(np.mean(_course_residual(plant, v)(k) ** 2)))


def rascal_jsbsim_params():
    """C.1 parameters (control.fixedwing.model.FixedWingParams) with the course model
    identified on the JSBSim plant."""
    from control.fixedwing.model import FixedWingParams

    k1, k2, k3, k4 = RASCAL_JSBSIM_COURSE
    return FixedWingParams(k1=k1, k2=k2, k3=k3, k4=k4)
