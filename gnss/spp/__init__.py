"""Single point positioning (thesis Algorithm 9): the code measurement per satellite,
carrier smoothing, the weighted least-squares solver with RAIM, Doppler velocity, and the
two-receiver SPP baseline test (8.1.1)."""

from gnss.spp.baseline import BaselineResult, spp_baseline
from gnss.spp.solver import SppOptions, SppSolver

__all__ = ["BaselineResult", "SppOptions", "SppSolver", "spp_baseline"]
