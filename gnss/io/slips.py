"""Loss-of-lock detection from receiver lock-time indicators, shared by the RTCM and UBX decoders.

A lock-time indicator is a lower bound L of the continuous tracking time T; the message format
also bounds T from above (T < L_hi, the next quantisation level). Tracking was certainly
interrupted since the previous observation of the same signal when the indicator went down
(L < L_prev) or when even the upper bound is shorter than the gap (L_hi <= dt).
"""

from __future__ import annotations

import math


def slipped_in(signals: dict[str, list[float]], code: str, t_s: float, lock_s: float,
               lock_hi_s: float = math.inf) -> bool:
    """The test for signal ``code`` of one satellite whose state ``signals`` (from
    :meth:`LockTracker.signals`) it updates. The decoders' per-signal loops call this, with
    the satellite's state fetched once per satellite: one string-keyed lookup per signal."""
    prev = signals.get(code)
    if prev is None:
        signals[code] = [t_s, lock_s]
        return False
    prev_t, prev_lock = prev
    prev[0], prev[1] = t_s, lock_s
    if lock_s != lock_s:  # NaN: receiver gives no lock time, nothing to judge
        return False
    dt = t_s - prev_t
    if dt <= 0:
        return False
    return lock_s < prev_lock or lock_hi_s <= dt - 1e-3


class LockTracker:
    """Per-signal memory of the last observation time [s] and lock-time lower bound [s], by
    satellite (``owner``, e.g. (station, satellite)) and signal code."""

    def __init__(self) -> None:
        self._owners: dict[tuple, dict[str, list[float]]] = {}

    def signals(self, owner: tuple) -> dict[str, list[float]]:
        """The state of every signal of ``owner``, for :func:`slipped_in`."""
        s = self._owners.get(owner)
        if s is None:
            s = self._owners[owner] = {}
        return s

    def slipped(self, key: tuple, t_s: float, lock_s: float, lock_hi_s: float = math.inf) -> bool:
        """``key`` = owner + (signal code,)."""
        return slipped_in(self.signals(key[:-1]), key[-1], t_s, lock_s, lock_hi_s)
