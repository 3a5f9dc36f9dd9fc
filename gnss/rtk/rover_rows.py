"""The rover epoch's zero-difference rows ahead of the RTK update.

The solver evaluates the rover's satellites with the rover's own ephemeris choice and moves
the base's from them (:func:`gnss.rtk.zd.build_zd` with ``ref``): in real time the rover
epoch is in hand while its base epoch is still on the way, so its rows -- and its slip
tests, which need only the rover's own epochs -- can be made before the base arrives.
Post-processing prefetches batches of rover epochs (one orbit evaluation for many), live
prepares each as it arrives. Either way the update gets the bits it would have made itself:
rows are used only for the epoch and navigation store they were made with, and a prepared
epoch's slip detection is undone when the update does not take it.
"""

from __future__ import annotations

from gnss.models.ephemeris import EphemerisStore
from gnss.obs import Epoch
from gnss.rtk.slipdetect import SlipDetector
from gnss.rtk.zd import ZdObs, build_zd, build_zd_many


class RoverRows:
    """Rows of rover epochs made ahead for :class:`gnss.rtk.RtkSolver`, whose rover slip
    detector ``slips`` they share. ``systems``/``nfreq``/``cn0_min``: the options' selection
    (systems, bands, C/N0 mask [dB-Hz])."""

    def __init__(self, systems: str, nfreq: int, slips: SlipDetector, cn0_min: float = 0.0) -> None:
        self.systems, self.nfreq, self.slips, self.cn0_min = systems, nfreq, slips, cn0_min
        self.prefetched: dict[int, tuple] = {}   # id(epoch) -> (epoch, nav, rows)
        self.prepared: tuple | None = None       # (epoch, its rows, its slips, detector before)

    def prefetch(self, epochs: list[Epoch], nav: EphemerisStore) -> None:
        """Rows of ``epochs``, their satellites evaluated in one vectorized call; any made
        before and not taken are dropped."""
        zds = build_zd_many(list(epochs), nav, self.systems, self.nfreq, self.cn0_min)
        self.prefetched = {id(e): (e, nav, z) for e, z in zip(epochs, zds)}

    def prepare(self, rover: Epoch, nav: EphemerisStore) -> None:
        """:meth:`prefetch` of one epoch and its slip detection (undone if the update does
        not take it: :meth:`slips_of`)."""
        if self.prepared is not None:   # one prepared before and not updated: undone
            self.slips.restore(self.prepared[3])
        self.prefetch([rover], nav)
        z = self.prefetched[id(rover)][2]
        snap = self.slips.state()
        self.prepared = (rover, z, self.slips.detect(z), snap)

    def rows(self, rover: Epoch, nav: EphemerisStore) -> ZdObs:
        """The rover epoch's rows: the ones made ahead for it with ``nav``, else made now."""
        hit = self.prefetched.pop(id(rover), None)
        if hit is not None and hit[0] is rover and hit[1] is nav:
            return hit[2]
        return build_zd(rover, nav, self.systems, self.nfreq, cn0_min=self.cn0_min)

    def same_issues(self, rz: ZdObs, rover: Epoch, nav: EphemerisStore,
                    base: ZdObs | None) -> ZdObs:
        """``rz`` again with the ephemeris issues of the ``base`` rows where they differ (a
        base epoch kept for several rover epochs across an ephemeris change): the clock
        difference between issues (decimetres) would otherwise stay in the single
        difference."""
        be = base.ephs if base is not None else None
        if not be or all(be.get(s, e) is e for s, e in rz.ephs.items()):
            return rz
        return build_zd(rover, nav, self.systems, self.nfreq, issues=be, cn0_min=self.cn0_min)

    def slips_of(self, rover: Epoch, rz: ZdObs) -> set:
        """The slips of the rows ``rz`` the update uses for ``rover``: those found when it
        was prepared if these are its prepared rows, else detected now (the detector first
        put back if another epoch, or other rows, were prepared)."""
        p, self.prepared = self.prepared, None
        if p is not None:
            if p[0] is rover and p[1] is rz:
                return p[2]
            self.slips.restore(p[3])
        return self.slips.detect(rz)
