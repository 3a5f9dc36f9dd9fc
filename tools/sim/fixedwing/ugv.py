"""The ground vehicle (thesis model 3.8, C.1 time constants) as the truth plant of
the fixed-wing-on-car landing: control.fixedwing.model.ugv_nonlinear
integrated with RK4, plus the physical limits a car has and the linear model
does not (no reversing, a top speed, bounded acceleration command).

ENU frame as :mod:`.jsbsim_plant`: x east, y north (m), course chi from east
towards north (rad), speed v (m/s), acceleration a (m/s^2), seconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from control.fixedwing.model import UGVParams, ugv_nonlinear
from control.mpc.linear_model import rk4_step


@dataclass
class UgvTruth:
    t: float      # s since reset
    x: float      # east, m
    y: float      # north, m
    v: float      # speed, m/s
    a: float      # dv/dt, m/s^2
    chi: float    # course, rad (ENU)
    roof_h: float  # landing-deck (roof) height above the road, m


class UgvPlant:
    """Car of (3.8). ``step`` holds (a_cmd m/s^2, chi_cmd rad) for dt seconds."""

    def __init__(self, params: UGVParams = UGVParams(), roof_h: float = 1.5, v_max: float = 35.0,
                 a_cmd_max: float = 4.0, substep_s: float = 0.01):
        if not (0.0 <= roof_h < 5.0):
            raise ValueError(f"roof_h {roof_h} m outside 0..5 m")
        if v_max <= 0 or a_cmd_max <= 0 or substep_s <= 0:
            raise ValueError("v_max, a_cmd_max and substep_s must be positive")
        self.p = params
        self.roof_h = float(roof_h)
        self.v_max = float(v_max)
        self.a_cmd_max = float(a_cmd_max)
        self.substep_s = float(substep_s)
        self.x = None
        self.t = 0.0

    def reset(self, x: float, y: float, v: float, chi: float) -> UgvTruth:
        for name, val in (("x", x), ("y", y), ("v", v), ("chi", chi)):
            if not math.isfinite(val):
                raise ValueError(f"UgvPlant.reset: {name} = {val} is not finite")
        if not (0.0 <= v <= self.v_max):
            raise ValueError(f"UgvPlant.reset: speed {v} m/s outside 0..{self.v_max}")
        self.x = np.array([x, y, v, 0.0, chi], float)
        self.t = 0.0
        return self.truth()

    def truth(self) -> UgvTruth:
        if self.x is None:
            raise RuntimeError("UgvPlant used before reset")
        x, y, v, a, chi = (float(z) for z in self.x)
        return UgvTruth(self.t, x, y, v, a, chi, self.roof_h)

    def step(self, a_cmd: float, chi_cmd: float, dt: float) -> UgvTruth:
        if self.x is None:
            raise RuntimeError("UgvPlant.step before reset")
        if not (math.isfinite(a_cmd) and math.isfinite(chi_cmd) and math.isfinite(dt)) or dt <= 0:
            raise ValueError(f"UgvPlant.step: bad command a {a_cmd}, chi {chi_cmd}, dt {dt}")
        u = np.array([min(max(a_cmd, -self.a_cmd_max), self.a_cmd_max), chi_cmd])
        n = max(1, int(math.ceil(dt / self.substep_s - 1e-9)))
        h = dt / n
        for _ in range(n):
            self.x = rk4_step(lambda s, uu, t: ugv_nonlinear(s, uu, t, self.p), self.x, u, h, substeps=1,
                              t=self.t)
            self.t += h
            # a car neither reverses nor exceeds its top speed: clamp speed, and
            # the acceleration state with it so it cannot push past the limit
            if self.x[2] < 0.0:
                self.x[2], self.x[3] = 0.0, max(self.x[3], 0.0)
            elif self.x[2] > self.v_max:
                self.x[2], self.x[3] = self.v_max, min(self.x[3], 0.0)
        return self.truth()
