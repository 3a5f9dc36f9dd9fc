"""The same inputs give the same .pos file in every process: nothing the output shows may
depend on the iteration order of sets of strings (which follows each process's hash seed)."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_pos_file_does_not_depend_on_the_hash_seed(shared, tmp_path):
    d = "cssrlib/"
    rover, base, nav = (shared(d + n) for n in ("SEPT078M1.21O", "3034078M1.21O", "SEPT078M.21P"))
    texts = []
    for seed in ("1", "2", "3"):
        out = tmp_path / f"s{seed}.pos"
        cmd = [sys.executable, "-m", "tools.cli", "post", str(rover), str(base), "--nav", str(nav),
               "--base-pos", "-3959400.631", "3385704.533", "3667523.111", "--no-progress",
               "-o", str(out)]
        env = {**os.environ, "PYTHONHASHSEED": seed, "PYTHONPATH": str(ROOT)}
        subprocess.run(cmd, cwd=ROOT, env=env, check=True, capture_output=True, timeout=300)
        # the header names the run's inputs and options, not the time it ran: all comparable
        texts.append(out.read_text())
    assert "ambiguity resets (" in texts[0]
    assert texts[0] == texts[1] == texts[2]
