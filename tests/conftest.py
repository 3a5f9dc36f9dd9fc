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


def read_str_pair(n_rover_epochs: int):
    """The STR24 (rover, first n epochs) / STR17 (base) logs of ../shared/data, freshly read."""
    from gnss.io.reader import read_log

    r = read_log(shared_file("swift-gnss-converters/week-rollover-STR24.rtcm3"))
    b = read_log(shared_file("swift-gnss-converters/week-rollover-STR17.rtcm3"))
    r.epochs = r.epochs[:n_rover_epochs]
    return r, b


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


@pytest.fixture(scope="session")
def cluster(tmp_path_factory):
    """A real Dask cluster on loopback: ``dask scheduler`` and two ``dask worker`` processes
    (tests/dask_helpers.py), shared by the cluster tests of every module, stopped at the end."""
    pytest.importorskip("distributed", reason="Dask is the optional extra: pip install -e \".[cluster]\"")
    from dask_helpers import ProcessCluster

    with ProcessCluster(workers=2, log_dir=tmp_path_factory.mktemp("dask")) as c:
        yield c
