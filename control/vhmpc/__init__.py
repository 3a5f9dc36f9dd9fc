"""Variable-horizon MPC (thesis chapter 5): OSQP's ADMM on a stage-wise KKT
factorization that extends and truncates with the horizon (StageOSQP), the
interior-point candidate solver for any horizon on one N_max-stage layout
(HorizonIPM, the default), the landing-MPC QP in stage form for all horizons at
once (MPCStages), and the outer horizon search of Fig 5.4 (VHMPC). The vehicles'
VH-MPC problems live with their vehicles: control.quadboat.vhmpc, control.fixedwing.vhmpc.

    from control.quadboat.vhmpc import quadboat_vh, quadboat_vh_config, quadboat_initial_horizon
    prob = quadboat_vh(cfg=quadboat_vh_config())      # c from a 6 m/s approach, 2 candidates per sample
    res = prob.mpc.step(x, N_guess=quadboat_initial_horizon(prob, x))
    if res.ok: send(res.u0)          # else replay the last plan
"""
from control.vhmpc.admm import ADMMSettings, StageOSQP, StageSolution
from control.vhmpc.mpc import MPCStages
from control.vhmpc.ipm_inner import HorizonIPM, IPMCandidate
from control.vhmpc.outer import SEARCH_UNFINISHED, Trial, VHConfig, VHMPC, VHResult
from control.vhmpc.plans import initial_horizon, lqr_extend, rendezvous_time
from control.vhmpc.stage import FlatMaps, StageData, flat_maps, from_qpdata, from_sparse, qpdata_maps, to_sparse

import types as _types

__all__ = [n for n, v in globals().items() if not n.startswith("_") and not isinstance(v, _types.ModuleType)]
