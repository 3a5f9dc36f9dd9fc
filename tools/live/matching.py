"""Which base epoch a rover epoch is solved with, in arrival order — post-processing's rule —
and how long a live rover epoch waits for it.

``coopland post`` (:func:`gnss.rtk.post.match_base`) gives each rover epoch at ``t`` the
latest base epoch at or before ``t + SYNC_TOL_S``, and hands the solver a base epoch only
when it is a new one (the solver reuses the last one while its age is within max-age). Live,
the same choice can be made as soon as it is *final*: once a base epoch at or after
``t - SYNC_TOL_S`` has arrived, or when the next base epoch (last + the base's interval) is
due after ``t + SYNC_TOL_S``. Until then the session holds the rover epoch; a file replayed at
``speed=max`` is never late, only ended. On a live base the wait is bounded by
:class:`BaseLag`: a rover epoch waits at most ``base_wait_s``, and not at all when the base's
recent epochs typically came more than that after the rover's of the same time (it is then
solved at once with the newest base epoch, as RTKLIB's rtkrcv always does). A rover epoch
solved before its base epoch arrived is flagged ``base_late``.
"""

from __future__ import annotations

import bisect
import collections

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
        # base epochs the last select passed over (between the one used before and the one
        # matched): the solver is told of them (RtkSolver.skip_base), as post_process does
        self.skipped: list[Epoch] = []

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
        self.skipped = []
        if k < 0:
            return None, None
        b = self.epochs[k]
        new = b is not self._last_used
        if new and self._last_used is not None:
            first = 1 if self.epochs[0] is self._last_used else 0
            self.skipped = self.epochs[first:k]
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


LAG_SAMPLES = 30     # recent (base - rover) arrival lags the wait is learnt from
LAG_QUANTILE = 0.9   # the typical lag: 9 in 10 base epochs come within it


class BaseLag:
    """How much later than the rover's epoch of the same time the base's arrives (both
    measured at the last byte's arrival, time.monotonic), learnt from the last LAG_SAMPLES
    epoch pairs, and the wait it allows a rover epoch (:meth:`wait_s`)."""

    def __init__(self, base_wait_s: float, tol_s: float = SYNC_TOL_S) -> None:
        self.base_wait_s = base_wait_s
        self.tol = tol_s
        self._rover: collections.OrderedDict = collections.OrderedDict()  # time -> arrival
        self._base: collections.OrderedDict = collections.OrderedDict()
        self.lags: collections.deque = collections.deque(maxlen=LAG_SAMPLES)

    def _note(self, mine: collections.OrderedDict, other: collections.OrderedDict,
              t: float, mono: float, sign: float) -> None:
        key = round(t / self.tol)
        hit = other.pop(key, None)
        if hit is not None:
            self.lags.append(sign * (mono - hit))
        else:
            mine[key] = mono
            while len(mine) > 2 * LAG_SAMPLES:
                mine.popitem(last=False)

    def rover(self, t: float, mono: float) -> None:
        """A rover epoch at data time ``t`` [s] arrived at ``mono``."""
        self._note(self._rover, self._base, t, mono, -1.0)

    def base(self, t: float, mono: float) -> None:
        """A base epoch at data time ``t`` [s] arrived at ``mono``."""
        self._note(self._base, self._rover, t, mono, 1.0)

    @property
    def typical(self) -> float | None:
        """The LAG_QUANTILE quantile of the recent lags [s] (None: no pair seen yet)."""
        if not self.lags:
            return None
        v = sorted(self.lags)
        return v[min(len(v) - 1, int(LAG_QUANTILE * len(v)))]

    def wait_s(self) -> float:
        """How long after its arrival a rover epoch waits for its base epoch [s]:
        ``base_wait_s`` while the base typically comes within it (or no lag is known yet),
        0 when it typically comes later (waiting would only delay every solution, and the
        newest base epoch is what it would get anyway). Why the whole bound and not the
        typical lag plus a margin: on a loaded machine the base's reader thread is at times
        scheduled tens of ms after the rover's, and a rover epoch solved without a base
        epoch that was already in the socket changes the filter (and every later epoch) for
        nothing; a base epoch that comes with the rover's ends the wait at once."""
        lag = self.typical
        if lag is None or lag <= self.base_wait_s:
            return self.base_wait_s
        return 0.0
