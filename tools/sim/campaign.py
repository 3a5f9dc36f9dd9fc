"""A Monte Carlo campaign that survives its machine: each landing is one task (run k of a
controller uses seed S*100003+k and nothing else), run here, in local processes or on a Dask
cluster (tools.tasks), and each outcome is appended to ``runs.jsonl`` in the output folder the
moment it arrives. An interrupted campaign resumes from that file; summary.json, runs.json and
index.html are built from it at the end.

``runs.jsonl`` (one JSON object a line, strict JSON):

* line 1, ``{"campaign": {...}}``: scenario, its parameter hash, GNSS mode, plant, base seed -
  what a resumed campaign must match;
* ``{"session": {...}}`` at the start of each session (start time, runner, code hash);
* one line per finished run: ``controller``, ``k``, ``seed``, ``ok``, ``session``, ``t_s`` (s
  since the session started), ``worker`` and ``result`` (every RunResult field; the traces of
  runs k < TRACE_RUNS, the ones the report draws, and the solver times of all) or ``error`` and
  ``traceback`` when the run raised. The last record of a (controller, k) counts; a failed run
  is run again on resume.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import math
import os
import socket
import sys
import time
import traceback
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tools.sim.engine import RunResult, Start
from tools.sim.montecarlo import run_seed
from tools import heap
from tools.tasks import Task, progress_bar, run_tasks

FORMAT = 1
TRACE_RUNS = 60          # = tools.landing_report.page.MAX_TRACES (not imported here: it loads matplotlib)
SOLVER_KEYS = ("solver_ms", "solver_cpu_ms")   # the trace summarize() reads from every run
MAX_FAILED_LISTED = 20


@dataclass(frozen=True)
class Campaign:
    """What every run of a campaign shares. ``sc``: the Scenario (quad-boat) or
    FixedWingScenario; ``plant``: the fixed-wing truth plant ("model"/"jsbsim"), None for the
    quad-boat."""

    scenario: str
    sc: object
    gnss: str
    seed: int
    plant: str | None = None

    @property
    def token(self) -> str:
        """Hash of everything that decides a run's outcome besides its controller and seed."""
        return hashlib.sha1(repr((self.sc, self.gnss, self.plant)).encode()).hexdigest()[:12]

    def header(self) -> dict:
        return {"format": FORMAT, "scenario": self.scenario, "scenario_hash": self.token, "gnss": self.gnss,
                "plant": self.plant, "seed": self.seed}


@dataclass
class Outcome:
    """The campaign as runs.jsonl holds it at the end: per controller the results in run order
    (k), the failed runs (records with k, seed, error), the wall time its runs took over all
    sessions (s), and how many runs came from earlier sessions."""

    results: dict = field(default_factory=dict)
    failed: dict = field(default_factory=dict)
    wall_s: dict = field(default_factory=dict)
    reused: dict = field(default_factory=dict)


# ---- one run: the task -------------------------------------------------------------------

def landing_task(camp: Campaign, controller: str, k: int, keep_trace: bool) -> dict:
    """Run k of ``controller``: its runs.jsonl record. Never raises: an exception of the run is
    the record's ``error`` (the same seed would raise again, so the cluster must not retry it)."""
    seed = run_seed(camp.seed, k)
    rec = {"controller": controller, "k": k, "seed": seed, "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        if camp.plant is None:
            from tools.sim.engine import run_landing
            r = run_landing(camp.sc, controller, seed=seed, gnss=camp.gnss, record=True)
        else:
            from tools.sim.fixedwing.engine import run_fixedwing_landing
            r = run_fixedwing_landing(camp.sc, controller, seed=seed, plant=camp.plant, record=True)
    except Exception as exc:  # noqa: BLE001 - one bad run is reported, the campaign goes on
        rec.update(ok=False, error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc(limit=10))
        return rec
    if not keep_trace:
        # solver times are timings: 1 us is far below their run-to-run spread
        r = dataclasses.replace(r, trace={k_: np.round(r.trace[k_], 3) for k_ in SOLVER_KEYS if k_ in r.trace})
    rec.update(ok=True, result=encode(r))
    return rec


def untimed(rec: dict) -> dict:
    """A run record of runs.jsonl without what is a measured time (the run's wall and CPU time, its
    solver times): the rest is the same bit for bit wherever and whenever the run ran."""
    out = {k: rec.get(k) for k in ("controller", "k", "seed", "ok", "error")}
    if rec.get("ok"):
        res = {k: v for k, v in rec["result"].items() if k not in ("wall_time", "cpu_time")}
        res["trace"] = {k: v for k, v in res.get("trace", {}).items() if k not in SOLVER_KEYS}
        out["result"] = res
    return out


def encode(x):
    """JSON-ready copy of a RunResult (or any of its fields), exact: floats keep every digit,
    non-finite ones become {"__float__": "inf"}, arrays {"__array__": dtype, "shape": [...],
    "data": [...]}."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: encode(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, np.ndarray):   # the shape too: an empty (0, 3) array has no rows to tell it
        return {"__array__": x.dtype.str, "shape": list(x.shape), "data": [encode(v) for v in x.tolist()]}
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else {"__float__": repr(float(x))}
    if isinstance(x, dict):
        return {str(k): encode(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [encode(v) for v in x]
    return x


def _decode(x):
    if isinstance(x, dict):
        if set(x) == {"__float__"}:
            return float(x["__float__"])
        if set(x) in ({"__array__", "data"}, {"__array__", "shape", "data"}):
            a = np.array([_decode(v) for v in x["data"]], dtype=np.dtype(x["__array__"]))
            return a.reshape(x["shape"]) if "shape" in x else a
        return {k: _decode(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_decode(v) for v in x]
    return x


def decode(d: dict, cls=RunResult) -> RunResult:
    """The RunResult (or subclass ``cls``) that :func:`encode` wrote."""
    kw = {f.name: _decode(d[f.name]) for f in dataclasses.fields(cls) if f.name in d}
    kw["start"] = Start(**kw["start"])
    if kw.get("violation_at") is not None:
        kw["violation_at"] = tuple(kw["violation_at"])
    return cls(**kw)


# ---- runs.jsonl ------------------------------------------------------------------------------

class RunLog:
    """The campaign's runs.jsonl: checked against the campaign, read, and appended to."""

    def __init__(self, path: Path, camp: Campaign, resume: bool):
        self.path, self.camp = Path(path), camp
        self.records: list[dict] = []
        self.sessions: list[dict] = []
        self.notes: list[str] = []
        self._fh = None
        if self.path.exists() and resume:
            self._load()
        elif self.path.exists():
            n = len(_records(self.path))
            if n:
                raise ValueError(f"{self.path} already holds {n} run(s) of a campaign: add --resume to continue "
                                 "it, or choose another output folder (or delete the file) to start over")
        elif resume:
            self.notes.append(f"{self.path}: no campaign to resume, starting one")
        if not self.sessions and not self.records:
            self.path.write_text(json.dumps({"campaign": camp.header()}) + "\n", encoding="utf-8")

    def _load(self) -> None:
        raw = self.path.read_bytes()
        keep = raw.rfind(b"\n") + 1            # through the last newline
        tail = raw[keep:]
        if tail.strip():
            try:
                json.loads(tail)
                keep = len(raw)                  # a whole record, only its newline missing
            except ValueError:
                self.notes.append(f"{self.path}: an incomplete last line ({len(tail)} bytes, an interrupted "
                                  "write) was dropped")
        for i, line in enumerate(raw[:keep].splitlines(), 1):
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except ValueError as exc:
                raise ValueError(f"{self.path} line {i}: not a JSON record ({exc}); repair or delete the line") \
                    from None
            if i == 1:
                self._check_header(obj)
            elif _is_record(obj):
                self.records.append(obj)
            elif isinstance(obj, dict) and isinstance(obj.get("session"), dict):
                self.sessions.append(obj["session"])
            else:
                raise ValueError(f"{self.path} line {i}: neither a session nor a run record")
        if keep < len(raw) or not raw[:keep].endswith(b"\n"):
            with open(self.path, "r+b") as f:    # appends must start on a fresh line
                f.truncate(keep)
                if keep and not raw[:keep].endswith(b"\n"):
                    f.seek(0, 2)
                    f.write(b"\n")

    def _check_header(self, obj) -> None:
        have = obj.get("campaign") if isinstance(obj, dict) else None
        if not isinstance(have, dict):
            raise ValueError(f"{self.path} line 1: not a coopland campaign header")
        want = self.camp.header()
        diff = [f"{k} {have.get(k)!r} (now {v!r})" for k, v in want.items() if have.get(k) != v]
        if diff:
            raise ValueError(f"{self.path}: cannot resume, the campaign there differs: {'; '.join(diff)}; "
                             "use the same --scenario/--gnss/--plant/--seed or another output folder")

    def done(self, controller: str) -> set[int]:
        last = {}
        for r in self.records:
            if r["controller"] == controller:
                last[r["k"]] = r["ok"]
        return {k for k, ok in last.items() if ok}

    def begin_session(self, runner: str) -> int:
        from tools.cluster import code_fingerprint

        code = code_fingerprint()
        if any(s.get("code") != code for s in self.sessions):
            self.notes.append("warning: the coopland source changed since an earlier session of this campaign: "
                              "its runs may differ from those of this session")
        n = len(self.sessions) + 1
        info = {"n": n, "started": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                "runner": runner, "code": code, "host": socket.gethostname()}
        self.sessions.append(info)
        self._fh = open(self.path, "a", encoding="utf-8")
        self._write({"session": info})
        self._n, self._t0 = n, time.perf_counter()
        return n

    def append(self, rec: dict) -> None:
        rec = dict(rec, session=self._n, t_s=round(time.perf_counter() - self._t0, 3))
        self.records.append(rec)
        self._write(rec)

    def _write(self, obj) -> None:
        self._fh.write(json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n")
        self._fh.flush()

    def close(self) -> None:
        if getattr(self, "_fh", None):
            self._fh.close()
            self._fh = None


def _is_record(obj) -> bool:
    return isinstance(obj, dict) and "controller" in obj and "k" in obj


def _records(path: Path) -> list[dict]:
    out = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        try:
            obj = json.loads(line)
        except ValueError:
            continue                            # a torn last line; RunLog reports it on resume
        if _is_record(obj):
            out.append(obj)
    return out


def read_outcome(path: Path, controllers: list[str], runs: int, cls=RunResult) -> Outcome:
    """The campaign in ``path`` (runs.jsonl) for ``controllers``, runs k < ``runs`` (the last
    record of each run counts)."""
    last = {(r["controller"], r["k"]): r for r in _records(path)}
    out = Outcome()
    for c in controllers:
        recs = [last[(c, k)] for k in range(runs) if (c, k) in last]
        out.results[c] = [decode(r["result"], cls) for r in recs if r["ok"]]
        out.failed[c] = [{"k": r["k"], "seed": r["seed"], "error": r["error"]} for r in recs if not r["ok"]]
        out.wall_s[c] = _wall(recs)
    return out


def _wall(recs: list[dict]) -> float:
    """Wall time the runs took, summed over sessions: in each, from the first run's start (its
    end minus its own wall time) to the last run's end."""
    spans = {}
    for r in recs:
        w = r["result"]["wall_time"] if r["ok"] else 0.0
        lo, hi = spans.get(r["session"], (math.inf, -math.inf))
        spans[r["session"]] = (min(lo, r["t_s"] - w), max(hi, r["t_s"]))
    return float(sum(max(hi - max(lo, 0.0), 0.0) for lo, hi in spans.values()))


# ---- the campaign --------------------------------------------------------------------------

def run_campaign(camp: Campaign, controllers: list[str], runs: int, out_dir, *, resume: bool = False,
                 jobs: int = 1, cluster: str | None = None, progress: bool | None = None, log=None) -> Outcome:
    """Run the missing runs k < ``runs`` of each controller (all of them unless ``resume``),
    streaming each to out_dir/runs.jsonl, and return the campaign read back from that file.
    ``cluster``: a --cluster address (tools.cluster), else ``jobs`` local processes. ``progress``:
    a bar per controller (None: when stderr is a terminal)."""
    say = log or (lambda m: print(m, file=sys.stderr))
    cls = RunResult
    if camp.plant is not None:
        from tools.sim.fixedwing.engine import FwRunResult as cls
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    store = RunLog(Path(out_dir) / "runs.jsonl", camp, resume)
    try:
        with ExitStack() as stack:
            client = None
            if cluster:
                from tools.cluster import dask_client
                client = stack.enter_context(dask_client(cluster, log=say))
            store.begin_session(f"cluster {cluster}" if cluster else f"jobs {jobs}")
            stack.callback(store.close)
            for n in store.notes:
                say(n)
            for c in controllers:
                todo = [k for k in range(runs) if k not in store.done(c)]
                if resume:
                    say(f"{camp.scenario} {c}: {runs - len(todo)} of {runs} runs already in {store.path.name}, "
                        f"{len(todo)} to run")
                _run_controller(store, camp, c, todo, runs, jobs, client, progress)
    except KeyboardInterrupt:
        say(f"interrupted: {store.path} holds {len(store.records)} finished run(s); the same command with "
            "--resume continues the campaign")
        raise
    return read_outcome(store.path, controllers, runs, cls)


def _run_controller(store: RunLog, camp: Campaign, c: str, todo: list[int], runs: int, jobs: int, client,
                    progress) -> None:
    """Runs ``todo`` of controller ``c``, each appended to ``store`` as it finishes."""
    keys = {f"coopland-landing-{c}-{run_seed(camp.seed, k)}-{camp.token}": k for k in todo}
    tasks = [Task(key, landing_task, (camp, c, k, k < TRACE_RUNS)) for key, k in keys.items()]
    bar = progress_bar(runs, f"{camp.scenario} {c}", "run", initial=runs - len(todo), show=progress)
    counts = {"failed": 0, "landed": 0}
    # Runs in this process: once the first has loaded what landings need, that heap is frozen
    # out of the collector's view, as a worker's is (tools.tasks): unfrozen, every full
    # collection traversed it all again
    in_process = client is None and (jobs == 1 or len(tasks) <= 1)
    froze = False
    try:
        for done in run_tasks(tasks, jobs, client):
            if in_process and not froze:
                heap.freeze(collect_first=True)
                froze = True
            rec = done.value
            if done.error is not None:   # the task itself was lost (its workers kept dying)
                k = keys[done.key]
                rec = {"controller": c, "k": k, "seed": run_seed(camp.seed, k), "ok": False, "error": done.error,
                       "worker": None}
            store.append(rec)
            counts["failed"] += not rec["ok"]
            counts["landed"] += bool(rec["ok"] and rec["result"]["landed"])
            if bar is not None:
                bar.update(1)
                bar.set_postfix(counts)
    finally:
        if froze:
            heap.unfreeze()
        if bar is not None:
            bar.close()


def campaign_options(args) -> dict:
    """run_campaign's keyword arguments from the ``coopland sim`` command line."""
    return dict(resume=getattr(args, "resume", False), jobs=args.jobs, cluster=getattr(args, "cluster", None))


def summaries(outcome: Outcome, summarize_fn, **extra) -> dict:
    """summary.json: summarize_fn(results, wall_s) per controller plus ``extra`` and the failed runs."""
    out = {}
    for c, res in outcome.results.items():
        s = summarize_fn(res, outcome.wall_s[c])
        s.update(extra)
        s["runs_failed"] = len(outcome.failed[c])
        if outcome.failed[c]:
            s["failed_runs"] = outcome.failed[c][:MAX_FAILED_LISTED]
        out[c] = s
    return out


def write_runs(out_dir, outcome: Outcome, summary: dict, record_fn) -> None:
    """summary.json and runs.json (one record per run, in run order)."""
    out = Path(out_dir)
    (out / "summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    (out / "runs.json").write_text(json.dumps({n: [record_fn(r) for r in rs] for n, rs in outcome.results.items()},
                                              indent=0), encoding="utf-8")


def failed_note(outcome: Outcome) -> str | None:
    """One line about failed runs (None if there are none)."""
    bad = [(c, f) for c, fs in outcome.failed.items() for f in fs]
    if not bad:
        return None
    c, f = bad[0]
    return (f"{len(bad)} run(s) failed (first: {c} run {f['k']}, seed {f['seed']}: {f['error']}); they are listed "
            "in summary.json and runs.jsonl and run again with --resume")
