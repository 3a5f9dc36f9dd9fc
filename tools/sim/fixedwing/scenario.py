"""The `fixedwing-car` scenario (thesis 7.5, Fig 7.11): the Rascal 110 at 25 m/s and 20 m
above the car roof, the car at 10 m/s, random initial relative positions.

Frame: runway-aligned local ENU (x along the runway = east, y left = north, z up), m, s,
rad. dx, dy are UAV minus car; heights are above the car roof unless named otherwise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from control.fixedwing.controller import FixedWingSetup

from tools.sim.names import PLANTS
from tools.sim.scenarios import GnssErrorModel


@dataclass(frozen=True)
class NavNoise:
    """1-sigma errors of each vehicle's own navigation solution (INS/GNSS) as the controller
    sees it: speed (m/s), acceleration (m/s^2), flight-path and course angle (rad), roll (rad,
    used for the course-rate state). An INS/GNSS solution is filtered, so its errors are
    correlated in time: first-order Gauss-Markov processes with time constant tau_s (s)."""

    v: float = 0.05
    a: float = 0.05
    gamma: float = math.radians(0.2)
    chi: float = math.radians(0.3)
    roll: float = math.radians(0.3)
    tau_s: float = 2.0


@dataclass(frozen=True)
class FixedWingScenario:
    """start_dx, start_dy: ranges (lo, hi) of the initial UAV - car offset (m, drawn uniformly);
    roof_height_m: landing platform above the ground (the UAV's height h is above the ground
    in the plant, above the roof in the controller); runway_*: the car must stop before the
    runway end and stay within the half-width of the centre line; stop_margin_m: the landing is
    given up when the car is this close to the runway end; wind_enu: steady wind (m/s);
    accel_limit: acceleration command limit of both vehicles (m/s^2, FixedWingSetup's)."""

    name: str
    description: str
    uav_speed: float = 25.0
    uav_height: float = 20.0
    ugv_speed: float = 10.0
    start_dx: tuple = (-80.0, 10.0)
    start_dy: tuple = (-15.0, 15.0)
    roof_height_m: float = 1.5
    runway_length_m: float = 2500.0
    runway_half_width_m: float = 20.0
    stop_margin_m: float = 300.0
    wind_enu: tuple = (0.0, 0.0, 0.0)
    comm_delay_s: float = 0.075
    comm_loss: float = 0.02
    gnss: GnssErrorModel = field(default_factory=GnssErrorModel)
    nav: NavNoise = field(default_factory=NavNoise)
    t_max: float = 120.0
    phys_dt: float = 0.025  # 3 JSBSim steps at 120 Hz (RascalPlant rounds dt to whole FDM steps)
    ctrl_dt: float = FixedWingSetup().dt
    plant: str = "auto"
    accel_limit: float = FixedWingSetup.accel_limit

    def __post_init__(self):
        if self.plant not in PLANTS:
            raise ValueError(f"FixedWingScenario.plant must be one of {PLANTS}, got {self.plant!r}")
        n = self.ctrl_dt / self.phys_dt
        if not (self.phys_dt > 0 and abs(n - round(n)) < 1e-9):
            raise ValueError(f"ctrl_dt {self.ctrl_dt} must be a multiple of phys_dt {self.phys_dt}")

    def with_(self, **kw) -> "FixedWingScenario":
        return replace(self, **kw)


FIXEDWING_SCENARIOS = {
    "fixedwing-car": FixedWingScenario(
        "fixedwing-car", "Rascal 110 at 25 m/s, 20 m above the roof of a car at 10 m/s (thesis Fig 7.11), "
        "random start dx in [-80, 10] m, dy in [-15, 15] m; Wi-Fi 75 ms with 2 % loss, RTK fix with rare "
        "float periods; 2.5 km runway. Plant: JSBSim Rascal 110 with TECS/lateral autopilots when jsbsim "
        "is installed, else the identified closed-loop model of appendix C.1."),
}
