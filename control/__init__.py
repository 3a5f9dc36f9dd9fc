"""Landing MPC for cooperative drone landing on moving platforms (thesis ch. 3-4).

Plain numpy arrays and dataclasses in and out; never imports gnss/ or tools/.

    from control import QuadBoatLandingController, QuadBoatSetup, QuadBoatState
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=50, v_ref=2.0))
    step = ctrl.step(QuadBoatState(x_h, h, vz, psi), heave, heave_rate)
    if step.ok: send(step.command)   # else replay the last plan / abort
"""
from .attitude import correct_attitude
from .horizontal import HorizontalConfig, HorizontalMPC
from .landing import (LandingCommand, LandingStep, QuadBoatLandingController, QuadBoatSetup, QuadBoatState,
                      quadboat_horizontal_config)
from .landing_fw import (FixedWingLandingController, FixedWingSetup, FixedWingStep, fw_horizontal_config,
                         simulate_fixedwing_landing)
from .linear_mpc import LinearMPC
from .observer import DisturbanceObserver, disturbance_model
from .qp import QPData, StageLayout, StageQP, build_qp, stage_scales
from .results import MPCResult, Status
from .safety import SafetyZone
from .solver import OSQPSolver, QPSolution, SolverSettings
from .target import steady_state_target
from .terminal import LQR, dlqr, terminal_level
from .tightening import tightening_margins
from .vertical import VerticalConfig, VerticalMPC, fixedwing_vertical_config

__all__ = [n for n in dir() if not n.startswith("_")]
