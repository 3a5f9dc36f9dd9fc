"""One job of a batch: ``coopland post`` on one rover/base pair, its accuracy report summary, and
the row of batch.csv. Runs wherever a task runs (this process, a local worker process, a Dask
worker); it never raises - a bad input file fails its own job with the error text.

Outputs in the batch folder: ``NAME.pos`` (written under a temporary name and renamed when
complete, so a job killed half-way leaves no truncated solution behind) and ``NAME/summary.json``
(status, error, the job, the messages of the run, the accuracy summary of tools.report) with
``NAME/errors.csv`` (per-epoch errors).
"""
from __future__ import annotations

import copy
import io
import json
import os
import socket
import sys
import threading
import time
import traceback
from pathlib import Path
from types import SimpleNamespace

from tools.batch.manifest import BatchJob

# batch.csv columns, in order (units in the names; fix_rate over the evaluated epochs)
ROW_FIELDS = ("name", "status", "mode", "epochs", "epochs_evaluated", "fix_epochs", "fix_rate", "wrong_fix_rate",
              "ttff_s", "rms_e_m", "rms_n_m", "rms_u_m", "cep95_h_m", "max_3d_m", "truth", "wall_s", "worker",
              "rover", "base", "options", "pos", "error")
STATUSES = ("ok", "no-solution", "failed")


class _PerThreadStderr(io.TextIOBase):
    """sys.stderr that sends each thread's writes to that thread's buffer while it captures
    (a Dask worker may run several jobs in threads of one process; swapping sys.stderr per job,
    as contextlib.redirect_stderr does, would mix them and could leave the wrong stream behind).
    Installed while at least one job runs; other threads write through to the real stream."""

    def __init__(self, real):
        self.real, self.local, self.users = real, threading.local(), 0

    def _target(self):
        buf = getattr(self.local, "buf", None)
        return self.real if buf is None else buf

    def write(self, s):
        return self._target().write(s)

    def flush(self):
        self._target().flush()

    def isatty(self):
        return self._target() is self.real and self.real.isatty()

    def fileno(self):
        return self.real.fileno()

    @property
    def encoding(self):
        return getattr(self.real, "encoding", "utf-8")


_install_lock = threading.Lock()


def _capture_start() -> io.StringIO:
    with _install_lock:
        if not isinstance(sys.stderr, _PerThreadStderr):
            sys.stderr = _PerThreadStderr(sys.stderr)
        sys.stderr.users += 1
        proxy = sys.stderr
    buf = io.StringIO()
    proxy.local.buf = buf
    return buf


def _capture_stop() -> None:
    with _install_lock:
        proxy = sys.stderr
        if isinstance(proxy, _PerThreadStderr):
            proxy.local.buf = None
            proxy.users -= 1
            if proxy.users == 0:
                sys.stderr = proxy.real


def run_job(job: BatchJob, out_dir: str) -> dict:
    """Run ``job``, write its outputs into ``out_dir``; returns its batch.csv row."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    pos, rep_dir = out / f"{job.name}.pos", out / job.name
    part = out / f".{job.name}.pos.part"
    row = {f: None for f in ROW_FIELDS}
    row.update(name=job.name, mode=job.mode, rover=job.rover, base=job.base, options=job.options,
               truth="given" if job.truth else "none (precision about the mean)",
               worker=f"{socket.gethostname()}:{os.getpid()}")
    detail: dict = {"job": {"name": job.name, "rover": job.rover, "base": job.base, "mode": job.mode,
                            "options": job.options, "truth": list(job.truth) if job.truth else None,
                            "manifest": job.where}}
    log = _capture_start()
    try:
        rep_dir.mkdir(parents=True, exist_ok=True)
        for old in (pos, rep_dir / "errors.csv"):
            old.unlink(missing_ok=True)          # a rerun must not leave the last batch's results
        args = copy.copy(job.args)
        args.output = str(part)
        rc = _post(args)
        os.replace(part, pos)
        row.update(mode=args.mode, pos=pos.name)
        _report(job, pos, rep_dir, row, detail)
        row["status"] = "ok" if rc == 0 else "no-solution"
        if rc != 0:
            row["error"] = "no epoch was solved (see the % comment lines of the .pos for the reasons)"
    except (OSError, ValueError) as exc:
        row.update(status="failed", error=str(exc))
    except Exception as exc:  # noqa: BLE001 - a bug fails this job only; its traceback is kept
        row.update(status="failed", error=f"internal error: {type(exc).__name__}: {exc}")
        detail["traceback"] = traceback.format_exc(limit=12)
    finally:
        _capture_stop()
        part.unlink(missing_ok=True)
    row["wall_s"] = round(time.perf_counter() - t0, 3)
    detail.update(status=row["status"], error=row["error"], wall_s=row["wall_s"], worker=row["worker"],
                  log=log.getvalue().splitlines(), row=row)
    try:
        rep_dir.mkdir(parents=True, exist_ok=True)
        (rep_dir / "summary.json").write_text(json.dumps(detail, indent=1) + "\n", encoding="utf-8")
    except OSError as exc:
        row.update(status="failed", error=f"{rep_dir}: cannot write the job summary ({exc})")
    return row


def _post(args) -> int:
    from tools.cli.post import run

    return int(run(args) or 0)


def _report(job: BatchJob, pos: Path, rep_dir: Path, row: dict, detail: dict) -> None:
    """The accuracy summary of the new .pos (against the job's truth, else about its mean)."""
    from tools.cli.report import _truth_for
    from tools.report import make_report, read_pos

    sol = read_pos(str(pos))
    row["epochs"] = len(sol)
    if len(sol) == 0:
        return
    a = SimpleNamespace(truth=list(job.truth) if job.truth else None, truth_llh=None, truth_enu=None, base=None,
                        max_gap=1.0)
    rep = make_report(sol, _truth_for(a, sol.kind))
    rep.errors.to_csv(rep_dir / "errors.csv", index=False, float_format="%.6f")
    s = rep.summary
    detail["report"] = s
    rms = s["rms_enu_m"] or [None] * 3
    row.update(epochs_evaluated=s["epochs"], fix_rate=_r(s["fix_rate"]), wrong_fix_rate=_r(s["wrong_fix_rate"]),
               ttff_s=s["ttff_s"], fix_epochs=s["stats"]["fix_epochs"], rms_e_m=_r(rms[0]), rms_n_m=_r(rms[1]),
               rms_u_m=_r(rms[2]), cep95_h_m=_r(s["cep95_h_m"]), max_3d_m=_r(s["max_3d_m"]))


def _r(v, nd: int = 6):
    return None if v is None else round(float(v), nd)
