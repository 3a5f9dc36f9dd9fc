"""Loss-of-lock detection from receiver lock-time indicators, shared by the RTCM and UBX decoders.

A lock-time indicator is a lower bound L of the continuous tracking time T; the message format
also bounds T from above (T < L_hi, the next quantisation level). Tracking was certainly
interrupted since the previous observation of the same signal when the indicator went down
(L < L_prev) or when even the upper bound is shorter than the gap (L_hi <= dt).
"""

from __future__ import annotations

import math


class LockTracker:
    """Per-signal memory of the last observation time [s] and lock-time lower bound [s]."""

    def __init__(self) -> None:
        self._last: dict[tuple, tuple[float, float]] = {}

    def slipped(self, key: tuple, t_s: float, lock_s: float, lock_hi_s: float = math.inf) -> bool:
        prev = self._last.get(key)
        if lock_s != lock_s:  # NaN: receiver gives no lock time, nothing to judge
            self._last[key] = (t_s, lock_s)
            return False
        self._last[key] = (t_s, lock_s)
        if prev is None:
            return False
        dt = t_s - prev[0]
        if dt <= 0:
            return False
        return lock_s < prev[1] or lock_hi_s <= dt - 1e-3
