from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED = (ROOT / ".." / "shared" / "data").resolve()


def shared_file(rel: str) -> Path:
    """A file of ../shared/data; the test is skipped where the shared data is not present."""
    p = SHARED / rel
    if not p.exists():
        pytest.skip(f"shared data not present: {p}")
    return p


@pytest.fixture
def shared():
    return shared_file
