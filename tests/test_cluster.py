"""Monte Carlo campaigns beyond one process: runs.jsonl streaming and --resume, a real Dask
cluster (scheduler and two workers as separate processes on loopback, the ``cluster`` fixture of
conftest.py) that loses a worker mid-campaign, the fixed-wing campaign. Batch post-processing:
test_batch_post.py."""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tools.sim.campaign import Campaign, RunLog, decode, encode, read_outcome, run_campaign, untimed
from tools.sim.montecarlo import run_record
from tools.sim.scenarios import get_scenario

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data"
RUNS, SEED = 6, 4


def _cli(argv: list[str]) -> int:
    from tools.cli import build_parser

    a = build_parser().parse_args(argv)
    return a.func(a)


def _records(path: Path) -> list[dict]:
    # read while the campaign appends: a last line without its newline is still being written
    lines = path.read_text().split("\n")[:-1]
    return [r for r in map(json.loads, lines) if "controller" in r]


def _runs_json(out: Path) -> list[dict]:
    return json.loads((out / "runs.json").read_text())["mpc"]


def _untimed_runs(out: Path) -> list[dict]:
    return sorted((untimed(r) for r in _records(out / "runs.jsonl")), key=lambda r: r["k"])


def _figures(out: Path) -> int:
    return (out / "index.html").read_text().count("data:image/png;base64,")


def _as_json(results) -> list[dict]:
    """run_record of each result as runs.json holds it (tuples become lists)."""
    return json.loads(json.dumps([run_record(r) for r in results]))


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """The reference: `coopland sim --runs 6 --seed 4` in this process, one run after the other."""
    out = tmp_path_factory.mktemp("serial")
    assert _cli(["sim", "--runs", str(RUNS), "--seed", str(SEED), "-o", str(out)]) == 0
    return out


# ---- runs.jsonl ------------------------------------------------------------------------------

def test_a_run_survives_runs_jsonl_bit_for_bit(serial):
    from tools.sim.engine import run_landing

    rec = _records(serial / "runs.jsonl")[0]
    r = run_landing(get_scenario("quad-boat"), "mpc", seed=rec["seed"])
    back = decode(json.loads(json.dumps(encode(r), allow_nan=False)))
    assert run_record(back) == run_record(r)
    for k in ("t", "dx", "dy", "h_rel", "mode", "horizon", "rel_sigma"):
        assert back.trace[k].dtype == r.trace[k].dtype and back.trace[k].tolist() == r.trace[k].tolist()
    assert back.violation == r.violation and back.min_margin == r.min_margin   # -inf / inf included
    # the serial campaign's own records are those of the direct runs
    assert run_record(decode(rec["result"])) == run_record(r)


def test_resume_after_an_interrupted_campaign(serial, tmp_path):
    out = tmp_path / "camp"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "tools.cli", "sim", "--runs", str(RUNS), "--seed", str(SEED),
                          "-o", str(out)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and p.poll() is None:
            if (out / "runs.jsonl").exists() and len(_records(out / "runs.jsonl")) >= 2:
                break
            time.sleep(0.2)
        assert p.poll() is None, "the campaign ended before it could be interrupted"
    finally:
        os.killpg(p.pid, signal.SIGKILL)     # a hard stop: power cut, OOM killer, scancel
        p.wait(timeout=30)
    first = _records(out / "runs.jsonl")
    assert 2 <= len(first) < RUNS
    with open(out / "runs.jsonl", "a") as f:  # and the write it was in the middle of
        f.write('{"controller":"mpc","k":5,"seed":4000')

    with pytest.raises(ValueError, match="already holds .* --resume"):
        _cli(["sim", "--runs", str(RUNS), "--seed", str(SEED), "-o", str(out)])
    with pytest.raises(ValueError, match="seed 4 .*now 5"):
        _cli(["sim", "--runs", str(RUNS), "--seed", "5", "--resume", "-o", str(out)])

    assert _cli(["sim", "--runs", str(RUNS), "--seed", str(SEED), "--resume", "-o", str(out)]) == 0
    recs = _records(out / "runs.jsonl")
    assert [r["k"] for r in recs[:len(first)]] == [r["k"] for r in first]
    assert sorted(r["k"] for r in recs) == list(range(RUNS))          # each run once: none rerun
    assert {r["session"] for r in recs[len(first):]} == {2}
    assert _runs_json(out) == _runs_json(serial)
    s = json.loads((out / "summary.json").read_text())["mpc"]
    assert s["runs"] == RUNS and s["runs_failed"] == 0
    # a complete campaign resumes to itself without running anything
    assert _cli(["sim", "--runs", str(RUNS), "--seed", str(SEED), "--resume", "-o", str(out)]) == 0
    assert len(_records(out / "runs.jsonl")) == RUNS


def test_a_failing_run_is_recorded_the_campaign_goes_on_and_resume_reruns_it(serial, tmp_path, monkeypatch,
                                                                             capsys):
    import tools.sim.engine as engine

    done = {r["seed"]: decode(r["result"]) for r in _records(serial / "runs.jsonl")}
    broken = sorted(done)[2]

    def fake(sc, controller, seed, gnss, record):   # the serial runs, one of them broken
        if seed == broken:
            raise FloatingPointError("solver blew up")
        return done[seed]

    monkeypatch.setattr(engine, "run_landing", fake)
    camp = Campaign("quad-boat", get_scenario("quad-boat"), "model", SEED)
    out = run_campaign(camp, ["mpc"], RUNS, tmp_path, progress=True)
    bar = capsys.readouterr().err.split("\r")[-1]       # the bar's last refresh: done, failed, rate
    assert re.search(rf"quad-boat mpc: 100%.* {RUNS}/{RUNS} \[.*run/s, failed=1, landed=\d+\]", bar), bar
    assert len(out.results["mpc"]) == RUNS - 1
    assert out.failed["mpc"] == [{"k": 2, "seed": broken, "error": "FloatingPointError: solver blew up"}]
    assert _cli(["sim", "--runs", str(RUNS), "--seed", str(SEED), "--resume", "-o", str(tmp_path)]) == 1
    monkeypatch.setattr(engine, "run_landing", lambda sc, controller, seed, gnss, record: done[seed])
    out = run_campaign(camp, ["mpc"], RUNS, tmp_path, resume=True, progress=False)
    assert not out.failed["mpc"] and [r.seed for r in out.results["mpc"]] == sorted(done)
    assert _as_json(out.results["mpc"]) == _runs_json(serial)


def test_runs_jsonl_problems_are_named(tmp_path):
    camp = Campaign("quad-boat", get_scenario("quad-boat"), "model", SEED)
    log = tmp_path / "runs.jsonl"
    log.write_text('{"campaign": ' + json.dumps(camp.header()) + '}\nnot json\n')
    with pytest.raises(ValueError, match="runs.jsonl line 2: not a JSON record"):
        RunLog(log, camp, resume=True)
    log.write_text('{"something": 1}\n')
    with pytest.raises(ValueError, match="line 1: not a coopland campaign header"):
        RunLog(log, camp, resume=True)
    other = Campaign("quad-boat-commloss", get_scenario("quad-boat-commloss"), "model", SEED)
    log.write_text(json.dumps({"campaign": other.header()}) + "\n")
    with pytest.raises(ValueError, match="scenario 'quad-boat-commloss' .now 'quad-boat'"):
        RunLog(log, camp, resume=True)
    assert read_outcome(log, ["mpc"], 3).results == {"mpc": []}


# ---- the cluster -------------------------------------------------------------------------------

def test_cluster_without_dask_is_a_one_line_error(monkeypatch, tmp_path, capsys):
    from tools.cli import main

    monkeypatch.setitem(sys.modules, "distributed", None)     # as if not installed
    assert main(["sim", "--runs", "2", "--cluster", "local:2", "-o", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'pip install -e ".[cluster]"' in err
    assert main(["post", "--batch", str(tmp_path / "m.csv"), "--cluster", "local", "-o", str(tmp_path)]) == 2
    assert "pip install" in capsys.readouterr().err


def test_the_commands_do_not_import_dask():
    code = ("import sys, tools.cli; tools.cli.build_parser(); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert r.returncode == 0 and r.stdout.strip() == "[]", r.stderr


def test_run_k_is_not_a_campaign(tmp_path):
    for extra in (["--cluster", "local:1"], ["--resume"]):
        with pytest.raises(ValueError, match="--run K reruns one run in this process"):
            _cli(["sim", "--run", "2", *extra, "-o", str(tmp_path)])


def test_cluster_addresses():
    from tools.cluster import parse_cluster

    assert parse_cluster("local:3") == ("local", 3)
    assert parse_cluster("local")[0] == "local"
    assert parse_cluster("10.0.0.5:8786") == ("remote", "tcp://10.0.0.5:8786")
    assert parse_cluster("tcp://sched:8786") == ("remote", "tcp://sched:8786")
    for bad in ("local:0", "local:x", "sched", "http://sched:8786"):
        with pytest.raises(ValueError, match="--cluster"):
            parse_cluster(bad)


def test_no_scheduler_is_a_clear_error(tmp_path, monkeypatch):
    pytest.importorskip("distributed", reason="Dask is the optional extra: pip install -e \".[cluster]\"")
    from dask_helpers import free_port

    import tools.cluster
    monkeypatch.setattr(tools.cluster, "CONNECT_TIMEOUT_S", 2.0)

    with pytest.raises(ValueError, match="no Dask scheduler answered .* dask scheduler"):
        _cli(["sim", "--runs", "1", "--cluster", f"127.0.0.1:{free_port()}", "-o", str(tmp_path)])


def _profiling(client) -> dict:
    import dask

    from tools.cluster import PROFILER_KEY
    return client.run(lambda: dask.config.get(PROFILER_KEY, True))


def _quiet(client) -> dict:
    """Each worker's settings of the wakes tools.cluster.QUIET_WORKER makes rarer."""
    import dask

    from tools.cluster import QUIET_WORKER
    return client.run(lambda: {k: dask.config.get(k) for k in QUIET_WORKER})


def test_local_cluster_workers_run_without_dasks_profiler():
    pytest.importorskip("distributed", reason="Dask is the optional extra: pip install -e \".[cluster]\"")
    from tools.cluster import QUIET_WORKER, dask_client

    msgs = []
    with dask_client("local:1", log=msgs.append) as c:
        assert list(_profiling(c).values()) == [False]
        assert list(_quiet(c).values()) == [QUIET_WORKER]
    assert not [m for m in msgs if "profiler" in m]


def test_the_readmes_worker_command_line_sets_the_quiet_worker_settings(cluster):
    """The README's `dask worker` line (tests/dask_helpers: its environment) gives the workers
    every setting of QUIET_WORKER, not only the profiler's."""
    distributed = pytest.importorskip("distributed")
    from tools.cluster import QUIET_WORKER, WORKER_ENV

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    assert all(kv in readme for kv in WORKER_ENV.split()), WORKER_ENV
    with distributed.Client(cluster.address) as c:
        assert set(map(lambda d: tuple(sorted(d.items())), _quiet(c).values())) == {tuple(sorted(QUIET_WORKER.items()))}


def test_workers_with_dasks_profiler_are_named_with_the_fix(cluster):
    distributed = pytest.importorskip("distributed")
    from tools.cluster import PROFILER_ENV, dask_client

    with distributed.Client(cluster.address) as c:      # the README's command line: profiler off
        assert set(_profiling(c).values()) == {False}
    msgs = []
    with dask_client(cluster.address, log=msgs.append):
        pass
    assert not [m for m in msgs if "profiler" in m]
    # an in-process worker has this process's Dask settings: the default, profiler on
    with distributed.LocalCluster(n_workers=1, processes=False, protocol="tcp", host="127.0.0.1",
                                  dashboard_address="127.0.0.1:0") as lc:
        msgs = []
        with dask_client(lc.scheduler_address, log=msgs.append):
            pass
    warn = [m for m in msgs if "profiler" in m]
    assert len(warn) == 1 and "1 worker(s)" in warn[0] and PROFILER_ENV in warn[0], msgs


def test_results_come_in_on_the_submitting_clients_loop_not_the_callers(cluster):
    """A caller inside its own ``with Client(...)`` block (a notebook, benchmarks/cluster.py
    recording the task stream) makes that client the current one. The results of run_tasks must
    still be seen on the loop of the client that submitted them: here the caller's loop is held
    busy for the whole test, and every result must come in while it is. (Waited for on the
    caller's loop, they came only when that loop next woke: in 1 s bursts on an idle one.)"""
    distributed = pytest.importorskip("distributed")
    from tools.cluster import dask_client
    from tools.tasks import Task, run_tasks

    release, unblocked = threading.Event(), threading.Event()

    def hold():   # the caller's loop, blocked (at most 60 s: then the results come, too late)
        release.wait(60)
        unblocked.set()

    with distributed.Client(cluster.address) as outer:
        outer.loop.add_callback(hold)
        try:
            with dask_client(cluster.address, log=lambda m: None) as c:
                assert c.loop is not outer.loop
                done = list(run_tasks([Task(f"loop-test-{i}", abs, (-i,)) for i in range(6)], client=c))
            blocked_throughout = not unblocked.is_set()
        finally:
            release.set()
    assert blocked_throughout, "the results waited for the caller's client's loop"
    assert sorted(d.value for d in done) == list(range(6)), [d.error for d in done]


def _heap_frozen_after_a_landings_collector(_):
    import gc

    from tools.sim.idle_gc import collection_between_samples

    with collection_between_samples() as c:
        c.collect()
    return gc.get_freeze_count()


def test_a_worker_keeps_its_heap_frozen_after_its_first_task(cluster):
    """tools.tasks freezes a Dask worker's heap after its first task (its full collections
    traversed it all, ~125 ms every few landings); a landing's collector must not give it back."""
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])   # the workers cannot import tests/
    try:
        _heap_rounds(cluster)
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def _heap_rounds(cluster) -> None:
    from distributed import Client

    from tools.tasks import Task, run_tasks

    with Client(cluster.address) as c:
        workers = list(c.scheduler_info()["workers"])
        rounds = [list(run_tasks([Task(f"heap-{r}-{i}", _heap_frozen_after_a_landings_collector, (i,))
                                  for i in range(4)], client=c)) for r in range(2)]
        frozen_now = c.run(lambda: __import__("gc").get_freeze_count(), workers=workers)
    assert all(d.error is None for rd in rounds for d in rd), [d.error for rd in rounds for d in rd][:2]
    assert all(d.value > 0 for d in rounds[1]), [d.value for d in rounds[1]]
    assert all(n > 0 for n in frozen_now.values()), frozen_now


def test_the_scheduler_runs_a_campaign_without_importing_the_simulator(serial, cluster, tmp_path):
    """Tasks reach the scheduler as opaque blobs: it unpickles every graph, and a Campaign in the
    graph made it import the simulator and scipy before the first landing started (1 s)."""
    distributed = pytest.importorskip("distributed")
    camp = Campaign("quad-boat", get_scenario("quad-boat"), "model", SEED)
    out = run_campaign(camp, ["mpc"], 2, tmp_path, cluster=cluster.address, progress=False, log=lambda m: None)
    assert len(out.results["mpc"]) == 2
    with distributed.Client(cluster.address) as c:
        loaded = c.run_on_scheduler(lambda: sorted(m for m in sys.modules if m.startswith(("tools.sim", "scipy"))))
    assert loaded == [], loaded[:5]


def test_cluster_campaign_loses_a_worker_and_still_gives_every_serial_run_once(serial, cluster, tmp_path):
    camp = Campaign("quad-boat", get_scenario("quad-boat"), "model", SEED)
    victim = cluster.worker_pids(1)
    result, failure = {}, []

    def campaign():
        try:
            result["out"] = run_campaign(camp, ["mpc"], RUNS, tmp_path, cluster=cluster.address, progress=False,
                                         log=lambda m: None)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the test thread
            failure.append(exc)

    th = threading.Thread(target=campaign, daemon=True)
    th.start()
    log = tmp_path / "runs.jsonl"
    held = None
    deadline = time.monotonic() + 400
    while th.is_alive() and time.monotonic() < deadline:
        recs = _records(log) if log.exists() else []
        # right after the victim hands in a run it holds the next one: kill it mid-run
        if any(int(r["worker"].rsplit(":", 1)[1]) in victim for r in recs):
            held = cluster.processing(1)
            cluster.kill_worker(1)
            break
        time.sleep(0.05)
    th.join(timeout=600)
    try:
        assert not failure, failure
        assert held, "the victim worker held no run when it was killed: nothing was retried"
        recs = _records(log)
        assert sorted(r["k"] for r in recs) == list(range(RUNS)) and all(r["ok"] for r in recs)
        lost = {int(key.split("-")[3]) - SEED * 100003 for key in held}
        assert lost <= {r["k"] for r in recs}          # the lost run was done again elsewhere
        assert _as_json(result["out"].results["mpc"]) == _runs_json(serial)
        assert _untimed_runs(tmp_path) == _untimed_runs(serial)       # every field, every trace sample
    finally:
        cluster.add_worker()          # two workers again for the next test


def test_cluster_sim_command_gives_the_serial_runs(serial, cluster, tmp_path):
    assert _cli(["sim", "--runs", str(RUNS), "--seed", str(SEED), "--cluster", cluster.address,
                 "-o", str(tmp_path)]) == 0
    assert _runs_json(tmp_path) == _runs_json(serial)
    assert _untimed_runs(tmp_path) == _untimed_runs(serial)
    s = json.loads((tmp_path / "summary.json").read_text())["mpc"]
    assert s["cluster"] == cluster.address and s["runs"] == RUNS
    workers = {r["worker"] for r in _records(tmp_path / "runs.jsonl")}
    assert len(workers) == 2                       # both workers took runs
    assert _figures(tmp_path) == _figures(serial) > 0            # the page of the same runs


# ---- the fixed-wing campaign ---------------------------------------------------------------------

FW_CAMPAIGN = ["sim", "--scenario", "fixedwing-car", "--plant", "model", "--runs", "3", "--seed", "2"]


@pytest.fixture(scope="module")
def fw_serial(tmp_path_factory):
    """`coopland sim --scenario fixedwing-car --plant model --runs 3 --seed 2`, one run after the other."""
    out = tmp_path_factory.mktemp("fw-serial")
    assert _cli(FW_CAMPAIGN + ["-o", str(out)]) == 0
    return out


def test_fixedwing_campaign_is_the_direct_runs_and_resumes(fw_serial, tmp_path):
    from tools.sim.fixedwing.engine import FwRunResult, run_fixedwing_landing
    from tools.sim.fixedwing.montecarlo import fw_run_record
    from tools.sim.fixedwing.scenario import FIXEDWING_SCENARIOS

    lines = (fw_serial / "runs.jsonl").read_text().splitlines()
    head = json.loads(lines[0])["campaign"]
    assert (head["scenario"], head["plant"], head["seed"]) == ("fixedwing-car", "model", 2)
    recs = _records(fw_serial / "runs.jsonl")
    assert sorted(r["k"] for r in recs) == [0, 1, 2] and all(r["ok"] for r in recs)
    # a record is the FwRunResult of the same seed run directly, every field and trace sample
    rec = recs[1]
    r = run_fixedwing_landing(FIXEDWING_SCENARIOS["fixedwing-car"], "mpc", seed=rec["seed"], plant="model")
    back = decode(rec["result"], FwRunResult)
    assert isinstance(back, FwRunResult) and back.plant == "model"
    assert json.dumps(fw_run_record(back)) == json.dumps(fw_run_record(r))
    assert (back.touchdown_gamma, back.runway_used_m, back.crashed) == (r.touchdown_gamma, r.runway_used_m, r.crashed)
    assert set(back.trace) == set(r.trace)
    for k in set(r.trace) - {"solver_ms", "solver_cpu_ms"}:
        assert back.trace[k].dtype == r.trace[k].dtype and back.trace[k].tolist() == r.trace[k].tolist(), k
    assert untimed(dict(rec, result=encode(r))) == untimed(rec)

    # another plant is another campaign
    camp = Campaign("fixedwing-car", FIXEDWING_SCENARIOS["fixedwing-car"], "model", 2, plant="jsbsim")
    with pytest.raises(ValueError, match="plant 'model' .now 'jsbsim'"):
        RunLog(fw_serial / "runs.jsonl", camp, resume=True)
    # stopped after its first run: the resumed campaign runs the other two, and is the serial one
    out = tmp_path / "camp"
    out.mkdir()
    (out / "runs.jsonl").write_text("\n".join(lines[:3]) + "\n")      # header, session, first run
    assert _cli(FW_CAMPAIGN + ["--resume", "-o", str(out)]) == 0
    again = _records(out / "runs.jsonl")
    assert [r["k"] for r in again][0] == recs[0]["k"] and sorted(r["k"] for r in again) == [0, 1, 2]
    assert _untimed_runs(out) == _untimed_runs(fw_serial)
    assert json.loads((out / "runs.json").read_text()) == json.loads((fw_serial / "runs.json").read_text())
    s = json.loads((out / "summary.json").read_text())["mpc"]
    assert s["runs"] == 3 and s["runs_failed"] == 0 and s["plant"] == ["model"]
    assert _figures(out) == _figures(fw_serial) > 0


def test_cluster_fixedwing_campaign_gives_the_serial_runs(fw_serial, cluster, tmp_path):
    assert _cli(FW_CAMPAIGN + ["--cluster", cluster.address, "-o", str(tmp_path)]) == 0
    assert _untimed_runs(tmp_path) == _untimed_runs(fw_serial)
    assert json.loads((tmp_path / "runs.json").read_text()) == json.loads((fw_serial / "runs.json").read_text())
    s = json.loads((tmp_path / "summary.json").read_text())["mpc"]
    assert s["cluster"] == cluster.address and s["runs"] == 3
    alive = set().union(*(cluster.worker_pids(i) for i, w in enumerate(cluster.workers) if w.poll() is None))
    assert {int(r["worker"].rsplit(":", 1)[1]) for r in _records(tmp_path / "runs.jsonl")} <= alive
