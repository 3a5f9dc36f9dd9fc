"""Variable-horizon MPC (thesis chapter 5): OSQP's ADMM on a stage-wise KKT
factorization that extends and truncates with the horizon, and the outer
horizon search."""
from .admm import ADMMSettings, StageOSQP, StageSolution
from .stage import FlatMaps, StageData, flat_maps, from_qpdata, from_sparse, qpdata_maps, to_sparse

__all__ = [n for n in dir() if not n.startswith("_")]
