"""Fixed-wing (Rascal 110 in JSBSim) + ground vehicle truth plants for the
fixed-wing-on-car landing (thesis 3.4, 3.8, chapter 7, appendices A and C.1).

JSBSim is optional: importing this package does not import it; constructing a
:class:`RascalPlant` does, with an install hint when it is missing.
"""
from tools.sim.fixedwing.autopilot import AirframeState, AutopilotGains, FwAutopilot, Surfaces
from tools.sim.fixedwing.jsbsim_plant import FwTruth, RascalPlant, resolve_root
from tools.sim.fixedwing.ugv import UgvPlant, UgvTruth

__all__ = ["AirframeState", "AutopilotGains", "FwAutopilot", "Surfaces", "FwTruth", "RascalPlant", "resolve_root",
           "UgvPlant", "UgvTruth"]
