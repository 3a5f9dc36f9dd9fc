"""Variable-horizon MPC (thesis chapter 5): OSQP's ADMM on a stage-wise KKT
factorization that extends and truncates with the horizon (StageOSQP), the
landing-MPC QP in stage form for all horizons at once (MPCStages), and the
outer horizon search of Fig 5.4 (VHMPC).

    from control.vhmpc import VHConfig, quadboat_vh, quadboat_initial_horizon
    prob = quadboat_vh(cfg=VHConfig(c=200.0, t_max=0.05))
    res = prob.mpc.step(x, N_guess=quadboat_initial_horizon(prob, x))
    if res.ok: send(res.u0)          # else replay the last plan
"""
from .admm import ADMMSettings, StageOSQP, StageSolution
from .mpc import MPCStages
from .outer import Trial, VHConfig, VHMPC, VHResult, initial_horizon
from .scenarios import QuadBoatVH, ltv_quadboat_models, quadboat_initial_horizon, quadboat_vh
from .stage import FlatMaps, StageData, flat_maps, from_qpdata, from_sparse, qpdata_maps, to_sparse

import types as _types

__all__ = [n for n, v in globals().items() if not n.startswith("_") and not isinstance(v, _types.ModuleType)]
