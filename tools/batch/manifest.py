"""The job list of ``coopland post --batch MANIFEST``: a CSV or TOML file, one job per row /
``[[job]]`` table.

Columns / keys: ``rover`` (required), ``base``, ``mode`` (a ``coopland post --mode``), ``options``
(further ``coopland post`` options, as on its command line; in TOML also a table such as
``{ar = "instantaneous", ratio = 3}``), ``truth`` (as ``coopland report --truth``: ``X Y Z`` ECEF m,
or a trajectory .pos) and ``name`` (default: the rover file's name; it names the outputs).
Relative paths - rover, base, truth, and the files of --nav/--config/--atx - are taken relative
to the manifest's folder. A TOML ``[defaults]`` table gives ``mode`` and ``options`` for every
job (a job's own options come after, so they win). Every row is checked here, before any job
runs; a problem is a ValueError naming the file, line (CSV) or job number (TOML) and the field.
"""
from __future__ import annotations

import argparse
import copy
import csv
import os
import re
import shlex
import tomllib
from dataclasses import dataclass
from pathlib import Path

COLUMNS = ("name", "rover", "base", "mode", "options", "truth")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
_PATH_OPTIONS = ("base", "nav", "config", "atx")
_BATCH_OWNED = {"-o": "the batch writes NAME.pos in its output folder", "--output": "",
                "--nmea": "one output per job is the .pos", "--csv": "", "--batch": "", "--cluster": "",
                "--jobs": "", "-h": "", "--help": ""}


@dataclass(frozen=True)
class BatchJob:
    """One post-processing job: ``args`` is the parsed ``coopland post`` command line (without
    -o; paths absolute), ``truth`` the report truth tokens, ``where`` its place in the manifest."""

    name: str
    rover: str
    base: str | None
    mode: str | None
    options: str
    truth: tuple[str, ...] | None
    args: argparse.Namespace
    where: str


class _Raising(argparse.ArgumentParser):
    def error(self, message):
        raise ValueError(message)


def post_parser() -> argparse.ArgumentParser:
    """The `coopland post` parser, raising ValueError instead of exiting on a bad option."""
    from tools.cli import post

    sub = _Raising(prog="coopland", add_help=False).add_subparsers(dest="command")
    post.register(sub)
    return sub.choices["post"]


def read_manifest(path) -> list[BatchJob]:
    """The jobs of a .csv or .toml manifest, checked (see the module doc)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise OSError(f"{p}: cannot read the manifest ({exc})") from None
    rows = _toml_rows(p, text) if p.suffix.lower() == ".toml" else _csv_rows(p, text)
    if not rows:
        raise ValueError(f"{p}: no jobs in the manifest")
    parser, base_dir = post_parser(), p.parent
    jobs, names = [], {}
    for where, row in rows:
        job = _job(parser, base_dir, where, row)
        name = row.get("name") or ""
        if name:
            if not _NAME.match(name):
                raise ValueError(f"{where}: name {name!r}: use letters, digits, '.', '_' or '-' (it names files)")
            if name.lower() in names:
                raise ValueError(f"{where}: name {name!r} already used at {names[name.lower()]}")
        else:
            stem = re.sub(r"[^A-Za-z0-9._-]", "_", Path(job.rover).stem).lstrip("._-") or "job"
            name, n = stem, 1
            while name.lower() in names:
                n += 1
                name = f"{stem}-{n}"
        names[name.lower()] = where
        jobs.append(BatchJob(name, job.rover, job.base, job.mode, job.options, job.truth, job.args, where))
    return jobs


def _csv_rows(p: Path, text: str) -> list[tuple[str, dict]]:
    # comment lines become blank ones (csv skips them) so that line numbers stay those of the file
    lines = ["" if ln.lstrip().startswith("#") else ln for ln in text.splitlines()]
    reader = csv.reader(lines)
    header, rows = None, []
    for cells in reader:
        if not any(c.strip() for c in cells):
            continue
        where = f"{p} line {reader.line_num}"
        if header is None:
            header = [c.strip().lower() for c in cells]
            bad = [c for c in header if c not in COLUMNS]
            if bad or "rover" not in header:
                raise ValueError(f"{where}: the header must name the columns, 'rover' and any of "
                                 f"{', '.join(c for c in COLUMNS if c != 'rover')}" +
                                 (f"; unknown: {', '.join(bad)}" if bad else ""))
            continue
        if len(cells) > len(header):
            raise ValueError(f"{where}: {len(cells)} fields, the header has {len(header)} (quote a field "
                             "that contains a comma)")
        rows.append((where, {h: c.strip() for h, c in zip(header, cells)}))
    return rows


def _toml_rows(p: Path, text: str) -> list[tuple[str, dict]]:
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{p}: not valid TOML ({exc})") from None
    extra = set(doc) - {"job", "defaults"}
    if extra:
        raise ValueError(f"{p}: unknown top-level key(s) {', '.join(sorted(extra))}: expected [[job]] tables and "
                         "an optional [defaults]")
    defaults = doc.get("defaults", {})
    bad = set(defaults) - {"mode", "options"}
    if bad:
        raise ValueError(f"{p}: [defaults] may set mode and options, not {', '.join(sorted(bad))}")
    rows = []
    for i, job in enumerate(doc.get("job", []), 1):
        where = f"{p} job {i}"
        if not isinstance(job, dict):
            raise ValueError(f"{where}: expected a [[job]] table")
        unknown = set(job) - set(COLUMNS)
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}; expected {', '.join(COLUMNS)}")
        row = {k: v for k, v in job.items()}
        row["options"] = " ".join(x for x in (_options_text(where, defaults.get("options", "")),
                                              _options_text(where, job.get("options", ""))) if x)
        row.setdefault("mode", defaults.get("mode", ""))
        if isinstance(row.get("truth"), list):
            row["truth"] = " ".join(str(v) for v in row["truth"])
        for k, v in row.items():
            if not isinstance(v, str):
                raise ValueError(f"{where}: {k} must be a string, got {v!r}")
        rows.append((where, row))
    return rows


def _options_text(where: str, opts) -> str:
    """TOML options: a command-line string, or a table {option = value} (true = a bare flag)."""
    if isinstance(opts, str):
        return opts
    if not isinstance(opts, dict):
        raise ValueError(f"{where}: options must be a string or a table, got {opts!r}")
    out = []
    for k, v in opts.items():
        flag = "--" + k.replace("_", "-")
        if v is True:
            out.append(flag)
        elif v is False:
            continue
        elif isinstance(v, list):
            for x in v:
                out += [flag, str(x)]
        else:
            out += [flag, " ".join(map(str, v)) if isinstance(v, tuple) else str(v)]
    return shlex.join(out)


def _abs(base_dir: Path, value: str) -> str:
    return os.path.abspath(base_dir / os.path.expanduser(value))


def _check_options(where: str, args) -> None:
    """coopland post's own checks of the job's options against each other and its mode, here so
    that a job post would refuse stops the batch before any job starts."""
    from tools.cli.post import resolve_args

    try:
        resolve_args(copy.copy(args))
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


def _job(parser, base_dir: Path, where: str, row: dict) -> BatchJob:
    rover = row.get("rover", "")
    if not rover:
        raise ValueError(f"{where}: no rover log")
    base = row.get("base") or None
    mode = row.get("mode") or None
    options = row.get("options") or ""
    try:
        tokens = shlex.split(options)
    except ValueError as exc:
        raise ValueError(f"{where}: options {options!r}: {exc}") from None
    for t in tokens:
        flag = t.split("=", 1)[0]
        if flag in _BATCH_OWNED:
            raise ValueError(f"{where}: options: {flag} is set by the batch, not per job (outputs are "
                             "OUTPUT/NAME.pos and OUTPUT/NAME/summary.json)")
    argv = ["post", _abs(base_dir, rover)] + ([_abs(base_dir, base)] if base else []) + \
        (["--mode", mode] if mode else []) + tokens + ["-o", "-"]
    try:
        args = parser.parse_args(argv[1:])
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    args.command, args.output, args.no_progress = "post", None, True
    _check_options(where, args)
    for name in _PATH_OPTIONS:
        v = getattr(args, name, None)
        if isinstance(v, list):
            setattr(args, name, [_abs(base_dir, x) for x in v])
        elif v:
            setattr(args, name, _abs(base_dir, v))
    truth = tuple(row.get("truth", "").split()) or None
    if truth is not None:
        if len(truth) == 1:
            truth = (_abs(base_dir, truth[0]),)
        elif len(truth) == 3:
            try:
                [float(v) for v in truth]
            except ValueError:
                raise ValueError(f"{where}: truth {row['truth']!r}: X Y Z must be numbers (ECEF m)") from None
        else:
            raise ValueError(f"{where}: truth {row['truth']!r}: X Y Z (ECEF m) or a trajectory .pos file")
    return BatchJob("", args.log, args.base_log or args.base, mode, options, truth, args, where)
