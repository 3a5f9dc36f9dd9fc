"""The flight log: JSON lines, one object per line, flushed as written (a crash loses at most
the line being written).

Kinds: ``meta`` (first line: format, version, options, autopilot parameters, frame origin),
``step`` (every controller sample: timing, inputs, estimate, supervisor mode, plan, command,
setpoint), ``event`` (supervisor transitions, failsafes, hand-back, refusals, touchdown,
disarm), ``end`` (outcome and counters). Times are runtime seconds (tools.fly.clock); ENU m,
m/s, rad as in the project.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

FORMAT = "coopland-flightlog"
VERSION = 1


def _plain(o):
    """JSON-safe: numpy to lists/floats, NaN/inf to None (JSON has neither)."""
    if isinstance(o, dict):
        return {str(k): _plain(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_plain(v) for v in o]
    if isinstance(o, np.ndarray):
        return _plain(o.tolist())
    if isinstance(o, (np.floating, float)):
        f = float(o)
        return f if math.isfinite(f) else None
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    return o


class FlightLog:
    def __init__(self, path: str | Path | None):
        self.path = None if path is None else Path(path)
        self._f = None
        self.lines = 0
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(self.path, "w", encoding="utf-8")

    def write(self, kind: str, **fields) -> None:
        if self._f is None:
            return
        self._f.write(json.dumps(_plain({"kind": kind, **fields}), separators=(",", ":")) + "\n")
        self._f.flush()
        self.lines += 1

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def is_flight_log(path: str | Path) -> bool:
    """True when the file's first line is a coopland flight log's meta record."""
    try:
        with open(path, "r", encoding="utf-8") as f:
            first = f.readline(100000)
        rec = json.loads(first)
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(rec, dict) and rec.get("kind") == "meta" and rec.get("format") == FORMAT


def read_flight_log(path: str | Path) -> tuple[dict, list[dict], list[dict], dict | None, list[str]]:
    """(meta, steps, events, end or None, problems). A line that is not JSON (a log cut by a
    crash, say) is skipped and listed in problems with its line number."""
    meta, steps, events, end, problems = None, [], [], None, []
    with open(path, "r", encoding="utf-8", errors="replace") as f:
        for i, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except ValueError as exc:
                problems.append(f"{path}:{i}: not a JSON line ({exc})")
                continue
            kind = rec.get("kind") if isinstance(rec, dict) else None
            if kind == "meta" and meta is None:
                meta = rec
            elif kind == "step":
                steps.append(rec)
            elif kind == "event":
                events.append(rec)
            elif kind == "end":
                end = rec
            else:
                problems.append(f"{path}:{i}: unknown record kind {kind!r}")
    if meta is None or meta.get("format") != FORMAT:
        raise ValueError(f"{path}: not a coopland flight log (no '{FORMAT}' meta record on line 1)")
    return meta, steps, events, end, problems
