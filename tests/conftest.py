import os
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


JSB_ROOT = os.environ.get("COOPLAND_JSBSIM_ROOT") or str((ROOT / ".." / "shared" / "jsbsim").resolve())


def jsbsim_root_or_skip() -> str:
    """The JSBSim root (aircraft/, engine/); the test is skipped without the jsbsim package or the files."""
    try:
        import jsbsim  # noqa: F401
    except ImportError:
        pytest.skip("jsbsim not installed (pip install jsbsim)")
    from tools.sim.fixedwing.jsbsim_plant import resolve_root
    try:
        resolve_root(JSB_ROOT)
    except OSError as e:
        pytest.skip(f"JSBSim aircraft root not present: {e}")
    return JSB_ROOT
