"""``coopland post --batch MANIFEST [--cluster ADDRESS | --jobs J] -o DIR``: every job of the
manifest (tools.batch.manifest) is one task (tools.tasks) run here, in local processes or on a
Dask cluster; DIR gets NAME.pos and NAME/summary.json per job and batch.csv, one row per job in
manifest order (rows are appended as jobs finish, then sorted at the end)."""
from __future__ import annotations

import csv
import os
import sys
import uuid
from contextlib import ExitStack
from pathlib import Path

from tools.cluster import add_cluster_arg, require_dask

_OURS = {"batch", "cluster", "jobs", "output", "func", "command", "no_progress"}


def add_batch_args(p) -> None:
    g = p.add_argument_group("batch (many rover/base pairs; -o is then a folder)")
    g.add_argument("--batch", metavar="MANIFEST",
                   help="a .csv or .toml list of jobs (columns rover, base, mode, options, truth, name): one "
                        ".pos and one summary per job in the -o folder, plus batch.csv")
    g.add_argument("--jobs", type=int, default=None, metavar="J",
                   help="with --batch: local worker processes sharing the jobs (default 1)")
    add_cluster_arg(g)


def run_batch(args) -> int:
    from tools.batch.job import ROW_FIELDS, STATUSES, run_job
    from tools.batch.manifest import post_parser, read_manifest
    from tools.cli.logargs import make_output_dir
    from tools.cluster import dask_client
    from tools.tasks import Task, progress_bar, run_tasks

    if not args.batch:
        raise ValueError("--cluster and --jobs apply to --batch MANIFEST only")
    jobs = 1 if args.jobs is None else args.jobs
    if jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {jobs}")
    if args.cluster and args.jobs is not None:
        raise ValueError("--jobs and --cluster are alternatives: the cluster's workers share the jobs")
    if args.cluster:
        require_dask(args.cluster)
    if args.log or args.base_log:
        raise ValueError("--batch takes the logs from the manifest: no LOG/BASE on the command line")
    defaults = vars(post_parser().parse_args(["-o", "-"]))
    given = sorted(k for k, v in vars(args).items() if k not in _OURS and k in defaults and defaults[k] != v)
    if given:
        raise ValueError("--batch: give job options in the manifest's options column, not on the command line "
                         f"({', '.join('--' + k.replace('_', '-') for k in given)})")
    manifest = read_manifest(args.batch)
    out = make_output_dir(args.output).resolve()   # workers may run elsewhere: absolute paths
    tag = uuid.uuid4().hex[:8]                      # a fresh Dask key per batch: inputs may have changed
    # the longest jobs first (by input size, where this machine sees the files): fewer workers idle
    # at the end while one big pair finishes
    order = sorted(manifest, key=_input_bytes, reverse=True)
    tasks = [Task(f"coopland-post-{j.name}-{tag}", run_job, (j, str(out))) for j in order]
    name_of = {t.key: j.name for t, j in zip(tasks, order)}
    rows: dict = {}
    table = out / "batch.csv"
    with ExitStack() as stack:
        client = stack.enter_context(dask_client(args.cluster)) if args.cluster else None
        fh = stack.enter_context(open(table, "w", newline="", encoding="utf-8"))
        w = csv.DictWriter(fh, ROW_FIELDS)
        w.writeheader()
        bar = progress_bar(len(tasks), "batch", "job")
        if bar is not None:
            stack.callback(bar.close)
        for done in run_tasks(tasks, jobs, client):
            name = name_of[done.key]
            row = done.value if done.error is None else \
                {"name": name, "status": "failed", "error": f"task lost: {done.error}"}
            rows[name] = row
            w.writerow(row)
            fh.flush()
            if bar is not None:
                bar.update(1)
                bar.set_postfix(failed=sum(r["status"] != "ok" for r in rows.values()))
    _write_table(table, [rows[j.name] for j in manifest if j.name in rows], ROW_FIELDS)
    counts = {s: sum(r["status"] == s for r in rows.values()) for s in STATUSES}
    print(f"batch {args.batch}: {len(manifest)} jobs: " + ", ".join(f"{v} {k}" for k, v in counts.items())
          + f"; wrote {table}")
    for r in rows.values():
        if r["status"] != "ok":
            print(f"  {r['name']}: {r['status']}: {r['error']}", file=sys.stderr)
    return 0 if counts["ok"] == len(manifest) else 1


def _input_bytes(job) -> int:
    n = 0
    for f in (job.rover, job.base):
        try:
            n += os.stat(f).st_size if f else 0
        except OSError:
            pass
    return n


def _write_table(path: Path, rows: list[dict], fields) -> None:
    tmp = path.with_suffix(".csv.part")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fields)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)
