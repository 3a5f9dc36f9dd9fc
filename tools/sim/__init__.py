"""Headless, deterministic closed-loop simulator of the quadcopter-on-boat landing
(thesis 4.5, 6.2-6.5): nonlinear plant, IMUs, GNSS (error model or raw
observations through the RTK pipeline), Wi-Fi link, cooperative EKF, heave
estimator, and the supervisor + landing MPC; Monte Carlo runner and report.

    from tools.sim import get_scenario, run_landing
    r = run_landing(get_scenario("quad-boat"), "mpc", seed=1)
    r.landed, r.touchdown_vz, r.touchdown_err

The names below are loaded on first use: importing a light submodule (``tools.sim.names``, for
``coopland sim --help``) must not import the engine, numba and the controllers.
"""
import importlib

_LAZY = {"RunResult": "engine", "Start": "engine", "draw_start": "engine", "run_landing": "engine",
         "SCENARIOS": "scenarios", "GnssErrorModel": "scenarios", "Gust": "scenarios", "Scenario": "scenarios",
         "WaveComponent": "scenarios", "get_scenario": "scenarios"}

__all__ = list(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(f"tools.sim.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'tools.sim' has no attribute {name!r}")
