"""tools.heap.collection_paused: no automatic collection while a command reads its logs, the
collector's state before restored after, also after an error."""

import gc

import pytest

from tools.heap import collection_paused


@pytest.mark.parametrize("enabled", [True, False])
def test_off_inside_and_the_state_before_restored(enabled):
    was = gc.isenabled()
    try:
        (gc.enable if enabled else gc.disable)()
        with collection_paused():
            assert not gc.isenabled()
        assert gc.isenabled() is enabled
    finally:
        (gc.enable if was else gc.disable)()


def test_restored_after_an_error():
    assert gc.isenabled()
    with pytest.raises(ValueError):
        with collection_paused():
            raise ValueError("a bad log")
    assert gc.isenabled()


def test_reading_a_log_for_post_runs_paused(monkeypatch, tmp_path):
    """coopland post's reading (tools.cli.post.load_inputs) calls read_log with automatic
    collection off, and gives it back after."""
    import gnss.io.reader as reader
    from tools.cli.post import load_inputs

    seen = []
    real = reader.read_log

    def spy(*a, **k):
        seen.append(gc.isenabled())
        return real(*a, **k)

    monkeypatch.setattr(reader, "read_log", spy)
    from pathlib import Path
    sample = Path(__file__).resolve().parent.parent / "data" / "sample_base.rtcm3"
    data, _ = load_inputs(str(sample), [], None, False)
    assert data.epochs and seen == [False]
    assert gc.isenabled()
