"""RtkOptions.snr_mask_dbhz / --snr-mask (RTKLIB pos1-snrmask): signals weaker than the C/N0
mask are not used, in either receiver; a log without C/N0 is said to be unmasked."""

import copy
import math
from pathlib import Path

import pytest

from gnss.io.reader import read_log
from gnss.rtk import RtkOptions
from gnss.rtk.post import merged_nav
from gnss.rtk.zd import build_zd
from tools.cli import main

DATA = Path(__file__).resolve().parent.parent / "data"
ROVER, BASE = DATA / "sample_rover.rtcm3", DATA / "sample_base.rtcm3"


@pytest.fixture(scope="module")
def logs():
    r, b = read_log(ROVER), read_log(BASE)
    return r, b, merged_nav(r, b)


def test_weak_signals_are_left_out_and_said_why(logs):
    r, _, nav = logs
    ep = copy.deepcopy(r.epochs[10])
    weak, blind = sorted(ep.sats)[:2]
    for sig in ep.sats[weak].signals.values():
        sig.cn0 = 20.0
    for sig in ep.sats[blind].signals.values():
        sig.cn0 = math.nan            # no C/N0 given: nothing to judge, used
    full = build_zd(ep, nav, "GRECJ", 2)
    masked = build_zd(ep, nav, "GRECJ", 2, cn0_min=35.0)
    assert weak in set(full.sat.tolist()) and weak not in set(masked.sat.tolist())
    assert masked.excluded[weak] == "C/N0 below the 35 dB-Hz mask"
    assert blind in set(masked.sat.tolist())
    assert (masked.cn0[masked.sat != blind] >= 35.0).all()


def test_the_option_is_range_checked():
    with pytest.raises(ValueError, match="snr_mask_dbhz"):
        RtkOptions(snr_mask_dbhz=70.0)


def _rows(p: Path):
    return [ln.split() for ln in p.read_text().splitlines() if not ln.startswith("%")]


def test_post_with_a_mask(tmp_path, capsys):
    a, b, c = tmp_path / "a.pos", tmp_path / "b.pos", tmp_path / "c.pos"
    assert main(["post", str(ROVER), str(BASE), "--no-progress", "-o", str(a)]) == 0
    assert main(["post", str(ROVER), str(BASE), "--snr-mask", "0", "--no-progress", "-o", str(b)]) == 0
    assert _rows(a) == _rows(b)                       # 0: every signal, the same solution
    assert main(["post", str(ROVER), str(BASE), "--snr-mask", "45", "--no-progress", "-o", str(c)]) == 0
    assert "% snr mask  : 45 dB-Hz (both receivers, every band)" in c.read_text().splitlines()
    ns_all = sum(int(r[6]) for r in _rows(a))
    ns_masked = sum(int(r[6]) for r in _rows(c))
    assert ns_masked < ns_all
    assert main(["post", str(ROVER), str(BASE), "--snr-mask", "70", "--no-progress", "-o", str(c)]) == 2
    assert "--snr-mask 70: must be in [0, 60] dB-Hz" in capsys.readouterr().err


def test_a_log_without_cn0_is_named(tmp_path, capsys):
    from gnss.io.rinex.obs_writer import write_rinex_obs

    r = read_log(ROVER)
    eps = copy.deepcopy(r.epochs[:40])
    for ep in eps:
        for so in ep.sats.values():
            for sig in so.signals.values():
                sig.cn0 = math.nan
    obs = tmp_path / "rover.obs"
    write_rinex_obs(obs, eps)
    out = tmp_path / "o.pos"
    assert main(["post", str(obs), str(BASE), "--nav", str(BASE), "--snr-mask", "35",
                 "--no-progress", "-o", str(out)]) == 0
    assert ("snr mask  : the rover log gives no C/N0 (RINEX without S observations): the mask "
            "does not apply to its signals") in capsys.readouterr().err
