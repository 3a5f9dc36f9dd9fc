"""An SPP position that is output although RAIM failed or could not check it says so on its
own .pos line (a '%' reason line after it), not only as a count on stderr: on a real
Septentrio log (CEDA00USA, georinex's test data) such epochs were 2-400 km off."""

import numpy as np
import pytest

from gnss.io.rinex import write_rinex_nav, write_rinex_obs
from gnss.spp.solver import SppOptions, solve_spp
from tools.cli import main

from synth_gnss import RCV, T0, constellation, exact_epoch, store_of

CODES = {"G": ("1C", "2W")}
CLK = {"G": 3000.0}


@pytest.fixture(scope="module")
def ephs():
    return constellation("G")


def _epoch(ephs, k, n_sats, bad_m=0.0):
    ep = exact_epoch(ephs, T0 + k, RCV, CLK, CODES)
    keep = sorted(ep.sats)[:n_sats]
    ep.sats = {s: ep.sats[s] for s in keep}
    for sig in ep.sats[keep[0]].signals.values():
        sig.pr += bad_m
    return ep


def test_flagged_positions_carry_a_reason_and_good_ones_none(ephs):
    opts = SppOptions(systems="G")
    good = solve_spp(_epoch(ephs, 100, 7), store_of(ephs), opts)
    assert good.ok and good.quality == "ok" and good.reason == ""
    bad = solve_spp(_epoch(ephs, 100, 5, bad_m=3000.0), store_of(ephs), opts)
    assert bad.ok and bad.quality == "raim-failed"
    assert bad.reason.startswith("raim-failed: chi-square ") and "(dof 1)" in bad.reason
    four = solve_spp(_epoch(ephs, 100, 4, bad_m=3000.0), store_of(ephs), opts)
    assert four.ok and four.quality == "no-redundancy"
    assert four.reason.startswith("no-redundancy: ")


def test_post_single_writes_the_reason_after_the_flagged_line(ephs, tmp_path, capsys):
    eps = [_epoch(ephs, k, 7) for k in range(0, 3)] + [_epoch(ephs, 3, 5, bad_m=3000.0)]
    obs, nav, pos = tmp_path / "r.rnx", tmp_path / "n.rnx", tmp_path / "r.pos"
    write_rinex_obs(obs, eps)
    write_rinex_nav(nav, store_of(ephs))
    assert main(["post", str(obs), "--nav", str(nav), "--no-smoothing", "--no-progress",
                 "-o", str(pos)]) == 0
    assert "raim-failed 1" in capsys.readouterr().err
    lines = pos.read_text().splitlines()
    data = [i for i, ln in enumerate(lines) if not ln.startswith("%")]
    assert len(data) == 4
    assert all(not lines[i + 1].startswith("% ") or "single:" not in lines[i + 1] for i in data[:3])
    assert "single: raim-failed: chi-square" in lines[data[3] + 1]
    assert np.isfinite(float(lines[data[3]].split()[2]))
