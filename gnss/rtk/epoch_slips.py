"""The slips of both receivers that reset ambiguities at an RTK epoch.

:class:`EpochSlips` collects them for :class:`gnss.rtk.RtkSolver`: found by each receiver's
:class:`~gnss.rtk.slipdetect.SlipDetector` (the rover's through
:class:`~gnss.rtk.rover_rows.RoverRows`, which may have run it ahead), or in a backward run
those the forward run found (:mod:`gnss.rtk.slip_record`); a forward run of a combined
solution notes them in its :class:`~gnss.rtk.slip_record.SlipRecord`. Both receivers' are
kept until an epoch with double differences resets their ambiguities: a slip seen while no
differential solution is possible (no base yet, base too old, base unusable) still counts then.
"""

from __future__ import annotations

from gnss.obs import LLI_SLIP, Epoch
from gnss.rtk.rover_rows import RoverRows
from gnss.rtk.slip_record import BackwardSlips, SlipRecord
from gnss.rtk.slipdetect import SlipDetector
from gnss.rtk.zd import ZdObs


class EpochSlips:
    """Slipped (satellite, slot) keys not yet applied. ``base``: the base receiver's
    detector; ``given``: a backward run's slips, used instead of the detectors (None: the
    detectors')."""

    def __init__(self, base: SlipDetector) -> None:
        self.base = base
        self.given: BackwardSlips | None = None
        self._base: set = set()    # every base epoch's since they were last taken
        # (sat, code) flagged loss-of-lock in base epochs the solver was not given
        self._skipped: set[tuple[str, str]] = set()
        self._rover: set = set()   # every rover epoch's since they were last taken

    def base_epoch(self, epoch: Epoch, zd: ZdObs, record: SlipRecord | None) -> None:
        """The slips of a new base epoch (rows ``zd``), noted in ``record`` if given; kept
        with those of earlier base epochs not yet taken. (They used to replace them: a base
        epoch whose rover epoch got no differential solution -- the base judged unusable --
        then lost its slips, and the detector, comparing the next base epoch with it, does
        not see them again.)"""
        found = self.given.base(epoch) if self.given else self.base.detect(zd)
        if self._skipped:
            for key, sat, code in zip(zd.keys(), zd.sat.tolist(), zd.code.tolist()):
                if (sat, code) in self._skipped:
                    found.add(key)
                    self._skipped.discard((sat, code))
        if record is not None:
            record.note_base(epoch, found)
        self._base |= found

    def skipped_base(self, epoch: Epoch) -> None:
        """A base epoch between two the solver is given (a base logging faster than the rover,
        or the rover's epochs thinned by --interval): its loss-of-lock flags reach the signal's
        next base epoch given, since the detector compares given epochs only. A backward run
        takes the forward run's slips instead (which include these)."""
        if self.given is None:
            self._skipped.update((sat, sig.code) for sat, sig in epoch.iter_signals()
                                 if sig.lli & LLI_SLIP)

    def rover_epoch(self, epoch: Epoch, rz: ZdObs, rows: RoverRows,
                    record: SlipRecord | None) -> None:
        """The slips of a rover epoch (rows ``rz``: :meth:`RoverRows.slips_of`), noted in
        ``record`` if given."""
        found = self.given.rover(epoch) if self.given else rows.slips_of(epoch, rz)
        if record is not None:
            record.note_rover(epoch, found)
        self._rover |= found

    def take(self) -> set:
        """Every slip kept, of both receivers; none are kept after."""
        out = self._rover | self._base
        self._base, self._rover = set(), set()
        return out
