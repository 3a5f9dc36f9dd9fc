"""tools.sim.idle_gc: automatic collection off while a simulated landing runs (the loop collects
between controller samples), and the collector's state restored after it, also on an error."""
import gc

import pytest

from tools.sim.idle_gc import collection_between_samples


def test_collection_off_inside_and_restored_after():
    assert gc.isenabled()
    with collection_between_samples() as c:
        assert not gc.isenabled()
        junk = []
        junk.append(junk)  # a cycle only the collector frees
        del junk
        c.collect()
        assert c.collections == 1
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_restored_after_an_error():
    with pytest.raises(RuntimeError):
        with collection_between_samples():
            raise RuntimeError("boom")
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_a_landing_runs_without_automatic_collection(monkeypatch):
    from tools.sim import engine
    from tools.sim.scenarios import get_scenario

    seen = []
    step = engine.Supervisor.step

    def watched(self, inp):
        seen.append(gc.isenabled())
        return step(self, inp)

    monkeypatch.setattr(engine.Supervisor, "step", watched)
    r = engine.run_landing(get_scenario("quad-boat"), "mpc", seed=1, record=False)
    assert r.landed and seen and not any(seen)
    assert gc.isenabled()
