"""What a live session says once, when its streams contradict its options or one another:
systems the rover stream lacks, --nav files of another time, a base stream of other times than
the rover's, a rover far from its base for the model. ``coopland post`` refuses most of these
before it solves; a live stream may change (a receiver reconfigured, a caster's mount switched),
so here they are warnings and the session goes on."""

from __future__ import annotations

import logging

from gnss.models.ephemeris import EphemerisStore
from gnss.obs import Epoch
from gnss.rtk.limits import long_baseline_note

from tools.live.matching import BaseMatcher

log = logging.getLogger("coopland.live")


def tell_systems(epoch: Epoch, systems: str) -> None:
    """Warn once, at the first rover epoch, when the options' systems select none of the
    constellations it has (``coopland post`` refuses such a run; a live stream may change,
    so here it is said, after the outputs, and the session goes on)."""
    from gnss.obs import observed_systems, systems_gap

    why = systems_gap(systems, observed_systems([epoch]), "the rover stream's first epoch has")
    if why:
        log.warning("%s", why)


def tell_nav(epoch: Epoch, given: EphemerisStore, files: list) -> None:
    """Warn once, at the first rover epoch, when the --nav files hold no ephemeris of its
    constellations within the age limit of its time (another day's or another constellation's
    navigation data: ``coopland post`` refuses it; live goes on with the ephemerides the streams
    bring, which may be all it needs, so it is a warning)."""
    from gnss.obs import observed_systems

    why = given.coverage_gap(epoch.time, epoch.time, observed_systems([epoch]),
                             f"rover stream's first epoch {epoch.time.iso()} GPST")
    if why:
        log.warning("--nav %s: %s; only the streams' own ephemerides are used",
                    ", ".join(map(str, files)), why)


MISMATCH_S = 3600.0   # a newest base epoch this much older than the rover's: streams of other times


def _span(s: float) -> str:
    """A duration [s] as "4 d 03:38:41" / "00:12:05"."""
    d, r = divmod(int(round(abs(s))), 86400)
    text = f"{r // 3600:02d}:{r // 60 % 60:02d}:{r % 60:02d}"
    return f"{d} d {text}" if d else text


def tell_time_gap(epoch: Epoch, matcher: BaseMatcher, max_age_s: float, base_talking: bool) -> bool:
    """Warn, once per session, when the base stream's epochs are not of the rover epoch's time:
    all later than it by more than ``max_age_s``, or -- while the base still sends
    (``base_talking``: a base that stopped an hour ago is an outage, shown as such) -- the newest
    more than MISMATCH_S older (a base of another day, or a wrong --time-hint on one MSM stream:
    every epoch is single and "no base" alone does not say why; ``coopland post`` refuses such
    a pair). True once said."""
    if not matcher.times:
        return False
    t = epoch.time.seconds
    first, newest = matcher.epochs[0], matcher.epochs[-1]
    if first.time.seconds - t > max_age_s + matcher.tol:
        where = f"its epochs begin at {first.time.iso()}, {_span(first.time.seconds - t)} later"
    elif base_talking and t - newest.time.seconds > MISMATCH_S:
        where = f"its newest epoch is {newest.time.iso()}, {_span(t - newest.time.seconds)} earlier"
    else:
        return False
    log.warning("rover epoch %s has no base epoch within --max-age %g s: %s (GPST); rover and base "
                "streams of different times (another day's log, or a wrong --time-hint?)",
                epoch.time.iso(), max_age_s, where)
    return True


def tell_long_baseline(sol, base_pos) -> bool:
    """Log, once per session, that the rover is far from the base for this model
    (:mod:`gnss.rtk.limits`); True once that has been decided (said, or not needed: no base
    position, as in moving-base mode)."""
    if base_pos is None:
        return True
    note = long_baseline_note([sol.pos], base_pos)
    if note:
        log.warning("%s", note)
    return True
