"""Whether the base's observations still come from where the base position says.

An NTRIP mount that serves the nearest station of a network (or a VRS re-generated as the
rover moves) switches the receiver behind the stream; the new station's RTCM 1005/1006
follows only at its next repetition, 5-60 s later, often with the same station ID. Until then
the observations are another receiver's while the base position is the old one's: RTK fixes
again within a second (the double differences are consistent with the old position plus the
new baseline) and every fix is off by the distance between the stations. Measured on the STR
pair spliced into one base stream (STR17, then STR24 at 00:05:00): six fixes 70.3 m off,
until the 1006 of STR24 came.

The test: one least-squares step of the base's code residuals at its known position gives
where its code says it is (the offset, metres; a few metres of broadcast-orbit, ionosphere
and multipath error on a static base). Its median over the last epochs is the base's own
(a RINEX APPROX POSITION may be tens of metres off, and stays so); a base epoch whose offset
lies farther than :data:`BASE_JUMP_M` from it is not the same receiver at the same place.
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

BASE_JUMP_M = 30.0      # far above a static base's code-position noise, below station spacing
BASE_MOVED_M = 0.5      # a base position moved farther (RTCM 1005/1006): another base
LEARN = 3               # offsets that must agree before epochs are judged against them
MIN_EL_RAD = math.radians(15.0)
HISTORY = 10            # offsets the base's own is the median of
MIN_REDUNDANCY = 2      # rows beyond the unknowns (3 + one clock per system)
MAX_RESIDUAL_M = 15.0   # a post-fit code residual beyond it is dropped (at most 3 per epoch)


def code_offset(sat: np.ndarray, slot: np.ndarray, res_p: np.ndarray, los: np.ndarray,
                el: np.ndarray) -> np.ndarray | None:
    """ECEF offset [m] of the position the code residuals ``res_p`` = pr - model [m] (rows of
    one receiver epoch, :class:`gnss.rtk.zd.ZdModel`) point to from the one they were
    modelled at; one clock per system, first-frequency rows above 15 deg, the worst
    residual dropped while beyond MAX_RESIDUAL_M (three times at most). None without enough
    rows or without a fit."""
    use = (slot == 0) & (el >= MIN_EL_RAD) & np.isfinite(res_p)
    if not use.any():
        return None
    sys_of = np.array([s[0] for s in sat[use]])
    r, e = res_p[use], los[use]
    for _ in range(3):
        systems = sorted(set(sys_of.tolist()))
        n_unknown = 3 + len(systems)
        if r.size < n_unknown + MIN_REDUNDANCY:
            return None
        H = np.zeros((r.size, n_unknown))
        H[:, :3] = -e
        for k, s in enumerate(systems):
            H[sys_of == s, 3 + k] = 1.0
        x, *_ = np.linalg.lstsq(H, r, rcond=None)
        v = np.abs(r - H @ x)
        worst = int(np.argmax(v))
        # an absolute bound: a static base's code fits to a few metres, and a gross
        # pseudorange spreads over the others' residuals enough to pass any test of their scale
        if v[worst] <= MAX_RESIDUAL_M:
            return x[:3]
        keep = np.ones(r.size, bool)
        keep[worst] = False
        r, e, sys_of = r[keep], e[keep], sys_of[keep]
    return None   # still not a fit after three drops: no judgement from this epoch


class BaseWatch:
    """The base's code offset over its epochs (:func:`code_offset`); :meth:`check` says how
    far an epoch's lies from the base's own, when farther than :data:`BASE_JUMP_M` and the
    base's own is known (:data:`LEARN` epochs that agree)."""

    def __init__(self) -> None:
        self._hist: deque = deque(maxlen=HISTORY)

    def reset(self) -> None:
        """A new base position: its own offset is learnt again."""
        self._hist.clear()

    def check(self, offset: np.ndarray | None) -> float | None:
        """The distance [m] of ``offset`` from the base's own offset if beyond
        :data:`BASE_JUMP_M` (such epochs do not enter it), else None (also for None)."""
        if offset is None:
            return None
        if self._hist:
            own = np.median(np.array(self._hist), axis=0)
            d = float(np.linalg.norm(offset - own))
            if d > BASE_JUMP_M:
                if len(self._hist) >= LEARN:
                    return d
                self._hist.clear()   # too few to tell which is the base's own: learn anew
        self._hist.append(offset)
        return None


class BaseGuard:
    """Whether the solver's base may be used, as the base stream changes under it: a change
    of the base epochs' RTCM station ID, a base position that moves (a new 1005/1006), and
    base epochs whose code left the position (:class:`BaseWatch`). ``restart`` tells the
    solver to start its filter again (the baseline and ambiguities were the old base's);
    :meth:`blocked` and :meth:`judge` say why a base epoch gives no RTK.

    ``watch``: positions are known and static (not moving-base mode); ``from_stream``: the
    base position comes from the stream's station records (no ``base_pos`` option), so after
    a station change it is waited for. ``stats``: the solver's counters."""

    def __init__(self, stats: dict, watch: bool, from_stream: bool) -> None:
        self.stats, self.watch, self.from_stream = stats, watch, from_stream
        self.restart = False
        self._code = BaseWatch()
        self._sid = None        # station ID of the base epochs so far
        self._pos_sid = None    # station ID the base position was sent for (None: not known)
        self._wait = None       # (old, new): the station changed, its position not come yet

    def position(self, old: np.ndarray | None, new: np.ndarray, station_id: int | None) -> None:
        """A base position ``new`` [ECEF m] replaces ``old`` (None: the first), sent for
        ``station_id`` (None: not known, taken as the current station's)."""
        self._pos_sid = station_id
        if self._wait is not None and station_id in (None, self._wait[1]):
            self._wait = None
        if old is not None and float(np.linalg.norm(new - old)) > BASE_MOVED_M:
            self.restart = True
            self._code.reset()
            self.stats["base_moves"] += 1

    def station(self, sid: int | None) -> None:
        """The next base epoch's RTCM station ID (None: not RTCM)."""
        if sid is not None and self._sid is not None and sid != self._sid:
            # another station's observations: its ambiguities are not the old ones, and a
            # position sent for the old station is not its position (the stations may be
            # closer than the code test can tell)
            self.restart = True
            self.stats["base_station_changes"] += 1
            if self.watch and self.from_stream and self._pos_sid != sid:
                self._wait = (self._sid, sid)
        if sid is not None:
            self._sid = sid

    def blocked(self) -> str:
        """Why no base epoch can be used before the new station's position comes, or ''."""
        if self._wait is None or not self.watch:
            return ""
        old, new = self._wait
        return (f"no base: the base stream changed from station {old} to station {new}, "
                f"whose position has not come yet (RTCM 1005/1006 of station {new})")

    def judge(self, sat: np.ndarray, slot: np.ndarray, res_p: np.ndarray, los: np.ndarray,
              el: np.ndarray) -> str:
        """Why a base epoch, modelled at the base position (:func:`code_offset`'s rows),
        gives no RTK, or ''."""
        if not self.watch:
            return ""
        jump = self._code.check(code_offset(sat, slot, res_p, los, el))
        if jump is None:
            return ""
        # another receiver behind the stream, its position not yet sent: every fix would be
        # off by the distance between the two
        if not self.restart:
            self.stats["base_jumps"] += 1
        self.restart = True
        return ("no base: the base's observations left its position (its code puts it "
                f"{jump:.1f} m from where its earlier epochs were: another station on the "
                "base stream, or a base that moves, for --mode moving-base?); no RTK until "
                "a base position that agrees, its RTCM 1005/1006 or --base-pos")
