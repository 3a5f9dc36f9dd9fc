"""Typed inputs of the cooperative EKF: IMU samples and time-stamped aiding measurements.

Frames: positions/velocities are ENU (m, m/s) about a common local origin shared by both
vehicles; IMU quantities are body FLU (thesis 2.4). Times are seconds on one common time scale
(e.g. GPST seconds of week); every measurement carries the time it was *taken*, not received.

Vehicles are named by role, `"drone"` and `"boat"`, so a relative quantity always means
drone minus boat (the thesis' Δx = x_uav - x_ugv), whichever vehicle runs the filter.

Every constructor validates shape and finiteness and raises ValueError naming the field, so a
bad sample is refused at the boundary instead of poisoning the filter state.

`ImuSample.trusted`, `GnssFix.trusted` and `RelativeBaseline.trusted` are the fast path for
values a program computed itself (the simulator builds ~50 per simulated second, and the full
validation with a Cholesky per covariance was ~40 % of its non-controller time): they still
refuse a non-finite time or value, but take the covariances as already validated (e.g. the
fields of one measurement built normally) and skip the shape checks. Data read from outside
the program must go through the validating constructors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Union

import numpy as np

VEHICLES = ("drone", "boat")


def vehicle_index(name: str) -> int:
    """0 for "drone", 1 for "boat"; ValueError otherwise."""
    try:
        return VEHICLES.index(name)
    except ValueError:
        raise ValueError(f"vehicle must be one of {VEHICLES}, got {name!r}") from None


def _time(cls: str, t) -> float:
    try:
        t = float(t)
    except (TypeError, ValueError):
        raise ValueError(f"{cls}.t must be a number (s), got {t!r}") from None
    if not math.isfinite(t):
        raise ValueError(f"{cls}.t must be finite, got {t}")
    return t


def _vec(cls: str, name: str, v, n: int) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{cls}.{name} must have shape ({n},), got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{cls}.{name} has non-finite values: {a}")
    return a


def _cov(cls: str, name: str, c, n: int) -> np.ndarray:
    """Symmetric positive-definite n x n covariance; a vector is taken as its diagonal."""
    a = np.asarray(c, dtype=float)
    if a.shape == (n,):
        a = np.diag(a)
    if a.shape != (n, n):
        raise ValueError(f"{cls}.{name} must have shape ({n},{n}) or ({n},), got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{cls}.{name} has non-finite values")
    # cheaper than np.allclose, which dominated the cost of building a measurement
    if float(np.abs(a - a.T).max()) > 1e-9 * float(np.abs(a).max()) + 1e-12:
        raise ValueError(f"{cls}.{name} is not symmetric")
    try:
        np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        raise ValueError(f"{cls}.{name} is not positive definite") from None
    return 0.5 * a + 0.5 * a.T  # halves first: no overflow near float max


def _scalar(cls: str, name: str, v) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{cls}.{name} must be a number, got {v!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{cls}.{name} has non-finite values: {v}")
    return v


def _var(cls: str, name: str, v) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{cls}.{name} must be a number, got {v!r}") from None
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{cls}.{name} must be finite and > 0, got {v}")
    return v


# packed form for the compiled update: kind code, rows, vehicle index, value (6,), cov (6, 6)
KIND_POS, KIND_POSVEL, KIND_BASELINE, KIND_HEIGHT, KIND_HEADING, KIND_SHARED = range(6)
ROWS = (3, 6, 3, 1, 1, 6)


PACK_LEN = 3 + 6 + 36  # kind, vehicle, t, value (6), covariance (6x6 row-major)


def _set(obj, **fields) -> None:
    # a frozen dataclass (without slots) keeps its fields in __dict__, which is where
    # object.__setattr__ would put them too
    obj.__dict__.update(fields)


def _check_packed(cls: str, row: np.ndarray, n: int) -> None:
    """The trusted constructors' remaining check: time and values finite (as Python floats:
    a third of the cost of np.isfinite(...).all() on these few entries)."""
    if not all(map(math.isfinite, row[2:3 + n].tolist())):
        raise ValueError(f"{cls}: non-finite time or value in {row[2:3 + n]}")


def _pack(obj, kind: int, veh: int, z, cov) -> None:
    """Store the measurement once as one flat float row, so a filter step copies a single array
    per measurement into its compiled update instead of five."""
    row = np.zeros(PACK_LEN)
    n = ROWS[kind]
    row[0], row[1], row[2] = kind, veh, obj.t
    row[3:3 + n] = z
    row[9:].reshape(6, 6)[:n, :n] = cov
    object.__setattr__(obj, "_packed", row)
    object.__setattr__(obj, "_kind", kind)


@dataclass(frozen=True)
class ImuSample:
    """One IMU sample: specific force `accel` (m/s^2, FLU; reads +g up when at rest) and
    angular rate `gyro` (rad/s, FLU), taken at time `t` (s)."""

    t: float
    accel: np.ndarray
    gyro: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "t", _time("ImuSample", self.t))
        object.__setattr__(self, "accel", _vec("ImuSample", "accel", self.accel, 3))
        object.__setattr__(self, "gyro", _vec("ImuSample", "gyro", self.gyro, 3))
        # plausibility is judged by the filter (and counted there), so keep the magnitudes handy
        object.__setattr__(self, "_max_abs", (float(np.abs(self.accel).max()), float(np.abs(self.gyro).max())))

    @classmethod
    def trusted(cls, t: float, accel: np.ndarray, gyro: np.ndarray) -> "ImuSample":
        """Fast constructor for a sample the caller computed (float (3,) arrays, stored as
        given): only finiteness is checked (ValueError otherwise). See the module docstring."""
        obj = object.__new__(cls)
        (a0, a1, a2), (g0, g1, g2) = accel.tolist(), gyro.tolist()  # Python floats: cheap scalar checks
        if not all(map(math.isfinite, (t, a0, a1, a2, g0, g1, g2))):
            raise ValueError(f"ImuSample: non-finite t, accel or gyro ({t}, {accel}, {gyro})")
        _set(obj, t=float(t), accel=accel, gyro=gyro,
             _max_abs=(max(abs(a0), abs(a1), abs(a2)), max(abs(g0), abs(g1), abs(g2))))
        return obj


@dataclass(frozen=True)
class GnssFix:
    """Absolute GNSS solution of one vehicle: antenna position `pos` (ENU m) with covariance
    `pos_cov` (3x3 m^2), optionally velocity `vel` (ENU m/s) with `vel_cov` (3x3 (m/s)^2)."""

    t: float
    vehicle: str
    pos: np.ndarray
    pos_cov: np.ndarray
    vel: Optional[np.ndarray] = None
    vel_cov: Optional[np.ndarray] = None

    def __post_init__(self):
        c = "GnssFix"
        object.__setattr__(self, "t", _time(c, self.t))
        vehicle_index(self.vehicle)
        object.__setattr__(self, "pos", _vec(c, "pos", self.pos, 3))
        object.__setattr__(self, "pos_cov", _cov(c, "pos_cov", self.pos_cov, 3))
        if (self.vel is None) != (self.vel_cov is None):
            raise ValueError("GnssFix.vel and GnssFix.vel_cov must be given together")
        if self.vel is not None:
            object.__setattr__(self, "vel", _vec(c, "vel", self.vel, 3))
            object.__setattr__(self, "vel_cov", _cov(c, "vel_cov", self.vel_cov, 3))
            cov = np.zeros((6, 6))
            cov[:3, :3], cov[3:, 3:] = self.pos_cov, self.vel_cov
            _pack(self, KIND_POSVEL, vehicle_index(self.vehicle), np.concatenate((self.pos, self.vel)), cov)
        else:
            _pack(self, KIND_POS, vehicle_index(self.vehicle), self.pos, self.pos_cov)

    @classmethod
    def trusted(cls, t: float, vehicle: str, pos: np.ndarray, pos_cov: np.ndarray,
                vel: Optional[np.ndarray] = None, vel_cov: Optional[np.ndarray] = None) -> "GnssFix":
        """Fast constructor for a fix the caller computed: float (3,) pos/vel, and pos_cov /
        vel_cov that already passed validation (symmetric positive-definite (3, 3), e.g. the
        fields of a GnssFix built normally). Arrays are stored, not copied. Checks only the
        vehicle name and the finiteness of t, pos and vel (ValueError otherwise)."""
        veh = vehicle_index(vehicle)
        if (vel is None) != (vel_cov is None):
            raise ValueError("GnssFix.vel and GnssFix.vel_cov must be given together")
        kind = KIND_POS if vel is None else KIND_POSVEL
        row = np.zeros(PACK_LEN)
        row[0], row[1], row[2] = kind, veh, t
        row[3:6] = pos
        c = row[9:].reshape(6, 6)
        c[:3, :3] = pos_cov
        if vel is not None:
            row[6:9] = vel
            c[3:, 3:] = vel_cov
        _check_packed("GnssFix", row, 3 if vel is None else 6)
        obj = object.__new__(cls)
        _set(obj, t=float(t), vehicle=vehicle, pos=pos, pos_cov=pos_cov, vel=vel, vel_cov=vel_cov, _packed=row,
             _kind=kind)
        return obj


@dataclass(frozen=True)
class RelativeBaseline:
    """RTK / moving-baseline relative position `baseline` = drone antenna minus boat antenna
    (ENU m) with covariance `cov` (3x3 m^2)."""

    t: float
    baseline: np.ndarray
    cov: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "t", _time("RelativeBaseline", self.t))
        object.__setattr__(self, "baseline", _vec("RelativeBaseline", "baseline", self.baseline, 3))
        object.__setattr__(self, "cov", _cov("RelativeBaseline", "cov", self.cov, 3))
        _pack(self, KIND_BASELINE, 0, self.baseline, self.cov)

    @classmethod
    def trusted(cls, t: float, baseline: np.ndarray, cov: np.ndarray) -> "RelativeBaseline":
        """Fast constructor for a baseline the caller computed: float (3,) baseline and a cov
        that already passed validation (stored, not copied). Checks only the finiteness of t
        and baseline (ValueError otherwise)."""
        row = np.zeros(PACK_LEN)
        row[0], row[1], row[2] = KIND_BASELINE, 0, t
        row[3:6] = baseline
        row[9:].reshape(6, 6)[:3, :3] = cov
        _check_packed("RelativeBaseline", row, 3)
        obj = object.__new__(cls)
        _set(obj, t=float(t), baseline=baseline, cov=cov, _packed=row, _kind=KIND_BASELINE)
        return obj


@dataclass(frozen=True)
class HeightFix:
    """Barometric / altimeter height `height` (m, ENU up, same datum as the ENU origin) of one
    vehicle with variance `var` (m^2)."""

    t: float
    vehicle: str
    height: float
    var: float

    def __post_init__(self):
        object.__setattr__(self, "t", _time("HeightFix", self.t))
        vehicle_index(self.vehicle)
        object.__setattr__(self, "height", _scalar("HeightFix", "height", self.height))
        object.__setattr__(self, "var", _var("HeightFix", "var", self.var))
        _pack(self, KIND_HEIGHT, vehicle_index(self.vehicle), [self.height], [[self.var]])


@dataclass(frozen=True)
class HeadingFix:
    """Heading (compass / dual antenna) `yaw` of one vehicle: rad, angle of the body forward
    axis from east, positive counter-clockwise (thesis 2.4); variance `var` (rad^2)."""

    t: float
    vehicle: str
    yaw: float
    var: float

    def __post_init__(self):
        object.__setattr__(self, "t", _time("HeadingFix", self.t))
        vehicle_index(self.vehicle)
        object.__setattr__(self, "yaw", _scalar("HeadingFix", "yaw", self.yaw))
        object.__setattr__(self, "var", _var("HeadingFix", "var", self.var))
        _pack(self, KIND_HEADING, vehicle_index(self.vehicle), [self.yaw], [[self.var]])


@dataclass(frozen=True)
class SharedState:
    """State broadcast by the other vehicle over the link: its position `pos` (ENU m) and
    velocity `vel` (ENU m/s) with joint covariance `cov` (6x6, order pos then vel).

    Treated as an independent measurement; if the sender broadcasts a *filtered* state its
    errors are time-correlated and `cov` should be inflated accordingly."""

    t: float
    vehicle: str
    pos: np.ndarray
    vel: np.ndarray
    cov: np.ndarray

    def __post_init__(self):
        c = "SharedState"
        object.__setattr__(self, "t", _time(c, self.t))
        vehicle_index(self.vehicle)
        object.__setattr__(self, "pos", _vec(c, "pos", self.pos, 3))
        object.__setattr__(self, "vel", _vec(c, "vel", self.vel, 3))
        object.__setattr__(self, "cov", _cov(c, "cov", self.cov, 6))
        _pack(self, KIND_SHARED, vehicle_index(self.vehicle), np.concatenate((self.pos, self.vel)), self.cov)


Measurement = Union[GnssFix, RelativeBaseline, HeightFix, HeadingFix, SharedState]
MEASUREMENT_TYPES = (GnssFix, RelativeBaseline, HeightFix, HeadingFix, SharedState)


def position_aided_vehicles(m: Measurement) -> tuple[int, ...]:
    """Indices of the vehicles whose horizontal position measurement `m` constrains: these
    refresh a vehicle's reliability. Height and heading alone do not, since a vehicle whose
    position is drifting must stay flagged even while its compass keeps reporting."""
    if isinstance(m, RelativeBaseline):
        return (0, 1)
    if isinstance(m, (GnssFix, SharedState)):
        return (vehicle_index(m.vehicle),)
    return ()
