"""Result types shared by the MPC controllers."""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np


class Status(str, Enum):
    SOLVED = "solved"                  # QP solved, command verified within bounds
    LQR = "lqr"                        # inside the terminal set: LQR hand-over (Algorithm 2)
    MOTOR_CUTOFF = "motor_cutoff"      # h <= h_cut: cut the motors (Algorithm 2)
    INFEASIBLE = "infeasible"          # solver proved (primal/dual) infeasibility
    TIME_LIMIT = "time_limit"          # per-solve time limit reached
    MAX_ITER = "max_iter"              # iteration limit reached
    INACCURATE = "inaccurate"          # solved only to reduced accuracy
    BOUND_VIOLATION = "bound_violation"  # returned plan violates its own hard limits
    SOLVER_ERROR = "solver_error"      # the solver failed, or its command had a non-finite field
    INVALID_INPUT = "invalid_input"    # input refused before anything else (control.inputs); no state changed

    @property
    def ok(self) -> bool:
        return self in (Status.SOLVED, Status.LQR, Status.MOTOR_CUTOFF)


@dataclass
class MPCResult:
    """Outcome of one controller call.

    ``command`` is None unless ``status.ok``: a failed solve is never a command
    (the supervisor replays the last plan or aborts). ``x_pred`` (N+1, nx) and
    ``u_pred`` (N, nu) are the plan rolled out through the model from x0 with
    the verified inputs. ``solve_time`` is wall-clock seconds of the solver call.
    """

    status: Status
    command: np.ndarray | None
    x_pred: np.ndarray | None
    u_pred: np.ndarray | None
    solve_time: float
    iterations: int = 0
    solver_status: str = ""
    max_slack: float = 0.0
    bound_violation: float = 0.0
    message: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status.ok
