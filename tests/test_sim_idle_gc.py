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


def test_a_heap_its_owner_froze_stays_frozen_through_a_landing():
    """A process whose owner froze its heap (tools.heap: a Dask worker after its first task,
    forked --jobs workers): a landing's collector neither freezes again nor gives the heap
    back, so later full collections still skip it; then the owner's unfreeze gives it back."""
    from tools import heap

    assert gc.get_freeze_count() == 0 and not heap.frozen()
    heap.freeze(collect_first=True)
    try:
        held = gc.get_freeze_count()
        assert held > 0 and heap.frozen()
        for _ in range(2):
            with collection_between_samples() as c:
                assert not gc.isenabled()
                c.collect()
            # not given back (-> 0) nor frozen again (-> held + the landing's objects); a frozen
            # object freed meanwhile by refcount (a thread an earlier test left ending: seen once
            # in a full run, 432472 against 432474) lowers the count by that object alone
            n = gc.get_freeze_count()
            assert gc.isenabled() and held - 1000 <= n <= held, (n, held)
    finally:
        heap.unfreeze()
    assert gc.get_freeze_count() == 0 and not heap.frozen()


def _freeze_after_a_landings_collector(_):
    """In a worker: what a landing's collector leaves of the heap's freeze."""
    with collection_between_samples() as c:
        c.collect()
    return gc.get_freeze_count()


def test_forked_job_workers_keep_the_heap_frozen_across_landings():
    from tools.tasks import Task, run_tasks

    done = list(run_tasks([Task(f"f{i}", _freeze_after_a_landings_collector, (i,))
                           for i in range(6)], jobs=2))
    assert all(d.error is None for d in done), [d.error for d in done]
    assert all(d.value > 0 for d in done), [d.value for d in done]
    assert gc.get_freeze_count() == 0   # the parent's given back
