"""The options and the outcome of one `coopland fly` landing (tools.fly.runtime), the clock by
name, and the controller's vertical limits made the autopilot's."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from control.quadboat.model import QuadParams
from control.quadboat.supervisor import SupervisorConfig
from tools.fly.clock import AutopilotClock, WallClock
from tools.fly.estimator import EstimatorConfig


@dataclass
class FlyOptions:
    """controller: mpc | vhmpc | pd; ctrl_hz / est_hz: controller and estimator rates (runtime
    Hz); max_time_s: longest landing (runtime s) before control is handed back;
    vehicle_stale_s: vehicle telemetry age (s) that aborts; guid_timeout_s: the autopilot's own
    setpoint timeout set for the flight (ArduCopter GUID_TIMEOUT, s); touchdown_timeout_s: wait
    for the land detector after the motor cut-off; budget_fraction: solver wall-clock budget as
    a fraction of the controller period; cut_height_m: height above the deck (m) of the
    supervisor's motor cut-off, from where the autopilot lands under power at the touchdown
    rate (the vertical MPC's plan approaches a flat deck asymptotically: from the thesis' 5 cm
    its last half metre took 7 s on SITL, from 0.2 m it is about a second); model: the
    vehicle's closed-loop model the controller plans with (tools.fly.models; default the
    M100's); drag: overrides its linear horizontal drag k_d (1/s) (with the M100's 0.1 the MPC
    trailed ArduCopter SITL's 3 m/s ship by 0.25 m; its own is 0.31); psi0: the controller's reference course (rad ENU;
    None = the platform's course, or its heading when it is slower than 0.5 m/s)."""

    controller: str = "mpc"
    ctrl_hz: float = 10.0
    est_hz: float = 50.0
    max_time_s: float = 300.0
    vehicle_stale_s: float = 0.5
    guid_timeout_s: float = 0.5
    touchdown_timeout_s: float = 5.0
    budget_fraction: float = 0.5
    cut_height_m: float = 0.2
    model: QuadParams = field(default_factory=QuadParams)
    drag: float | None = None
    psi0: float | None = None
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    supervisor: SupervisorConfig | None = None

    def __post_init__(self):
        if self.controller not in ("mpc", "vhmpc", "pd"):
            raise ValueError(f"--controller must be mpc, vhmpc or pd, got {self.controller!r}")
        if self.drag is not None and not (math.isfinite(self.drag) and 0.0 <= self.drag <= 5.0):
            raise ValueError(f"drag {self.drag!r} 1/s outside [0, 5]")
        if not 0.02 <= self.cut_height_m <= 1.0:
            raise ValueError(f"cut height {self.cut_height_m} m outside [0.02, 1] m")
        for n in ("ctrl_hz", "est_hz", "max_time_s", "vehicle_stale_s", "touchdown_timeout_s"):
            v = getattr(self, n)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{n} must be finite and > 0, got {v!r}")
        if not 0.1 <= self.guid_timeout_s <= 5.0:
            raise ValueError(f"GUID_TIMEOUT {self.guid_timeout_s} s outside ArduCopter's range 0.1-5 s")
        ratio = self.est_hz / self.ctrl_hz
        if abs(ratio - round(ratio)) > 1e-9 or ratio < 1:
            raise ValueError(f"est_hz ({self.est_hz}) must be a whole multiple of ctrl_hz ({self.ctrl_hz})")


@dataclass
class FlyOutcome:
    """result: landed | handed_back | failed | timeout | interrupted; reason: one line."""

    result: str
    reason: str
    steps: int = 0
    overruns: int = 0
    missed_ticks: int = 0
    step_ms: list = field(default_factory=list)
    attempts: int = 1
    aborts: int = 0
    abort_reasons: list = field(default_factory=list)
    t_engaged: float = math.nan
    t_touchdown: float | None = None
    counts: dict = field(default_factory=dict)

    @property
    def landed(self) -> bool:
        return self.result == "landed"

    def summary(self) -> dict:
        ms = np.asarray(self.step_ms, float)
        return {"result": self.result, "reason": self.reason, "landed": self.landed, "steps": self.steps,
                "overruns": self.overruns, "missed_ticks": self.missed_ticks, "attempts": self.attempts,
                "aborts": self.aborts, "abort_reasons": self.abort_reasons,
                "time_to_land_s": None if self.t_touchdown is None else self.t_touchdown - self.t_engaged,
                "step_ms_p50": float(np.percentile(ms, 50)) if ms.size else None,
                "step_ms_p99": float(np.percentile(ms, 99)) if ms.size else None,
                "step_ms_max": float(ms.max()) if ms.size else None, "counts": self.counts}


def apply_vertical_limits(ctrl, vz_min: float, vz_max: float) -> None:
    """Make the controller's vertical speed limits the autopilot's (m/s)."""
    cfg = ctrl.vertical.cfg
    cfg.u_min, cfg.u_max = max(cfg.u_min, vz_min), min(cfg.u_max, vz_max)
    if hasattr(cfg, "rate_min"):
        cfg.rate_min, cfg.rate_max = max(cfg.rate_min, vz_min), min(cfg.rate_max, vz_max)


def make_clock(name: str):
    if name == "wall":
        return WallClock()
    if name == "autopilot":
        return AutopilotClock()
    raise ValueError(f"--clock must be wall or autopilot, got {name!r}")


