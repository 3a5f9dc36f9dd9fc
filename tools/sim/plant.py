"""Truth side of the simulator: the nonlinear quadcopter (3.18, drag, second-order
attitude) and boat (3.21) models, heave waves, wind, and the IMUs.

Frames: ENU (m, m/s); drone attitude roll/pitch/yaw = FLU ZYX Euler angles (the
angles of control.models.quad_nonlinear); the boat rides flat with yaw = course.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from control.quadboat.model import BoatParams, QuadParams, quad_nonlinear
from estimation import GRAVITY_ENU, ImuSample
from estimation.quaternion import euler_to_quat

from tools.sim import plant_kernels as K
from tools.sim.scenarios import Scenario

_GRAVITY_Z = float(GRAVITY_ENU[2])


@dataclass
class Waves:
    """Deck heave: sum of sinusoids z(t) (m, up, about the mean deck level)."""

    amp: np.ndarray
    omega: np.ndarray
    phase: np.ndarray

    def z(self, t):
        t = np.asarray(t, float)[..., None]
        return np.sum(self.amp * np.sin(self.omega * t + self.phase), axis=-1)

    def zdot(self, t):
        t = np.asarray(t, float)[..., None]
        return np.sum(self.amp * self.omega * np.cos(self.omega * t + self.phase), axis=-1)

    def zddot(self, t):
        t = np.asarray(t, float)[..., None]
        return np.sum(-self.amp * self.omega**2 * np.sin(self.omega * t + self.phase), axis=-1)


@dataclass
class Wind:
    """Horizontal wind acceleration on the drone (m/s^2): steady part plus gust windows."""

    steady: np.ndarray
    gusts: list  # (t0, t1, accel (2,))

    def __call__(self, t: float) -> np.ndarray:
        a = self.steady.copy()
        for t0, t1, g in self.gusts:
            if t0 <= t < t1:
                a = a + g
        return np.array([a[0], a[1], 0.0])

    def arrays(self) -> tuple:
        """(steady (2,), gust starts (n,), ends (n,), accelerations (n, 2)) for plant_kernels."""
        t0 = np.array([g[0] for g in self.gusts], float)
        t1 = np.array([g[1] for g in self.gusts], float)
        acc = np.array([g[2] for g in self.gusts], float).reshape(len(self.gusts), 2)
        return np.asarray(self.steady, float)[:2].copy(), t0, t1, acc


def draw_environment(sc: Scenario, rng: np.random.Generator) -> tuple[Waves, Wind]:
    amp = np.array([w.amplitude for w in sc.waves], float)
    omega = np.array([2 * np.pi / w.period for w in sc.waves], float)
    waves = Waves(amp, omega, rng.uniform(0, 2 * np.pi, len(amp)))
    ang = rng.uniform(-np.pi, np.pi)
    steady = sc.steady_wind * np.array([np.cos(ang), np.sin(ang)])
    gusts = []
    for g in sc.gusts:
        t0 = rng.uniform(*g.start)
        a = rng.uniform(-np.pi, np.pi)
        gusts.append((t0, t0 + g.duration, g.magnitude * np.array([np.cos(a), np.sin(a)])))
    return waves, Wind(steady, gusts)


def body_rates(phi, th, w1, w2, w3):
    """FLU body rates from the ZYX Euler rates (phi', theta', psi')."""
    p = w1 - w3 * np.sin(th)
    q = w2 * np.cos(phi) + w3 * np.sin(phi) * np.cos(th)
    r = -w2 * np.sin(phi) + w3 * np.cos(phi) * np.cos(th)
    return np.array([p, q, r])


def rot_zyx(phi, th, psi) -> np.ndarray:
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
    return np.array([[cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
                     [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
                     [-st, ct * sf, ct * cf]])


class Plant:
    """Drone + boat truth, integrated with RK4 at the estimator step (commands held).

    Two RK4 substeps of 10 ms for the drone: its fastest mode (pitch, 11 rad/s) gives
    h*w = 0.11, well inside RK4's accurate range; the slow boat takes one. The integrators
    are the compiled ones of plant_kernels (the equations of control.quadboat.model); the
    deck heave at the current time is evaluated once per step and reused."""

    def __init__(self, drone0: np.ndarray, boat0: np.ndarray, waves: Waves, wind: Wind,
                 quad: QuadParams = QuadParams(), boat: BoatParams = BoatParams()):
        self.drone = np.asarray(drone0, float).copy()
        self.boat = np.asarray(boat0, float).copy()
        self.waves, self.wind = waves, wind
        self.quad, self.bp = quad, boat
        self.u_drone = np.zeros(4)  # phi, theta, psidot, vz commands
        self.u_boat = np.array([self.boat[2], self.boat[3]])
        self.motors_off = False
        self.t = 0.0
        self._qp, self._bp = K.quad_params(quad), K.boat_params(boat)
        self._wind = wind.arrays()
        self._waves = tuple(np.ascontiguousarray(a, float) for a in (waves.amp, waves.omega, waves.phase))
        self._deck = np.zeros(3)
        K.deck_heave(self.t, *self._waves, self._deck)
        self._z, self._zdot, self._zddot = self._deck.tolist()

    def deck_z(self, t=None) -> float:
        return self._z if t is None else float(self.waves.z(t))

    def deck_zdot(self, t=None) -> float:
        return self._zdot if t is None else float(self.waves.zdot(t))

    def boat_pos(self) -> np.ndarray:
        return np.array([self.boat[0], self.boat[1], self.deck_z()])

    def boat_vel(self) -> np.ndarray:
        v, chi = self.boat[2], self.boat[3]
        return np.array([v * np.cos(chi), v * np.sin(chi), self.deck_zdot()])

    def drone_deriv(self, t=None) -> np.ndarray:
        return quad_nonlinear(self.drone, self.u_drone, self.t if t is None else t, self.quad, self.wind)

    def advance(self, dt: float) -> None:
        # one compiled call for the drone, the boat and the deck heave at the new time
        self.drone, self.boat = K.plant_step(self.drone, self.boat, np.asarray(self.u_drone, float),
                                             np.asarray(self.u_boat, float), self.t, dt, 2, self._qp, self._bp,
                                             *self._wind, *self._waves, not self.motors_off, self._deck)
        self.t += dt
        self._z, self._zdot, self._zddot = self._deck.tolist()
        if self.motors_off:  # resting on the deck
            self.drone[0:2] = self.boat[0:2] + self._rest_offset
            self.drone[2] = self.deck_z()
            self.drone[3:6] = self.boat_vel()

    def cut_motors(self) -> None:
        self.motors_off = True
        self._rest_offset = self.drone[0:2] - self.boat[0:2]

    # ------------------------------------------------------------------ IMUs
    def drone_imu(self, t: float, rng, accel_noise: float, gyro_noise: float, bias: np.ndarray) -> ImuSample:
        n = rng.standard_normal(6)  # one draw: the same stream as accel (3) then gyro (3)
        f, w = K.drone_imu_noisy(self.drone, np.asarray(self.u_drone, float), self.t, self._qp, *self._wind,
                                 _GRAVITY_Z, bias, float(accel_noise), float(gyro_noise), n)
        # the arrays are the kernel's fresh outputs: the trusted constructor checks finiteness only
        return ImuSample.trusted(t, f, w)

    def boat_vertical_accel(self, rng, noise: float) -> float:
        return self._zddot + noise * rng.standard_normal()

    def drone_quat(self) -> np.ndarray:
        return euler_to_quat(self.drone[6], self.drone[7], self.drone[8])
