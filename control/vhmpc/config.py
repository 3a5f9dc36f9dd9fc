"""The variable-horizon MPC's configuration, its trial and result records and their statuses
(the data at the seam of :class:`control.vhmpc.outer.VHMPC`, which re-exports them)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from control.vhmpc.admm import SOLVED, ADMMSettings
from control.vhmpc.ipm_inner import HARD_L1

INNER = ("ipm", "admm")
# status of a sample whose budget ran out while the horizon was still growing towards feasibility
SEARCH_UNFINISHED = "horizon search unfinished"
# The vehicles' closed-loop budget (deterministic, in place of the thesis' t_max): two candidate
# horizons per sample, a search cut short going on at the next sample where it was improving
# (Fig 7.14: the horizon settles within a few samples whatever the first guess), and a first
# candidate within half a sample's horizon cost of the value the last plan predicted accepted
# alone (measured on 3 quad-boat landings: 81 % of the samples, of which 5 % had a better
# neighbour, by one sample). Step CPU p99 fell from 11 ms (4 candidates, no shortcut) to 6.6 ms.
REALTIME_TRIALS = 2
ON_PLAN_TOL = 0.5

INVALID_INPUT = "invalid input"  # VHResult.status of a refused x0 (the search state is untouched)
SOLVER_ERROR = "solver error"    # VHResult.status of a "solved" plan with a non-finite entry


@dataclass
class Trial:
    N: int
    status: str
    value: float  # J_N + c N (inf if not solved)
    iterations: int
    seconds: float


@dataclass
class VHResult:
    """status 'solved' when a feasible horizon was found; X (N+1, nx), U (N, nu) its plan. A
    SEARCH_UNFINISHED result may carry a plan too (u0 not None): the longest horizon tried,
    short of the terminal set but within every other constraint. message: why an input was
    refused (status INVALID_INPUT) or a plan dropped (SOLVER_ERROR)."""

    status: str
    N: int
    u0: np.ndarray | None
    X: np.ndarray | None
    U: np.ndarray | None
    value: float
    trials: list[Trial] = field(default_factory=list)
    seconds: float = 0.0
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status == SOLVED


@dataclass
class VHConfig:
    """c: horizon weight of (5.3) (cost units per sample); t_max: time budget of one
    search (s; thesis 0.05 horizontal, 0.02 vertical); t_first: budget of a search
    without a previous optimum (the cold start before the manoeuvre is engaged)."""

    N_max: int = 200
    N_min: int = 2
    c: float = 5.0
    t_max: float = 0.05
    t_first: float = 2.0
    max_trials: int = 50
    max_trials_first: int | None = None  # trial cap of a search without a previous optimum (None: max_trials)
    # Near the feasibility boundary ADMM converges slowly; an unconverged trial
    # counts as infeasible, so a trial is capped well below OSQP's 4000. Checks are
    # cheap in the compiled loop (~20 us at N = 100, under one iteration: every 5
    # iterations instead of OSQP's 25) and a refactor costs ~0.1 ms, so rho adapts at
    # a tighter tolerance than OSQP's 5 (benchmarks/vhmpc.py, 3-horizon steps:
    # 62 / 67 iterations at N ~ 100 / 200, at most 75, instead of 150 / 75).
    settings: ADMMSettings = field(default_factory=lambda: ADMMSettings(
        eps_abs=1e-4, eps_rel=1e-4, max_iter=500, check_termination=5, adaptive_rho_tolerance=2.0))
    # candidate solver: "ipm" (ipm_inner.HorizonIPM) or "admm" (StageOSQP with ``settings``)
    inner: str = "ipm"
    # a first candidate within on_plan_tol * c of the value the last plan predicted is accepted
    # alone (module doc); 0 always tests the neighbours
    on_plan_tol: float = 0.0
    # horizon growth when the first candidate is infeasible: 0, N + max(2, N // 4) per candidate;
    # k > 0, strides k, 2k, 4k ... (doubling over the growth's candidates)
    grow_step: int = 0
    ipm_eps: float = 1e-6      # interior-point tolerance (scaled units, as control.qp.ipm)
    ipm_max_iter: int = 40
    hard_l1: float = HARD_L1   # exact-penalty weight of the terminal set (and hard rows) on the IPM

    def __post_init__(self):
        if self.inner not in INNER:
            raise ValueError(f"VHConfig.inner must be one of {INNER}, got {self.inner!r}")
        if not (self.c >= 0 and self.on_plan_tol >= 0 and 1 <= self.N_min <= self.N_max and self.grow_step >= 0):
            raise ValueError(f"VHConfig: need c >= 0, on_plan_tol >= 0, 1 <= N_min <= N_max, grow_step >= 0; "
                             f"got c={self.c}, on_plan_tol={self.on_plan_tol}, N_min={self.N_min}, "
                             f"N_max={self.N_max}, grow_step={self.grow_step}")
