"""Truth plants of the fixed-wing landing behind one small protocol (FwPlant):

* ModelPlant: the thesis' identified closed-loop model (3.7 with the C.1 course model,
  control.models.fixedwing_nonlinear) integrated with RK4: fast, no jsbsim needed;
* the JSBSim Rascal 110 with its TECS and lateral autopilots
  (tools.sim.fixedwing.jsbsim_plant.RascalPlant, optional: ``pip install jsbsim``).

The car is always the UGV model (3.8) (tools.sim.fixedwing.ugv.UgvPlant). Frame: runway-aligned ENU, SI units;
the UAV height h is above the ground.
"""
from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from control.fixedwing.model import FixedWingParams, fixedwing_nonlinear
from control.mpc.linear_model import rk4_step

from tools.sim.fixedwing.jsbsim_plant import FwTruth

G = 9.81
JSBSIM_HELP = ("the JSBSim plant needs the optional jsbsim package and the Rascal 110 data: "
               "`pip install jsbsim` and the JSBSim root (folder with aircraft/ and engine/, in this "
               "checkout ../shared/jsbsim; see tools/sim/fixedwing/jsbsim_plant.py), or run with --plant model")


class FwPlant(Protocol):
    def reset(self, x: float, y: float, h: float, v: float, chi: float): ...

    def step(self, a_cmd: float, gamma_cmd: float, chi_cmd: float, dt: float): ...

    def set_wind(self, wind_enu) -> None: ...


class ModelPlant:
    """fixedwing_nonlinear (state [x, y, h, v, a, gamma, chi, x3]) under RK4, read out as the
    JSBSim plant's FwTruth (pitch, nose down +, taken as -gamma: no angle of attack). Here v is the
    speed through the air; a steady wind adds to the position rates (the model's autopilots
    hold airspeed and air-relative course). Internal RK4 step <= max_dt."""

    def __init__(self, params: FixedWingParams = FixedWingParams(), max_dt: float = 0.02, wind_enu=(0, 0, 0)):
        self.p, self.max_dt = params, float(max_dt)
        self.wind = np.asarray(wind_enu, float)
        self.x = np.zeros(8)
        self.t = 0.0

    def set_wind(self, wind_enu) -> None:
        self.wind = np.asarray(wind_enu, float)

    def _f(self, x, u, t):
        d = fixedwing_nonlinear(x, u, t, self.p)
        d[0:3] += self.wind
        return d

    def reset(self, x, y, h, v, chi) -> FwTruth:
        self.x = np.array([x, y, h, v, 0.0, 0.0, chi, 0.0], float)
        self.t = 0.0
        self._u = np.array([0.0, 0.0, chi])
        return self.truth()

    def step(self, a_cmd, gamma_cmd, chi_cmd, dt) -> FwTruth:
        self._u = np.array([a_cmd, gamma_cmd, chi_cmd], float)
        n = max(1, int(math.ceil(dt / self.max_dt - 1e-9)))
        h = dt / n
        for _ in range(n):
            self.x = rk4_step(self._f, self.x, self._u, h, t=self.t)
            self.t += h
        return self.truth()

    def truth(self) -> FwTruth:
        x, y, h, v, a, gam, chi, _ = self.x
        chi_dot = self._f(self.x, self._u, self.t)[6]
        vel = v * np.array([math.cos(gam) * math.cos(chi), math.cos(gam) * math.sin(chi), math.sin(gam)]) + self.wind
        vg = float(np.linalg.norm(vel))
        # coordinated turn: the bank that gives this course rate (right wing down +, as jsbsim_plant)
        roll = -math.atan(v * chi_dot / G)
        return FwTruth(self.t, float(x), float(y), float(h), vg, float(a), math.asin(vel[2] / vg),
                       math.atan2(vel[1], vel[0]), roll, -float(gam), float(chi), float(v), chi_dot=float(chi_dot),
                       vx=float(vel[0]), vy=float(vel[1]), vh=float(vel[2]))


def make_plant(choice: str, wind_enu=(0.0, 0.0, 0.0)) -> tuple[FwPlant, str]:
    """(plant, name) for 'model', 'jsbsim' or 'auto' (JSBSim when available, else the model)."""
    if choice == "model":
        return ModelPlant(wind_enu=wind_enu), "model"
    if choice not in ("jsbsim", "auto"):
        raise ValueError(f"plant must be 'auto', 'model' or 'jsbsim', got {choice!r}")
    try:
        from tools.sim.fixedwing.jsbsim_plant import RascalPlant
        return RascalPlant(wind_enu=wind_enu), "jsbsim"
    except (ImportError, OSError, RuntimeError) as e:
        if choice == "auto":
            return ModelPlant(wind_enu=wind_enu), "model"
        raise type(e)(f"{JSBSIM_HELP} ({e})") from e
