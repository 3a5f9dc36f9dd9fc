"""The slips a forward run found, for the same data run backward (time reversed).

A slip test compares an epoch with the one before it in time: its loss-of-lock indicator,
lock time, Doppler and geometry-free tests say that tracking broke *between* the two. Run
backward, the filter goes from epoch k to epoch k-1, and the break between them is what the
tests found at epoch k. So the backward run takes, at each epoch, the slips the forward run
found at the next later one (RTKLIB's rtkpos does the same with the LLI it kept from the
epoch processed before). The tests themselves need the time order: a lock time grows with
time, and the backward run reading it as "lock went down" would flag every signal.
"""

from __future__ import annotations

from gnss.obs import Epoch


class SlipRecord:
    """Filled by a forward :class:`gnss.rtk.RtkSolver` (its ``slip_record``): the slips
    found at each rover epoch and at each base epoch it used, in the order it used them."""

    def __init__(self) -> None:
        self.rover: dict[int, set] = {}      # id(rover epoch) -> slips found there
        self.base: list[tuple[Epoch, set]] = []   # base epochs in the order used

    def note_rover(self, epoch: Epoch, slips: set) -> None:
        self.rover[id(epoch)] = set(slips)

    def note_base(self, epoch: Epoch, slips: set) -> None:
        self.base.append((epoch, set(slips)))

    def backward(self, rover_epochs: list[Epoch]) -> "BackwardSlips":
        """The slips for a backward run over ``rover_epochs`` (in time order, the forward
        run's): each epoch gets those of the next later one."""
        r = {id(e): self.rover.get(id(later), set())
             for e, later in zip(rover_epochs, rover_epochs[1:])}
        b = {id(e): later for (e, _), (_, later) in zip(self.base, self.base[1:])}
        return BackwardSlips(r, b)


class BackwardSlips:
    """What a backward run's solver takes instead of its own slip tests
    (:meth:`gnss.rtk.RtkSolver.use_slips`): epochs without an entry (the last epoch, the
    first one run backward) have none."""

    def __init__(self, rover: dict[int, set], base: dict[int, set]) -> None:
        self._rover, self._base = rover, base

    def rover(self, epoch: Epoch) -> set:
        return set(self._rover.get(id(epoch), ()))

    def base(self, epoch: Epoch) -> set:
        return set(self._base.get(id(epoch), ()))
