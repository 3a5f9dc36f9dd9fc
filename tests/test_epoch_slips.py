"""gnss.rtk.epoch_slips: slips of both receivers are kept until an epoch with double
differences takes them, so a base epoch whose rover epoch got no differential solution does
not lose its slips (the detector compares the next base epoch with it and will not see them
again)."""

from gnss.rtk.epoch_slips import EpochSlips
from gnss.rtk.slip_record import SlipRecord


class _Detector:
    def __init__(self, found):
        self.found = list(found)

    def detect(self, zd):
        return set(self.found.pop(0))


def test_base_slips_of_an_epoch_not_taken_are_kept_with_the_next_ones():
    s = EpochSlips(_Detector([{("G05", 1)}, {("G12", 2)}]))
    rec = SlipRecord()
    s.base_epoch("b1", None, rec)          # its rover epoch got no differential solution
    s.base_epoch("b2", None, rec)
    assert s.take() == {("G05", 1), ("G12", 2)}
    assert s.take() == set()
    # the record keeps what each base epoch itself showed (the backward run's hand-over)
    assert [x for _, x in rec.base] == [{("G05", 1)}, {("G12", 2)}]
