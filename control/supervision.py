"""What both landing supervisors (control.quadboat.supervisor, control.fixedwing.supervisor)
share: the modes of the Fig 3.2 state machine, logged events, and the controller reset
before a retry."""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class Mode(str, Enum):
    ALIGN = "align"
    DESCEND = "descend"
    TOUCHDOWN = "touchdown"
    ABORT = "abort"
    HOLD = "hold"
    FAILED = "failed"
    PAUSE = "pause"


@dataclass(frozen=True)
class Event:
    t: float
    kind: str      # "mode" (a transition), "replay" or "climb" (infeasible vertical QP bridged),
                   # "wait" (the first attempt not started: inputs not yet healthy)
    mode: str
    reason: str


def reset_controller(ctrl) -> None:
    """Forget controller memory before a retry (its own reset() if it has one, else restart
    the disturbance observer, whose estimate is stale after an abort)."""
    if hasattr(ctrl, "reset"):
        ctrl.reset()
    elif hasattr(ctrl, "_observer_started"):
        ctrl._observer_started = False
