"""Cooperative error-state EKF holding both vehicles (thesis 6.2.2, Algorithm 4).

Each vehicle runs one instance of this filter; it estimates itself *and* the other vehicle.
A step (nominally 50 Hz) predicts both vehicles (strapdown with that vehicle's IMU if given,
otherwise a free constant-velocity model), then stacks whatever measurements arrived (any
subset, including none) into one Joseph-form update.

Time handling: every measurement carries the time it was taken. Measurements taken within the
current step interval are applied with a τ-correction (see update.py); measurements taken
earlier, but still inside a short history buffer, trigger a re-predict from the step they
belong to; older ones, or ones from too far in the future, are refused and counted by reason.
Measurements slightly in the future are queued until the filter reaches their time.

Why not filterpy's ExtendedKalmanFilter: it works on an additive state vector (no
multiplicative quaternion error state) with a fixed measurement size, and one of its updates
alone takes most of the 0.1 ms step budget, 2-3x our compiled update (benchmarks/estimation.py
reports filterpy_update_us and update_vs_filterpy). filterpy's Joseph-form KalmanFilter.update serves instead as the
independent reference for our update in tests/test_estimation_update.py and as the benchmark
peer.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Iterable, Optional

import numpy as np

from estimation.measurements import (MEASUREMENT_TYPES, PACK_LEN, ROWS, ImuSample, Measurement, position_aided_vehicles,
                                     vehicle_index)
from estimation.outputs import FilterOutput, RelativeState, VehicleEstimate
from estimation.quaternion import quat_exp, quat_multiply, quat_normalize, quat_to_rot, rot_to_euler
from estimation.step_inputs import check_accel, check_imu
from estimation.kernels import MODE_ACCEL, MODE_FREE, MODE_IMU, assemble_rows, predict_slots, publish, update_joint
from estimation.update import MAX_ROWS, gate_thresholds, joseph_update, mahalanobis2, measurement_rows, write_rows
from estimation.vehicle_model import NE, NX, ProcessNoise, propagate_free, propagate_strapdown

N = 2 * NE  # joint error-state size



@dataclass(frozen=True)
class VehicleInit:
    """Initial estimate of one vehicle: pos/vel ENU (m, m/s), quat body FLU -> ENU [w,x,y,z],
    cov 15x15 error-state covariance (or its 15 diagonal entries), biases FLU."""

    pos: np.ndarray
    vel: np.ndarray
    quat: np.ndarray
    cov: np.ndarray
    accel_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gyro_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        for name, n in (("pos", 3), ("vel", 3), ("quat", 4), ("accel_bias", 3), ("gyro_bias", 3)):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise ValueError(f"VehicleInit.{name} must be {n} finite numbers, got {a!r}")
            object.__setattr__(self, name, a)
        object.__setattr__(self, "quat", quat_normalize(self.quat))
        c = np.asarray(self.cov, dtype=float)
        if c.shape == (NE,):
            c = np.diag(c)
        if c.shape != (NE, NE) or not np.all(np.isfinite(c)):
            raise ValueError(f"VehicleInit.cov must be finite 15x15 or (15,), got shape {c.shape}")
        try:
            np.linalg.cholesky(c)
        except np.linalg.LinAlgError:
            raise ValueError("VehicleInit.cov is not positive definite") from None
        object.__setattr__(self, "cov", 0.5 * c + 0.5 * c.T)

    def nominal(self) -> np.ndarray:
        return np.concatenate([self.pos, self.vel, self.quat, self.accel_bias, self.gyro_bias])


@dataclass(frozen=True)
class EkfConfig:
    """own: which vehicle runs this filter ("drone"/"boat"); other_timeout_s: age (s) of the
    other vehicle's newest accepted measurement beyond which it is flagged unreliable;
    history_s: how far back (s) a late measurement is re-predicted; max_future_s: how far ahead
    of the filter a measurement may be queued; max_substep_s: longest single prediction step;
    gate_prob: chi-square innovation gate probability per measurement."""

    own: str = "drone"
    other_timeout_s: float = 1.0
    history_s: float = 1.0
    max_future_s: float = 0.5
    max_substep_s: float = 0.05
    gate_prob: float = 0.9999
    noise_drone: ProcessNoise = field(default_factory=ProcessNoise)
    noise_boat: ProcessNoise = field(default_factory=ProcessNoise)
    nominal_dt: float = 0.02
    use_numba: bool = True  # False: the plain numpy reference path (same maths, ~4x slower)

    def __post_init__(self):
        vehicle_index(self.own)
        for name in ("other_timeout_s", "history_s", "max_future_s", "max_substep_s", "nominal_dt"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"EkfConfig.{name} must be finite and > 0, got {v!r}")
        gate_thresholds(self.gate_prob)


class CooperativeEKF:
    """Joint EKF of drone and boat (30 error states). Use `step()` at the filter rate and
    `output()` to publish; `rejected` counts refused inputs by reason."""

    def __init__(self, t0: float, drone: VehicleInit, boat: VehicleInit, config: EkfConfig = EkfConfig()):
        if not math.isfinite(float(t0)):
            raise ValueError(f"t0 must be finite, got {t0!r}")
        self.cfg = config
        self.t = float(t0)
        self.own = vehicle_index(config.own)
        self.other = 1 - self.own
        self.noise = (config.noise_drone, config.noise_boat)
        self._noise_arr = np.array([[n.accel_nd, n.gyro_nd, n.accel_bias_rw, n.gyro_bias_rw, n.free_accel_nd,
                                     n.free_rot_nd, n.known_accel_nd] for n in self.noise])
        self._gate = gate_thresholds(config.gate_prob)
        self._gate_arr = np.array([-1.0] + [self._gate[d] for d in range(1, 7)])
        self.X = np.stack([drone.nominal(), boat.nominal()])  # (2, 16)
        self.P = np.zeros((N, N))
        self.P[:NE, :NE] = drone.cov
        self.P[NE:, NE:] = boat.cov
        self.rejected: Counter = Counter()
        self.n_updates = 0
        self.n_measurements = 0
        self.last_aiding = [-math.inf, -math.inf]
        self._pending: list[Measurement] = []
        # preallocated work arrays: one 50 Hz step should not allocate per measurement
        self._F = np.zeros((N, N))
        self._Q = np.zeros((N, N))
        self._H = np.zeros((MAX_ROWS, N))
        self._y = np.zeros(MAX_ROWS)
        self._R = np.zeros((MAX_ROWS, MAX_ROWS))
        self._X0 = np.zeros((2, NX))
        self._P0 = np.zeros((N, N))
        self._pk = np.zeros((MAX_ROWS, PACK_LEN))
        self._starts = np.zeros(MAX_ROWS + 1, dtype=np.int64)
        self._acc = np.zeros(MAX_ROWS, dtype=np.bool_)
        nh = max(2, int(math.ceil(config.history_s / config.nominal_dt)) + 1)
        self._hX = np.zeros((nh, 2, NX))
        self._hP = np.zeros((nh, N, N))
        self._ht = np.full(nh, -math.inf)
        self._hdt = np.zeros(nh)
        self._himu: list = [None] * nh
        self._hf = np.zeros((nh, 2, 3))  # the IMU samples of each slot for the compiled replay
        self._hw = np.zeros((nh, 2, 3))
        self._huse = np.zeros((nh, 2), dtype=np.int8)  # kernels.MODE_* of each vehicle per slot
        self._use_tmp = np.zeros(2, dtype=np.int8)
        self._slot = np.zeros(1, dtype=np.int64)  # the one slot a filter step predicts
        self._hmeas: list = [[] for _ in range(nh)]
        self._nh = nh
        self._head = -1  # slot of the newest step
        self._count = 0  # number of filled slots

    # ------------------------------------------------------------------ prediction
    def _predict(self, dt: float, imu: tuple) -> None:
        """The numpy reference prediction (use_numba=False); the compiled path is
        kernels.predict_slots, called from _safe_predict. imu: per vehicle an ImuSample, a known
        acceleration (3,) ENU m/s^2, or None (free model)."""
        n_sub = max(1, int(math.ceil(dt / self.cfg.max_substep_s - 1e-9)))
        h = dt / n_sub
        F, Q = self._F, self._Q
        for _ in range(n_sub):
            for i in (0, 1):
                sl = slice(NE * i, NE * (i + 1))
                u = imu[i]
                if isinstance(u, ImuSample):
                    propagate_strapdown(self.X[i], u.accel, u.gyro, h, self.noise[i], F[sl, sl], Q[sl, sl])
                else:
                    propagate_free(self.X[i], h, self.noise[i], F[sl, sl], Q[sl, sl], accel=u)
            P = F @ self.P @ F.T
            P += Q
            self.P = P

    def _safe_predict(self, dt: float, imu: tuple, count: bool) -> tuple:
        """_predict that never leaves a non-finite state: on overflow (only reachable with
        absurd covariances, e.g. 1e308 m^2) it falls back to the free model, and failing that
        holds the previous state. Returns the IMU tuple actually used."""
        if self.cfg.use_numba:
            # the IMU arrays go straight into the history slot this step will be pushed to,
            # where a replay finds them, and the kernel stores the predicted X, P there too
            s = (self._head + 1) % self._nh
            f, w, use = self._hf[s], self._hw[s], self._huse[s]
            for i, u in enumerate(imu):
                if u is None:
                    use[i] = MODE_FREE
                elif isinstance(u, ImuSample):
                    use[i] = MODE_IMU
                    f[i], w[i] = u.accel, u.gyro
                else:
                    use[i] = MODE_ACCEL
                    f[i] = u
            self._hdt[s] = dt  # as _push records it right after
            self._slot[0] = s
            status = predict_slots(self.X, self.P, self._F, self._Q, self._hX, self._hP, self._hf, self._hw,
                                   self._huse, self._hdt, self._slot, self.cfg.max_substep_s, self._noise_arr,
                                   self._X0, self._P0, self._use_tmp, False)
            if status == 0:
                return imu
            if count:
                self.rejected["nonfinite_predict"] += 1
            return (None, None)
        X0, P0 = self.X.copy(), self.P.copy()
        for use in (imu, (None, None)):
            with np.errstate(over="ignore", invalid="ignore"):  # overflow is detected just below
                self._predict(dt, use)
            if np.isfinite(self.X).all() and np.isfinite(self.P).all():
                return use
            if count:
                self.rejected["nonfinite_predict"] += 1
                count = False
            self.X, self.P = X0.copy(), P0.copy()
        return (None, None)

    # ------------------------------------------------------------------ update
    def _update(self, t_slot: float, meas: list, new_ids: set) -> None:
        """Stacked partial update at filter time t_slot with measurements `meas`; rejections are
        counted only for measurements in `new_ids` (re-applications during a replay are not)."""
        if not meas:
            return
        H, y, R = self._H, self._y, self._R
        m = sum(ROWS[z._kind] for z in meas)
        if m > MAX_ROWS:
            # more rows than the buffers hold: apply in consecutive batches (same result for
            # uncorrelated measurements)
            half = len(meas) // 2
            self._update(t_slot, meas[:half], new_ids)
            self._update(t_slot, meas[half:], new_ids)
            return
        if self.cfg.use_numba:
            self._update_compiled(t_slot, meas, new_ids)
            return
        H[:m] = 0.0
        R[:m, :m] = 0.0
        blocks = []
        r = 0
        for z in meas:
            k = write_rows(z, self.X, t_slot - z.t, H, y, R, r)
            if k < 0:
                if id(z) in new_ids:
                    self.rejected["heading_undefined"] += 1
                H[r:r + measurement_rows(z)] = 0.0
                continue
            blocks.append((z, r, r + k))
            r += k
        if not blocks:
            return
        m = r
        Hm, Rm, ym = H[:m], R[:m, :m], y[:m]
        PHt = self.P @ Hm.T
        S = Hm @ PHt + Rm
        keep = []
        for z, a, b in blocks:
            d2 = mahalanobis2(S[a:b, a:b], ym[a:b])
            if d2 <= self._gate[b - a]:
                keep.append((z, a, b))
            elif id(z) in new_ids:
                self.rejected["gate"] += 1  # also a non-PD block (d2 = inf), as the compiled path
        if not keep:
            return
        if len(keep) != len(blocks):
            idx = np.concatenate([np.arange(a, b) for _, a, b in keep])
            Hm, Rm, ym, PHt = Hm[idx], Rm[np.ix_(idx, idx)], ym[idx], PHt[:, idx]
            S = S[np.ix_(idx, idx)]
        try:
            dx, Pn = joseph_update(self.P, Hm, Rm, ym, PHt, S)
        except np.linalg.LinAlgError:
            self.rejected["singular"] += sum(1 for z, _, _ in keep if id(z) in new_ids)
            return
        if not (math.isfinite(float(dx.sum())) and math.isfinite(float(Pn.sum()))):
            self.rejected["nonfinite_update"] += sum(1 for z, _, _ in keep if id(z) in new_ids)
            return
        self._inject(dx)
        self.P = Pn
        self._accepted([z for z, _, _ in keep], new_ids)

    def _accepted(self, zs: list, new_ids: set) -> None:
        self.n_updates += 1
        for z in zs:
            if id(z) in new_ids:
                self.n_measurements += 1
            for i in position_aided_vehicles(z):
                if z.t > self.last_aiding[i]:
                    self.last_aiding[i] = z.t

    def _update_compiled(self, t_slot: float, meas: list, new_ids: set) -> None:
        """The same update as the numpy path of _update, with row assembly, gating and the
        Joseph update in compiled kernels (kernels.py)."""
        nm = len(meas)
        pk = self._pk
        for j, z in enumerate(meas):
            pk[j] = z._packed
        starts = self._starts[:nm + 1]
        m = assemble_rows(self.X, pk, nm, t_slot, self._H, self._y, self._R, starts)
        acc = self._acc[:nm]
        status = update_joint(self.X, self.P, self._H, self._R, self._y, m, starts, self._gate_arr, acc)
        acc = acc.tolist()  # Python bools for the bookkeeping loops
        for j, z in enumerate(meas):
            if not acc[j] and id(z) in new_ids:
                self.rejected["heading_undefined" if starts[j] == starts[j + 1] else "gate"] += 1
        if status == 0:
            self._accepted([z for j, z in enumerate(meas) if acc[j]], new_ids)
        elif status in (2, 3):
            self.rejected["singular" if status == 2 else "nonfinite_update"] += sum(
                1 for j, z in enumerate(meas) if acc[j] and id(z) in new_ids)

    def _inject(self, dx: np.ndarray) -> None:
        # the error-state reset Jacobian I - [δθ/2]x is taken as identity: δθ per 50 Hz update
        # is milliradians, and the Monte-Carlo NEES test shows no resulting inconsistency
        for i in (0, 1):
            d = dx[NE * i:NE * (i + 1)]
            x = self.X[i]
            x[0:6] += d[0:6]
            # global attitude error: R_true = Exp(δθ) R  =>  q_true = Exp(δθ) ⊗ q
            x[6:10] = quat_normalize(quat_multiply(quat_exp(d[6:9]), x[6:10]))
            x[10:16] += d[9:15]

    # ------------------------------------------------------------------ history
    def _push(self, t: float, dt: float, imu: tuple, meas: list) -> int:
        self._head = (self._head + 1) % self._nh
        s = self._head
        self._count = min(self._count + 1, self._nh)
        self._ht[s] = t
        self._hdt[s] = dt
        self._himu[s] = imu
        self._hmeas[s] = meas
        if not self.cfg.use_numba:  # the compiled prediction has stored X, P in the slot already
            np.copyto(self._hX[s], self.X)
            np.copyto(self._hP[s], self.P)
        return s

    def _slot_age(self, tz: float) -> int:
        """Age (0 = newest step) of the history slot a measurement taken at tz belongs to: the
        oldest slot with time >= tz, as a left-sided search over the slot times, walking back
        from the newest since late measurements are a few steps old; -1 when none qualifies
        (tz after the newest step, or before the oldest slot's interval)."""
        ht, nh, head = self._ht, self._nh, self._head
        if not ht[head] >= tz:
            return -1
        a = 0
        while a + 1 < self._count and ht[(head - a - 1) % nh] >= tz:
            a += 1
        if a == self._count - 1:
            s = (head - a) % nh
            if tz <= ht[s] - self._hdt[s]:
                return -1
        return a

    def _replay(self, late: list, new_ids: set) -> bool:
        """Insert late measurements into the steps they belong to and re-run from the earliest;
        False (nothing re-run) when all of them are older than the history buffer."""
        first = -1
        for z in late:
            # slot k covers (t_k - dt_k, t_k]
            a = self._slot_age(z.t)
            if a < 0:
                self.rejected["too_old"] += 1
                continue
            s = (self._head - a) % self._nh
            self._hmeas[s] = self._hmeas[s] + [z]
            new_ids.add(id(z))
            first = max(first, a)
        if first < 0:
            return False
        nh, head = self._nh, self._head
        s = (head - first) % nh
        np.copyto(self.X, self._hX[s])
        self.P = self._hP[s].copy()
        self._update(self._ht[s], self._hmeas[s], new_ids)
        rest = [(head - a) % nh for a in range(first - 1, -1, -1)]
        if not self.cfg.use_numba:
            for s in rest:
                self._safe_predict(self._hdt[s], self._himu[s], count=False)
                np.copyto(self._hX[s], self.X)
                np.copyto(self._hP[s], self.P)
                self._update(self._ht[s], self._hmeas[s], new_ids)
            return True
        # compiled: re-predict runs of slots in one call each, updating where measurements are
        j = 0
        while j < len(rest):
            k = j
            while k < len(rest) - 1 and not self._hmeas[rest[k]]:
                k += 1
            predict_slots(self.X, self.P, self._F, self._Q, self._hX, self._hP, self._hf, self._hw, self._huse,
                          self._hdt, np.array(rest[j:k + 1], dtype=np.int64), self.cfg.max_substep_s,
                          self._noise_arr, self._X0, self._P0, self._use_tmp, True)
            self._update(self._ht[rest[k]], self._hmeas[rest[k]], new_ids)
            j = k + 1
        return True

    # ------------------------------------------------------------------ public
    def step(self, t: float, imu_drone: Optional[ImuSample] = None, imu_boat: Optional[ImuSample] = None,
             measurements: Iterable[Measurement] = (), accel_drone=None, accel_boat=None) -> None:
        """Advance the filter to time t (s) and apply the measurements that arrived.

        imu_drone / imu_boat: the IMU sample held over (t_prev, t] for that vehicle, or None to
        use the free model. accel_drone / accel_boat: for a vehicle without an IMU sample, its
        known acceleration over the step (ENU m/s^2, e.g. the response to the commands the
        drone sent the boat), predicted with ProcessNoise.known_accel_nd; ignored when that
        vehicle's IMU sample is given. measurements: any subset (including none) of GnssFix,
        RelativeBaseline, HeightFix, HeadingFix, SharedState, each stamped with the time it
        was taken. Raises ValueError for a non-finite or non-increasing t or wrong input types;
        late / future / outlier measurements are counted in `rejected` instead."""
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise ValueError(f"step time must be a number, got {t!r}") from None
        if not math.isfinite(t):
            raise ValueError(f"step time must be finite, got {t}")
        if not t > self.t:
            raise ValueError(f"step time {t!r} is not after the filter time {self.t!r} (non-monotonic)")
        t_prev = self.t
        tol = 0.5 * self.cfg.nominal_dt
        imu = []
        for name, sample, accel in (("drone", imu_drone, accel_drone), ("boat", imu_boat, accel_boat)):
            u, why = check_imu(sample, t_prev, t, tol, name)
            if why is not None:
                self.rejected[why] += 1
            if u is None:  # no usable IMU sample: the known acceleration, if any
                u, why = check_accel(accel, name)
                if why is not None:
                    self.rejected[why] += 1
            imu.append(u)
        imu = tuple(imu)
        now, late = [], []
        for z in measurements:
            if not isinstance(z, MEASUREMENT_TYPES):
                raise ValueError(f"unsupported measurement type {type(z).__name__}")
            self._pending.append(z)
        keep = []
        for z in self._pending:
            if z.t > t + self.cfg.max_future_s:
                self.rejected["future"] += 1
            elif z.t > t:
                keep.append(z)
            elif z.t > t_prev:
                now.append(z)
            else:
                late.append(z)
        self._pending = keep

        imu = self._safe_predict(t - t_prev, imu, count=True)
        self.t = t
        self._push(t, t - t_prev, imu, now)
        new_ids = {id(z) for z in now}
        # a replay re-runs the newest step too, so it applies `now` as well
        if not (late and self._replay(late, new_ids)):
            self._update(t, now, new_ids)

    def is_reliable(self, vehicle: int) -> bool:
        """True when vehicle (0 drone, 1 boat) had an accepted position measurement within the timeout."""
        return (self.t - self.last_aiding[vehicle]) <= self.cfg.other_timeout_s

    def _vehicle(self, i: int) -> VehicleEstimate:
        x = self.X[i].copy()  # one private copy; the published vectors are disjoint views of it
        R = quat_to_rot(x[6:10])
        age = self.t - self.last_aiding[i]
        return VehicleEstimate(
            pos=x[0:3], vel=x[3:6], quat=x[6:10], euler=rot_to_euler(R),
            vel_body=R.T @ x[3:6], accel_bias=x[10:13], gyro_bias=x[13:16],
            cov=self.P[NE * i:NE * (i + 1), NE * i:NE * (i + 1)].copy(), aiding_age_s=age,
            reliable=age <= self.cfg.other_timeout_s)

    def relative(self) -> RelativeState:
        """Drone minus boat [Δx, Δy, Δh] and rates (ENU) with their 6x6 covariance."""
        d = self.X[0, 0:6] - self.X[1, 0:6]
        a, b = slice(0, 6), slice(NE, NE + 6)
        P = self.P
        cov = P[a, a] + P[b, b] - P[a, b] - P[b, a]
        age = self.t - self.last_aiding[self.other]
        return RelativeState(t=self.t, pos=d[0:3], vel=d[3:6], cov=0.5 * (cov + cov.T),
                             reliable=age <= self.cfg.other_timeout_s, other_age_s=age)

    def output(self) -> FilterOutput:
        """The published estimate (thesis Algorithm 4 'Publish')."""
        if not self.cfg.use_numba:
            rel = self.relative()
            return FilterOutput(t=self.t, drone=self._vehicle(0), boat=self._vehicle(1), relative=rel,
                                other_reliable=rel.reliable, rejected=dict(self.rejected))
        # compiled: the same quantities from one kernel call (fresh arrays; the published vectors
        # are disjoint views of them)
        Xc, euler, vel_body, cov, d, rel_cov = publish(self.X, self.P)
        veh = []
        for i in (0, 1):
            x = Xc[i]
            age = self.t - self.last_aiding[i]
            veh.append(VehicleEstimate(
                pos=x[0:3], vel=x[3:6], quat=x[6:10], euler=euler[i], vel_body=vel_body[i], accel_bias=x[10:13],
                gyro_bias=x[13:16], cov=cov[i], aiding_age_s=age, reliable=age <= self.cfg.other_timeout_s))
        age = self.t - self.last_aiding[self.other]
        rel = RelativeState(t=self.t, pos=d[0:3], vel=d[3:6], cov=rel_cov, reliable=age <= self.cfg.other_timeout_s,
                            other_age_s=age)
        return FilterOutput(t=self.t, drone=veh[0], boat=veh[1], relative=rel, other_reliable=rel.reliable,
                            rejected=dict(self.rejected))

