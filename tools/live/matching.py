"""Which base epoch a rover epoch is solved with, in arrival order — post-processing's rule.

``coopland post`` (:func:`gnss.rtk.post.match_base`) gives each rover epoch at ``t`` the
latest base epoch at or before ``t + SYNC_TOL_S``, and hands the solver a base epoch only
when it is a new one (the solver reuses the last one while its age is within max-age). Live,
the same choice can be made as soon as it is *final*: once a base epoch at or after
``t - SYNC_TOL_S`` has arrived, or when the next base epoch (last + the base's interval) is
due after ``t + SYNC_TOL_S``. Until then the session holds the rover epoch — for at most
``base_wait_s`` of wall time on a live base; a file replayed at ``speed=max`` is never late,
only ended. A rover epoch solved before its base epoch arrived is flagged ``base_late``.
"""

from __future__ import annotations

import bisect

from gnss.obs import Epoch
from gnss.rtk.post import SYNC_TOL_S

KEEP_S = 120.0     # base epochs older than this before the newest rover epoch are dropped
INTERVAL_N = 10    # base intervals looked at for the base's epoch interval


class BaseMatcher:
    """The base epochs received so far and the post-processing match of a rover time [s]."""

    def __init__(self, tol_s: float = SYNC_TOL_S) -> None:
        self.tol = tol_s
        self.epochs: list[Epoch] = []
        self.times: list[float] = []
        self._recent: list[float] = []
        self._last_used: Epoch | None = None
        self.out_of_order = 0

    @property
    def latest(self) -> float | None:
        return self.times[-1] if self.times else None

    @property
    def interval(self) -> float | None:
        """The base's epoch interval [s]: the smallest of its recent time steps."""
        steps = [b - a for a, b in zip(self._recent, self._recent[1:]) if b - a > 1e-3]
        return min(steps) if steps else None

    def add(self, ep: Epoch) -> bool:
        """Keep a base epoch; False (counted) when it is not later than the latest one."""
        t = ep.time.seconds
        if self.times and t <= self.times[-1] + 1e-9:
            self.out_of_order += 1
            return False
        self.epochs.append(ep)
        self.times.append(t)
        self._recent = (self._recent + [t])[-(INTERVAL_N + 1):]
        return True

    def final_for(self, t: float) -> bool:
        """Whether the match of rover time ``t`` can no longer change by later base epochs."""
        if not self.times:
            return False
        last = self.times[-1]
        if last >= t - self.tol:
            return True
        step = self.interval
        return step is not None and last + step > t + self.tol

    def select(self, t: float) -> tuple[Epoch | None, Epoch | None]:
        """(base epoch to hand to the solver or None to reuse the last one, the matched
        epoch or None). Epochs no later rover epoch can match are dropped."""
        k = bisect.bisect_right(self.times, t + self.tol) - 1
        if k < 0:
            return None, None
        b = self.epochs[k]
        new = b is not self._last_used
        self._last_used = b
        # later rover epochs match this one or newer ones: drop the older
        if k > 0:
            del self.epochs[:k]
            del self.times[:k]
        return (b if new else None), b

    def prune(self, t_now: float) -> None:
        """Bound the buffer when no rover epoch comes (base far ahead of the rover)."""
        k = bisect.bisect_left(self.times, t_now - KEEP_S)
        if k > 1:
            del self.epochs[:k - 1]
            del self.times[:k - 1]
