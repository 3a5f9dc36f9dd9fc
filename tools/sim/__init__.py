"""Headless, deterministic closed-loop simulator of the quadcopter-on-boat landing
(thesis 4.5, 6.2-6.5): nonlinear plant, IMUs, GNSS (error model or raw
observations through the RTK pipeline), Wi-Fi link, cooperative EKF, heave
estimator, and the supervisor + landing MPC; Monte Carlo runner and report.

    from tools.sim import get_scenario, run_landing
    r = run_landing(get_scenario("quad-boat"), "mpc", seed=1)
    r.landed, r.touchdown_vz, r.touchdown_err
"""
from tools.sim.engine import RunResult, Start, draw_start, run_landing
from tools.sim.scenarios import SCENARIOS, GnssErrorModel, Gust, Scenario, WaveComponent, get_scenario

__all__ = ["RunResult", "Start", "draw_start", "run_landing", "SCENARIOS", "GnssErrorModel", "Gust", "Scenario",
           "WaveComponent", "get_scenario"]
