"""Landing MPC for cooperative drone landing on moving platforms (thesis ch. 3-4).

Plain numpy arrays and dataclasses in and out; never imports gnss/ or tools/.

    from control import QuadBoatLandingController, QuadBoatSetup, QuadBoatState
    ctrl = QuadBoatLandingController(QuadBoatSetup(N=50, v_ref=2.0))
    step = ctrl.step(QuadBoatState(x_h, h, vz, psi), heave, heave_rate)
    if step.ok: send(step.command)   # else replay the last plan / abort
"""
from control.fixedwing.controller import (FixedWingLandingController, FixedWingSetup, FixedWingStep,
                                          fw_horizontal_config, simulate_fixedwing_landing)
from control.mpc.horizontal import HorizontalConfig, HorizontalMPC
from control.mpc.linear_mpc import LinearMPC
from control.mpc.observer import DisturbanceObserver, disturbance_model
from control.mpc.safety import SafetyZone
from control.mpc.target import steady_state_target
from control.mpc.terminal import LQR, dlqr, terminal_level
from control.mpc.tightening import tightening_margins
from control.mpc.vertical import VerticalConfig, VerticalMPC, fixedwing_vertical_config
from control.qp.osqp_solver import OSQPSolver, QPSolution, SolverSettings
from control.qp.problem import QPData, StageLayout, StageQP, build_qp, stage_scales
from control.quadboat.attitude import correct_attitude
from control.quadboat.controller import (LandingCommand, LandingStep, QuadBoatLandingController,
                                         QuadBoatSetup, QuadBoatState, quadboat_horizontal_config)
from control.results import MPCResult, Status

__all__ = [n for n in dir() if not n.startswith("_")]
