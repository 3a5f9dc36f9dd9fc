"""Landing controllers by name for the simulator: 'mpc' (control.quadboat.controller, fixed
horizon), 'vhmpc' (variable horizon, see tools.sim.vh_controller) and 'pd' (the
hybrid PD baseline of thesis 3.1, control.quadboat.pd)."""
from __future__ import annotations

from control.mpc.safety import SafetyZone
from control.qp.osqp_solver import SolverSettings
from control.quadboat.controller import QuadBoatLandingController, QuadBoatSetup

from tools.sim.names import CONTROLLERS
from tools.sim.scenarios import Scenario

MPC_HORIZON = 50  # samples (5 s at 10 Hz; thesis B.2)
# The vertical MPC plans the touchdown at -0.5 m/s relative; the velocity loop lag
# (tau_w = 0.4 s at 10 Hz commands) and the heave-prediction error add up to ~0.15 m/s
# in the closed loop, so the plan aims at -0.3 m/s to meet the -0.5 m/s requirement.
TOUCHDOWN_RATE_PLAN = -0.3
# Safety is judged on the thesis zone (ds 2.0, hs 4.0, dl 0.5); the controller plans on one
# shifted 0.1 m outwards (0.27 m higher on the slope) so that estimation error (RTK fix
# ~2 cm, heave prediction a few cm) and the linear-vs-nonlinear model gap stay outside it;
# its plateau is 0.1 m higher because the drone rides it with a few cm of tracking error.
EVAL_ZONE = SafetyZone()
PLAN_ZONE = SafetyZone(ds=1.9, hs=4.1, dl=0.4)
# The offset-free disturbance observer (control.mpc.observer) turns the estimation noise of
# the attitude and rate states into boat speed/course commands jumping between their
# limits from one sample to the next (measured: 0 <-> 2.9 m/s, +-1.5 rad). With the
# link down the boat then holds a wild last command. Plain MPC on the EKF state is used.
# Re-measured on quad-boat-waves-gust (issue 9, seeds 0-4 and the gust-abort seeds 140, 210,
# 243, 271, 275): with the observer 4 of 10 aborted (2 of the 4 old gust aborts fixed, 2 seeds that
# landed first time now aborting). The boat commands still jump 0 <-> 5 m/s and +-1.57 rad before
# the gust; in it the estimate (|d| 0.3 -> 1.6) is held constant over the 5 s horizon, the planned
# relative position runs 20-77 m out, the altitude bound derived from it is the zone's plateau at
# every stage and the vertical QP stays infeasible until the abort (seed 1). Gusts are handled by
# the supervisor's pause on the plan's one-step prediction error (control.quadboat.supervisor) instead.
OFFSET_FREE = False
# No wall-clock limits inside the simulator: a time budget makes the outcome depend on the
# machine's load, and a seed must reproduce a run. Iteration caps stay; the step times are
# measured and reported (solver_ms_p50/p99) to judge real-time fitness instead.
SETTINGS = SolverSettings(time_limit=0.0, first_time_limit=0.0)
VH_T_MAX = 1e9  # s: the VH horizon search is bounded by VHConfig.max_trials only


def make_controller(name: str, sc: Scenario):
    """(controller, horizon_of(step) -> samples) for a controller name."""
    setup = QuadBoatSetup(N=MPC_HORIZON, dt=sc.ctrl_dt, v_ref=sc.v_ref, zone=PLAN_ZONE,
                          offset_free=OFFSET_FREE, settings=SETTINGS)
    return landing_controller(name, setup)


def landing_controller(name: str, setup: QuadBoatSetup):
    """(controller, horizon_of(step) -> samples) for a controller name on a given setup (the
    simulator's: make_controller; the flight runtime's: tools.fly), with the planned touchdown rate."""
    if name == "mpc":
        c = QuadBoatLandingController(setup)
        c.vertical.cfg.td_rate = TOUCHDOWN_RATE_PLAN
        return c, lambda step: float(setup.N)
    if name == "vhmpc":
        from tools.sim.vh_controller import VHLandingController
        c = VHLandingController(setup)
        c.vertical.cfg.td_rate = TOUCHDOWN_RATE_PLAN
        return c, c.horizon_of
    if name == "dmpc":
        from tools.sim.dmpc_controller import DistributedLandingController
        c = DistributedLandingController(setup)
        c.vertical.cfg.td_rate = TOUCHDOWN_RATE_PLAN
        return c, c.horizon_of
    if name == "pd":
        from control.quadboat.pd import QuadBoatPDController, quad_pd_gains
        # same setup (limits, zone) as the MPC and the same planned touchdown rate
        c = QuadBoatPDController(setup, quad_pd_gains(setup.quad, setup.boat, td_rate=TOUCHDOWN_RATE_PLAN))
        return c, c.horizon_of
    if name == "mpc-hold":
        from tools.sim.central_hold import CentralHoldController
        c = CentralHoldController(setup)
        c.vertical.cfg.td_rate = TOUCHDOWN_RATE_PLAN
        return c, lambda step: float(setup.N)
    raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}")


def vhmpc_available() -> bool:
    try:
        from tools.sim.vh_controller import VHLandingController  # noqa: F401
    except ImportError:
        return False
    return True


def preferred_controller() -> str:
    """VH-MPC when it is available, else the fixed-horizon MPC."""
    return "vhmpc" if vhmpc_available() else "mpc"


def controller_note(name: str) -> str:
    """What the controller name stands for in this simulator (printed with results)."""
    if name == "vhmpc":
        return ("vhmpc: variable-horizon horizontal MPC (control.vhmpc, rendezvous terminal set, horizon "
                f"search) with the fixed-horizon vertical MPC (N = {MPC_HORIZON}) and LQR hand-over")
    if name == "dmpc":
        return ("dmpc: distributed horizontal MPC of thesis 6.6 (tools.sim.dmpc_controller: drone and boat each "
                f"solve their own problem against the other's last plan sent over the link, N = {MPC_HORIZON}) "
                "with the vertical MPC on the drone")
    if name == "pd":
        return ("pd: hybrid PD baseline of thesis 3.1 (control.quadboat.pd: PD on relative position/velocity, flare law 3.2, "
                "gains by pole placement on Table C.1), same limits and supervisor as the MPC")
    if name == "mpc-hold":
        return ("mpc-hold: the centralized MPC (Algorithm 5) flown through a link break on its own prediction of "
                "the boat, as in the thesis experiment of Fig 6.13 (tools.sim.central_hold; comparison only)")
    return f"mpc: fixed-horizon decoupled MPC of Algorithm 2 (control.quadboat.controller, N = {MPC_HORIZON})"
