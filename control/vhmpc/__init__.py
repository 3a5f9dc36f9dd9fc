"""Variable-horizon MPC (thesis chapter 5): OSQP's ADMM on a stage-wise KKT
factorization that extends and truncates with the horizon (StageOSQP), the
landing-MPC QP in stage form for all horizons at once (MPCStages), and the
outer horizon search of Fig 5.4 (VHMPC). The vehicles' VH-MPC problems live
with their vehicles: control.quadboat.vhmpc, control.fixedwing.vhmpc.

    from control.vhmpc import VHConfig
    from control.quadboat.vhmpc import quadboat_vh, quadboat_initial_horizon
    prob = quadboat_vh(cfg=VHConfig(c=200.0, t_max=0.05))
    res = prob.mpc.step(x, N_guess=quadboat_initial_horizon(prob, x))
    if res.ok: send(res.u0)          # else replay the last plan
"""
from control.vhmpc.admm import ADMMSettings, StageOSQP, StageSolution
from control.vhmpc.mpc import MPCStages
from control.vhmpc.outer import Trial, VHConfig, VHMPC, VHResult, initial_horizon
from control.vhmpc.stage import FlatMaps, StageData, flat_maps, from_qpdata, from_sparse, qpdata_maps, to_sparse

import types as _types

__all__ = [n for n, v in globals().items() if not n.startswith("_") and not isinstance(v, _types.ModuleType)]
