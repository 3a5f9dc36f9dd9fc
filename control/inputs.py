"""Checks of what a landing controller or supervisor is handed each sample (the state, the
deck prediction, a shared plan) and of the command it hands on. One place for all
controllers (control.quadboat.controller, control.quadboat.pd, control.fixedwing.controller, control.fixedwing.pd, control.quadboat.dmpc,
control.vhmpc) and both supervisors.

Every check returns '' when the input may be used, else one line naming the field, its
index, its value and what was wrong with it. A controller that gets a message back refuses
the step (Status.INVALID_INPUT, ok False) before it touches anything: no observer update, no
warm start, no internal clock, so the next good sample is solved as if the bad one had never
arrived. The supervisor treats a refused step like a stale estimate (replay, then abort) and
never cuts the motors on it.

The limits are plausibility bounds, far outside any landing: a value beyond one is a sensor
or estimator fault, a corrupted message or a unit error, not motion. Judging the operating
envelope (too far, too fast, too uncertain to descend) stays with the supervisor. Units m, s,
rad; ENU (quadcopter/boat) or runway frame (fixed-wing/car).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

DISTANCE_MAX_M = 1e4        # relative position: 10 km (the link and the RTK baseline end well before)
SPEED_MAX = 150.0           # m/s: any of the vehicles, either direction
ACCEL_MAX = 16 * 9.80665    # m/s^2: the IMU limit of estimation.step_inputs
RATE_MAX = 35.0             # rad/s: angular rates (the gyro limit of estimation.step_inputs)
ATTITUDE_MAX = math.pi      # rad: roll, pitch
COURSE_MAX = 2 * math.pi    # rad: course offsets and courses (one wrap either way)
HEADING_MAX = 1e3           # rad: a heading may be unwrapped (the controllers wrap it themselves)
GAMMA_MAX = math.pi / 2     # rad: flight-path angle
HEIGHT_MIN_M = -20.0        # m: a drone this far below the mean deck level is in the water
HEIGHT_MAX_M = 1e4
DECK_MAX_M = 20.0           # m: deck heave prediction about the mean deck level
DECK_RATE_MAX = 20.0        # m/s


@dataclass(frozen=True)
class Limit:
    """Name, closed range [lo, hi] and unit of one input field."""

    name: str
    lo: float
    hi: float
    unit: str


def _sym(name: str, m: float, unit: str) -> Limit:
    return Limit(name, -m, m, unit)


# QuadBoatState.x_h (B.2 order), h, vz, psi
QUAD_X_H = (_sym("dx", DISTANCE_MAX_M, "m"), _sym("dy", DISTANCE_MAX_M, "m"), _sym("vx", SPEED_MAX, "m/s"),
            _sym("vy", SPEED_MAX, "m/s"), _sym("phi", ATTITUDE_MAX, "rad"), _sym("theta", ATTITUDE_MAX, "rad"),
            _sym("w1", RATE_MAX, "rad/s"), _sym("w2", RATE_MAX, "rad/s"), _sym("v_usv", SPEED_MAX, "m/s"),
            _sym("dchi_usv", COURSE_MAX, "rad"))
QUAD_H = Limit("h", HEIGHT_MIN_M, HEIGHT_MAX_M, "m")
QUAD_VZ = _sym("vz", SPEED_MAX, "m/s")
QUAD_PSI = _sym("psi", HEADING_MAX, "rad")
HEAVE = _sym("heave", DECK_MAX_M, "m")
HEAVE_RATE = _sym("heave_rate", DECK_RATE_MAX, "m/s")
# fixed-wing x_h [dx, dy, v_uav, a_uav, chi_uav, x3, v_ugv, a_ugv, chi_ugv], h, gamma
FW_X_H = (_sym("dx", DISTANCE_MAX_M, "m"), _sym("dy", DISTANCE_MAX_M, "m"), _sym("v_uav", SPEED_MAX, "m/s"),
          _sym("a_uav", ACCEL_MAX, "m/s^2"), _sym("chi_uav", COURSE_MAX, "rad"), _sym("x3", RATE_MAX, "rad/s"),
          _sym("v_ugv", SPEED_MAX, "m/s"), _sym("a_ugv", ACCEL_MAX, "m/s^2"), _sym("chi_ugv", COURSE_MAX, "rad"))
FW_H = Limit("h", HEIGHT_MIN_M, HEIGHT_MAX_M, "m")
FW_GAMMA = _sym("gamma", GAMMA_MAX, "rad")
# the boat's own navigation state of the distributed controller's boat node
BOAT_NAV = (_sym("x", 1e7, "m"), _sym("y", 1e7, "m"), _sym("v", SPEED_MAX, "m/s"), _sym("chi", HEADING_MAX, "rad"))
CAR_POS = (_sym("car_x", 1e7, "m"), _sym("car_y", 1e7, "m"))

# the commands that leave control/ (LandingCommand fields; the fixed-wing command vector)
LANDING_COMMAND_FIELDS = ("phi", "theta", "psidot", "vz", "v_usv", "chi_usv")
FW_COMMAND_FIELDS = ("a_uav", "gamma", "chi_uav", "a_ugv", "chi_ugv")


def _fmt(lim: Limit) -> str:
    return f"[{lim.lo:g}, {lim.hi:g}] {lim.unit}"


_BOUNDS: dict[int, tuple] = {}


def _bounds(limits: Sequence[Limit]) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) arrays of a limits tuple, kept (a check runs every controller sample)."""
    key = id(limits)
    got = _BOUNDS.get(key)
    if got is None or got[0] is not limits:
        got = _BOUNDS[key] = (limits, np.array([m.lo for m in limits]), np.array([m.hi for m in limits]))
    return got[1], got[2]


def check_values(label: str, value, limits: Sequence[Limit] | Limit, size: int | None = None) -> str:
    """'' if ``value`` is a number (one Limit, size None) or a vector (``limits`` per entry;
    or one Limit for all and ``size`` entries, 0 = any number >= 1) each finite and inside its
    limit, else why not: the first bad entry as label[i] (name) = value."""
    per_entry = not isinstance(limits, Limit)
    n = len(limits) if per_entry else size
    if n is None and isinstance(value, (float, int)):  # the common case, without numpy
        v = float(value)
        if math.isfinite(v) and limits.lo <= v <= limits.hi:
            return ""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return f"{label} must be {'a number' if n is None else f'{n} numbers'}, got {value!r:.60}"
    if n is None:
        if a.ndim != 0:
            return f"{label} must be a number, got an array of shape {a.shape}"
        v = float(a)
        if not math.isfinite(v):
            return f"{label} = {v} is not finite"
        return "" if limits.lo <= v <= limits.hi else f"{label} = {v:g} is outside {_fmt(limits)}"
    if a.ndim == 2 and 1 in a.shape:
        a = a.ravel()  # a column or row vector
    if a.ndim != 1 or (n and a.size != n):
        return f"{label} must be {n or 'one or more'} numbers, got shape {np.shape(value)}"
    if a.size == 0:
        return f"{label} must not be empty"
    if per_entry:
        lo, hi = _bounds(limits)
        bad = ~((a >= lo) & (a <= hi))  # NaN compares False; +-inf falls outside any finite limit
    elif a.min() >= limits.lo and a.max() <= limits.hi:  # (a NaN makes both False)
        return ""
    else:
        bad = ~((a >= limits.lo) & (a <= limits.hi))
    if not bad.any():
        return ""
    lims = limits if per_entry else (limits,) * a.size
    i = int(np.argmax(bad))
    name = f"{label}[{i}] ({lims[i].name})" if per_entry else f"{label}[{i}]"
    v = float(a[i])
    if not math.isfinite(v):
        return f"{name} = {v} is not finite"
    return f"{name} = {v:g} is outside {_fmt(lims[i])}"


def check_deck(heave, heave_rate, n_stages: int | None = None) -> str:
    """The deck prediction: heave (m) and heave_rate (m/s) per stage 0..N, each None (flat
    deck) or n_stages values (any length >= 1 when n_stages is None)."""
    for label, value, lim in (("heave", heave, HEAVE), ("heave_rate", heave_rate, HEAVE_RATE)):
        if value is None:
            continue
        why = check_values(label, value, lim, size=n_stages or 0)
        if why:
            return why
    return ""


def check_quad_state(state) -> str:
    """A QuadBoatState-like state: x_h (10,), h, vz, psi (see QUAD_X_H)."""
    missing = [k for k in ("x_h", "h", "vz", "psi") if not hasattr(state, k)]
    if missing:
        return f"state must be a QuadBoatState (x_h, h, vz, psi), got {type(state).__name__} without {missing}"
    return (check_values("x_h", state.x_h, QUAD_X_H) or check_values("h", state.h, QUAD_H)
            or check_values("vz", state.vz, QUAD_VZ) or check_values("psi", state.psi, QUAD_PSI))


def check_quad_inputs(state, heave=None, heave_rate=None, n_stages: int | None = None) -> str:
    """Everything a quadcopter/boat controller's step(state, heave, heave_rate) is given."""
    return check_quad_state(state) or check_deck(heave, heave_rate, n_stages)


def check_fw_inputs(x_h, h, gamma) -> str:
    """Everything a fixed-wing controller's step(x_h, h, gamma) is given (see FW_X_H)."""
    return check_values("x_h", x_h, FW_X_H) or check_values("h", h, FW_H) or check_values("gamma", gamma, FW_GAMMA)


def check_finite(label: str, value, shape: tuple | None = None) -> str:
    """'' if value is an all-finite array (of ``shape`` if given), else why not."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return f"{label} must be numbers, got {value!r:.60}"
    if shape is not None and a.shape != tuple(shape):
        return f"{label} must have shape {tuple(shape)}, got {a.shape}"
    bad = ~np.isfinite(a)
    if bad.any():
        idx = np.unravel_index(int(np.argmax(bad)), a.shape) if a.ndim else ()
        where = f"[{', '.join(str(int(i)) for i in idx)}]" if idx else ""
        return f"{label}{where} = {float(a[idx])} is not finite"
    return ""


def check_command(values, names: Sequence[str], label: str = "command") -> str:
    """'' if every field of an outgoing command is finite, else the first non-finite one.
    values: an object with the attributes ``names`` (LandingCommand) or a vector of them."""
    if not hasattr(values, "__len__") and all(hasattr(values, n) for n in names):
        vals = [getattr(values, n) for n in names]
    else:
        vals = list(np.asarray(values, dtype=float).ravel())
        if len(vals) != len(names):
            return f"{label} must have {len(names)} fields {tuple(names)}, got {len(vals)}"
    for n, v in zip(names, vals):
        if not math.isfinite(float(v)):
            return f"{label}.{n} = {float(v)} is not finite"
    return ""


def check_plan_arrays(pos, vel, u, t0, dt) -> str:
    """A shared plan (control.quadboat.dmpc.SharedPlan): finite time stamp, positive sample time, finite
    and plausible positions (m) and velocities (m/s), finite inputs."""
    if not (isinstance(t0, (int, float, np.floating, np.integer)) and math.isfinite(float(t0))):
        return f"plan t0 = {t0!r} is not a finite time"
    if not (isinstance(dt, (int, float, np.floating, np.integer)) and math.isfinite(float(dt)) and dt > 0):
        return f"plan dt = {dt!r} must be a finite time > 0"
    for label, a, m in (("pos", pos, DISTANCE_MAX_M), ("vel", vel, SPEED_MAX)):
        why = check_finite(f"plan {label}", a)
        if why:
            return "non-finite entries: " + why
        big = float(np.max(np.abs(a), initial=0.0))
        if big > m:
            return f"plan {label} has |{big:g}| beyond {m:g}"
    why = check_finite("plan u", u)
    return "non-finite entries: " + why if why else ""


def check_supervisor_extra(rel_sigma_m, state_t, other_age_s) -> str:
    """The supervisors' own inputs besides the controller's: the relative-position sigma (m,
    >= 0; +inf = no quality known, which the supervisors judge as too poor), the estimate's time
    stamp (s, finite) and the other vehicle's data age (s; +inf = never received; NaN is not
    allowed for either)."""
    try:
        sigma, ts, age = float(rel_sigma_m), float(state_t), float(other_age_s)
    except (TypeError, ValueError):
        return f"rel_sigma_m / state_t / other_age_s must be numbers, got {rel_sigma_m!r}, {state_t!r}, " \
               f"{other_age_s!r}"
    if not sigma >= 0:
        return f"rel_sigma_m = {sigma} is not a standard deviation (>= 0)"
    if not math.isfinite(ts):
        return f"state_t = {ts} is not finite"
    if math.isnan(age):
        return "other_age_s = nan"
    return ""
