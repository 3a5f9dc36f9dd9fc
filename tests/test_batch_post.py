"""coopland post --batch MANIFEST (serial, --jobs, a real Dask cluster: the ``cluster`` fixture of
conftest.py) with bad jobs, the manifest's checks, and coopland report --batch."""
from __future__ import annotations

import csv
import json
import os
import re
import sys
import threading
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data"


def _cli(argv: list[str]) -> int:
    from tools.cli import build_parser

    a = build_parser().parse_args(argv)
    return a.func(a)


# ---- batch post-processing -----------------------------------------------------------------

def _pos_rows(path: Path) -> list[str]:
    return [ln for ln in path.read_text().splitlines() if not ln.startswith("%")]


def test_batch_post_on_the_cluster_with_bad_jobs_and_the_comparison_page(cluster, tmp_path):
    (tmp_path / "garbage.rtcm3").write_bytes(b"\x00\x01 not a GNSS log " * 100)
    man = tmp_path / "jobs.csv"
    man.write_text("# one job a line; relative paths are relative to this file\n"
                   "name,rover,base,mode,options,truth\n"
                   f"rtk,{DATA}/sample_rover.rtcm3,{DATA}/sample_base.rtcm3,kinematic,--ar fix-and-hold,"
                   f"{DATA}/sample_truth.pos\n"
                   f"garbage,garbage.rtcm3,{DATA}/sample_base.rtcm3,,,\n"
                   "missing,no-such-file.ubx,,single,,\n"
                   f"spp,{DATA}/sample_rover.rtcm3,,single,--elev-mask 12,\n")
    out = tmp_path / "out"
    assert _cli(["post", "--batch", str(man), "--cluster", cluster.address, "-o", str(out)]) == 1
    with open(out / "batch.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["name"] for r in rows] == ["rtk", "garbage", "missing", "spp"]           # manifest order
    st = {r["name"]: r for r in rows}
    assert st["rtk"]["status"] == "ok" and st["spp"]["status"] == "ok"
    assert st["garbage"]["status"] == "failed" and "garbage.rtcm3" in st["garbage"]["error"]
    assert st["missing"]["status"] == "failed" and "no-such-file.ubx" in st["missing"]["error"]
    assert int(st["rtk"]["epochs"]) == 120 and float(st["rtk"]["fix_rate"]) > 0.9
    assert float(st["rtk"]["rms_u_m"]) < 0.02 and st["rtk"]["truth"] == "given"
    assert float(st["spp"]["fix_rate"]) == 0.0 and int(st["spp"]["epochs"]) == 120
    summary = json.loads((out / "rtk" / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["report"]["epochs"] == 120
    assert any("120 epochs" in ln for ln in summary["log"])             # the run's own messages
    bad = json.loads((out / "garbage" / "summary.json").read_text())
    assert bad["status"] == "failed" and bad["error"] == st["garbage"]["error"]
    assert not (out / "garbage.pos").exists() and not list(out.glob(".*.part"))
    # the cluster's solution is the one `coopland post` gives on this machine
    one = tmp_path / "one.pos"
    assert _cli(["post", str(DATA / "sample_rover.rtcm3"), str(DATA / "sample_base.rtcm3"), "--ar",
                 "fix-and-hold", "--no-progress", "-o", str(one)]) == 0
    assert _pos_rows(out / "rtk.pos") == _pos_rows(one)

    assert _cli(["report", "--batch", str(out)]) == 0
    page = (out / "batch.html").read_text()
    assert page.count("data:image/png;base64,") == 3 and not re.search(r"src=['\"](?!data:)", page)
    for name in ("rtk", "garbage", "missing", "spp", "no-such-file.ubx"):
        assert name in page


def test_batch_with_local_processes_and_a_toml_manifest(tmp_path):
    sub = tmp_path / "m"
    sub.mkdir()
    man = sub / "jobs.toml"
    rel = os.path.relpath(DATA, sub)
    man.write_text(f'[defaults]\nmode = "kinematic"\noptions = {{elev_mask = 15}}\n\n'
                   f'[[job]]\nrover = "{rel}/sample_rover.rtcm3"\nbase = "{rel}/sample_base.rtcm3"\n'
                   f'truth = "{rel}/sample_truth.pos"\noptions = {{ar = "instantaneous", ratio = 2.5, max_age = 20}}\n\n'
                   f'[[job]]\nrover = "{rel}/sample_rover.rtcm3"\nmode = "single"\n')
    assert _cli(["post", "--batch", str(man), "--jobs", "2", "-o", str(tmp_path / "out")]) == 0
    with open(tmp_path / "out" / "batch.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    # default names from the rover file, made unique; the TOML tables became options
    assert [r["name"] for r in rows] == ["sample_rover", "sample_rover-2"]
    assert rows[0]["options"] == "--elev-mask 15 --ar instantaneous --ratio 2.5 --max-age 20"
    assert rows[0]["mode"] == "kinematic" and rows[1]["options"] == "--elev-mask 15"
    assert rows[1]["mode"] == "single" and all(r["status"] == "ok" for r in rows)
    head = (tmp_path / "out" / "sample_rover.pos").read_text()
    assert "instantaneous (ratio 2.5;" in head and "max age   : 20 s" in head


@pytest.mark.parametrize("text, match", [
    ("rover,colour\nx.ubx,red\n", "unknown: colour"),
    ("base\nx.ubx\n", "'rover'"),
    ("rover,options\nx.ubx,--ratio three\n", "line 2: argument --ratio: invalid float value"),
    ("rover,options\nx.ubx,-o elsewhere.pos\n", "line 2: options: -o is set by the batch"),
    ("rover,mode\nx.ubx,warp\n", "line 2: argument --mode: invalid choice"),
    ("name,rover\na,x.ubx\nA,y.ubx\n", "line 3: name 'A' already used at .* line 2"),
    ("name,rover\nbad/name,x.ubx\n", "name 'bad/name'"),
    ("rover,truth\nx.ubx,1 2\n", "truth '1 2'"),
    ("rover\n", "no jobs"),
    # coopland post's own option checks, before any job runs
    ("rover,mode,options\nx.ubx,single,--ar fix-and-hold\n", "line 2: --ar applies to the RTK modes"),
    ("rover,mode\nx.ubx,static\n", "line 2: --mode static needs a BASE log"),
    ("rover,base,options\nx.ubx,b.ubx,--ratio 0.5\n", "line 2: --ratio 0.5: "),
])
def test_manifest_errors_name_the_line_and_field(tmp_path, text, match):
    from tools.batch.manifest import read_manifest

    man = tmp_path / "jobs.csv"
    man.write_text(text)
    with pytest.raises(ValueError, match=match):
        read_manifest(man)


def test_batch_refuses_per_job_options_on_its_command_line(tmp_path):
    man = tmp_path / "jobs.csv"
    man.write_text(f"rover\n{DATA}/sample_rover.rtcm3\n")
    with pytest.raises(ValueError, match="manifest's options column.*--ratio"):
        _cli(["post", "--batch", str(man), "--ratio", "2", "-o", str(tmp_path / "o")])
    with pytest.raises(ValueError, match="no LOG/BASE"):
        _cli(["post", str(DATA / "sample_rover.rtcm3"), "--batch", str(man), "-o", str(tmp_path / "o")])
    with pytest.raises(ValueError, match="--batch MANIFEST only"):
        _cli(["post", str(DATA / "sample_rover.rtcm3"), "--jobs", "2", "-o", str(tmp_path / "o.pos")])


def _readme_block(after: str) -> str:
    """The indented code block that follows the README paragraph starting with ``after``."""
    text = (ROOT / "README.md").read_text()
    lines = text[text.index(after):].splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("    "))
    block = []
    for ln in lines[i:]:
        if ln.strip() and not ln.startswith("    "):
            break
        block.append(ln[4:])
    return "\n".join(block).strip()


def test_the_readme_manifests_are_valid(tmp_path):
    from tools.batch.manifest import read_manifest

    (tmp_path / "jobs.csv").write_text(_readme_block("belong to the batch, not to a job.") + "\n")
    jobs = read_manifest(tmp_path / "jobs.csv")
    assert [j.name for j in jobs] == ["sample", "str", "sept", "spp"]
    assert jobs[0].truth == (str(tmp_path / "data" / "sample_truth.pos"),)
    assert jobs[2].args.nav == [os.path.abspath(tmp_path / "../shared/data/cssrlib/SEPT078M.21P")]
    assert jobs[2].args.base_pos == [-3959400.631, 3385704.533, 3667523.111]
    (tmp_path / "jobs.toml").write_text(_readme_block("The same in TOML") + "\n")
    job, = read_manifest(tmp_path / "jobs.toml")
    assert job.mode == "kinematic" and job.options == "--max-age 20 --ar instantaneous --ratio 2.5"
    assert (job.args.max_age, job.args.ar, job.args.ratio) == (20.0, "instantaneous", 2.5)


def test_local_cluster_runs_a_batch(tmp_path, capsys):
    pytest.importorskip("distributed", reason="Dask is the optional extra: pip install -e \".[cluster]\"")
    man = tmp_path / "jobs.csv"
    man.write_text(f"name,rover,mode\nspp,{DATA}/sample_rover.rtcm3,single\n")
    assert _cli(["post", "--batch", str(man), "--cluster", "local:1", "-o", str(tmp_path / "out")]) == 0
    assert "cluster local (1 worker processes): 1 worker(s)" in capsys.readouterr().err
    row, = csv.DictReader(open(tmp_path / "out" / "batch.csv", newline=""))
    assert row["status"] == "ok" and int(row["epochs"]) == 120 and row["worker"].split(":")[1] != str(os.getpid())


def test_job_messages_are_captured_per_thread():
    """A Dask worker with several threads runs jobs side by side: each job's summary gets its own
    messages, and sys.stderr is the real one again afterwards."""
    from tools.batch.job import _capture_start, _capture_stop

    real, logs, go = sys.stderr, {}, threading.Barrier(2)

    def job(name):
        buf = _capture_start()
        go.wait(timeout=10)
        for i in range(50):
            print(f"{name} {i}", file=sys.stderr)
        go.wait(timeout=10)
        _capture_stop()
        logs[name] = buf.getvalue().splitlines()

    threads = [threading.Thread(target=job, args=(n,)) for n in ("a", "b")]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert logs == {n: [f"{n} {i}" for i in range(50)] for n in ("a", "b")}
    assert sys.stderr is real
