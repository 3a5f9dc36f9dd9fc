"""Reader for RTKLIB-format ``.pos`` solution files (RTKLIB rnx2rtkp/rtkpost and our own output).

Handled variants (all seen in RTKLIB's ``outsol``):

* coordinates: ``latitude(deg) longitude(deg) height(m)``, ``latitude(d'") longitude(d'")``
  (degrees minutes seconds, three fields each for latitude and longitude), ``x/y/z-ecef(m)`` and ``e/n/u-baseline(m)``;
* time scale from the header label: ``GPST``, ``UTC`` or ``JST`` (UTC+9 h), converted to GPST;
* time format: ``YYYY/MM/DD HH:MM:SS.SSS`` or ``WWWW SSSSSS.SSS`` (GPS week, time of week);
* columns after Q and ns are taken by name from the column header line when one is present
  (demo5 adds velocity columns on request), otherwise RTKLIB's default order
  sd x6, age, ratio.

Comment lines ``% TIME STATUS: CATEGORY: detail`` (``coopland post`` writes one after every
epoch that is not fixed, and for every epoch without a solution) are collected as the reasons
of those epochs; :meth:`PosSolution.reason_counts` counts them per status and category.

Malformed data lines are not fatal: each is recorded as a :class:`BadLine` (line number, reason)
so a report can say what was skipped. A file with no valid epoch at all raises ValueError.
"""

from __future__ import annotations

import datetime as _dt
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gnss.geodesy import geodetic_to_ecef
from gnss.time import SECONDS_IN_WEEK, GPS_EPOCH, leap_seconds

STATUS_NAMES = {1: "fix", 2: "float", 3: "sbas", 4: "dgps", 5: "single", 6: "ppp"}

# Default RTKLIB column order after "Q ns" when no column header line is present.
_DEFAULT_TAIL = ["sd1", "sd2", "sd3", "sd12", "sd23", "sd31", "age", "ratio"]
_TIME_LABELS = ("GPST", "UTC", "JST")
_DATE_RE = re.compile(r"^\d{4}/\d{1,2}/\d{1,2}$")
_REASON_RE = re.compile(r"^%\s+(\d{4}/\d{1,2}/\d{1,2}\s+[\d:.]+|\d{1,4}\s+[\d.]+)\s+"
                        r"(float|dgps|single|sbas|ppp|no solution):\s*(.*)$")


@dataclass(frozen=True, slots=True)
class BadLine:
    """A data line that could not be read: 1-based line number and why."""

    line: int
    reason: str
    text: str = ""


@dataclass
class PosSolution:
    """A solution time series read from a ``.pos`` file.

    ``kind`` is ``"ecef"`` (``xyz`` = ECEF [m]; llh files are converted to ECEF on reading) or
    ``"enu"`` (``xyz`` = east/north/up baseline rover - base [m] in the base's local frame).
    ``t`` is seconds of GPST since the GPS epoch 1980-01-06, whatever the file's time scale.
    ``sd`` holds the six standard-deviation columns [m] in file order (sdx sdy sdz sdxy sdyz
    sdzx, sdn sde sdu ..., or sde sdn sdu ...), NaN where absent; ``age`` [s] and ``ratio`` are
    NaN where absent.
    """

    path: str
    kind: str
    source_format: str              # "llh", "llh-dms", "ecef" or "enu"
    time_scale: str                 # time label in the file ("GPST", "UTC", "JST")
    t: np.ndarray                   # (n,) s GPST
    xyz: np.ndarray                 # (n, 3) m
    q: np.ndarray                   # (n,) int status 1..6
    ns: np.ndarray                  # (n,) int satellites used
    sd: np.ndarray                  # (n, 6) m
    age: np.ndarray                 # (n,) s
    ratio: np.ndarray               # (n,) AR ratio
    ref_pos: np.ndarray | None = None   # base ECEF [m] from "% ref pos" when given
    header: list[str] = field(default_factory=list)
    bad_lines: list[BadLine] = field(default_factory=list)
    duplicates: int = 0             # epochs dropped because their time repeated an earlier one
    lines_total: int = 0
    reasons: list[tuple[str, str]] = field(default_factory=list)  # (status, reason) per comment

    def __len__(self) -> int:
        return len(self.t)

    def reason_counts(self) -> dict[str, dict[str, int]]:
        """Epochs per status ("float", "single", "no solution", ...) and reason category (the
        text before the reason's first colon), most frequent first."""
        out: dict[str, dict[str, int]] = {}
        for status, reason in self.reasons:
            cat = reason.split(":", 1)[0].strip() if ":" in reason else reason.strip()
            d = out.setdefault(status, {})
            d[cat or "unknown"] = d.get(cat or "unknown", 0) + 1
        return {k: dict(sorted(v.items(), key=lambda kv: -kv[1])) for k, v in out.items()}


def _parse_ref_pos(line: str) -> np.ndarray | None:
    """``% ref pos : X Y Z`` (ECEF m) or ``lat lon h`` (deg, deg, m) to ECEF."""
    m = re.search(r"ref pos\s*:\s*(.*)$", line)
    if not m:
        return None
    try:
        vals = [float(v) for v in m.group(1).split()[:3]]
    except ValueError:
        return None
    if len(vals) != 3:
        return None
    if abs(vals[0]) <= 90 and abs(vals[1]) <= 360 and abs(vals[2]) < 1e5:
        return geodetic_to_ecef(np.array([math.radians(vals[0]), math.radians(vals[1]), vals[2]]))
    return np.array(vals)


def _layout_from_header(col_line: str) -> tuple[str, str, list[str]] | None:
    """(time scale, coordinate format, tail column names) from a column header line such as
    ``%  GPST  x-ecef(m) y-ecef(m) z-ecef(m) Q ns sdx(m) ...``; None if it is not one."""
    toks = col_line.lstrip("%").split()
    if "Q" not in toks or "ns" not in toks or not toks:
        return None
    scale = toks[0].upper() if toks[0].upper() in _TIME_LABELS else "GPST"
    low = col_line.lower()
    if "x-ecef" in low:
        fmt = "ecef"
    elif "e-baseline" in low:
        fmt = "enu"
    elif "latitude(d'" in low:
        fmt = "llh-dms"
    elif "latitude" in low:
        fmt = "llh"
    else:
        return None
    tail = toks[toks.index("ns") + 1:]
    names = []
    for name in tail:
        name = name.split("(")[0].lower()
        names.append(name)
    return scale, fmt, names


def _parse_time(toks: list[str]) -> tuple[float, int]:
    """(seconds since the GPS epoch in the file's own scale, tokens used) from a data line."""
    if _DATE_RE.match(toks[0]):
        y, mo, d = (int(v) for v in toks[0].split("/"))
        hh, mm, ss = toks[1].split(":")
        day = _dt.datetime(y, mo, d) - GPS_EPOCH
        return day.days * 86400.0 + int(hh) * 3600.0 + int(mm) * 60.0 + float(ss), 2
    week = int(toks[0])
    tow = float(toks[1])
    if not (0 <= week < 10000 and 0.0 <= tow < SECONDS_IN_WEEK + 1.0):
        raise ValueError(f"week/tow out of range: {toks[0]} {toks[1]}")
    return week * SECONDS_IN_WEEK + tow, 2


def _dms(d: str, m: str, s: str) -> float:
    sign = -1.0 if d.strip().startswith("-") else 1.0
    return sign * (abs(float(d)) + float(m) / 60.0 + float(s) / 3600.0)


def read_pos(path: str | Path) -> PosSolution:
    """Read a ``.pos`` file. OSError if it cannot be opened; ValueError (naming the file) if it
    holds no valid epoch or mixes coordinate formats. Bad lines are counted in ``bad_lines``."""
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8", errors="replace")   # no newline translation
    except OSError as exc:
        raise OSError(f"{p}: cannot read solution file ({exc.strerror or exc})") from exc
    header: list[str] = []
    bad: list[BadLine] = []
    ref_pos = None
    reasons: list[tuple[str, str]] = []
    scale, fmt, tail = "GPST", None, list(_DEFAULT_TAIL)
    rows_t, rows_c, rows_q, rows_ns, rows_tail = [], [], [], [], []
    # Split on "\n" only, so line numbers are those of editors and sed (splitlines would also
    # break on \x85, \x0c, ... found in corrupted files).
    lines = text.split("\n")
    for lineno, raw in enumerate(lines, start=1):
        raw = raw.rstrip("\r")
        line = raw.strip()
        if not line:
            continue
        if line.startswith("%") and (m := _REASON_RE.match(line)):
            reasons.append((m.group(2), m.group(3)))
            continue
        if line.startswith("%") or line.startswith("#"):
            header.append(raw)
            if "ref pos" in line:
                ref_pos = _parse_ref_pos(line) if ref_pos is None else ref_pos
            lay = _layout_from_header(line)
            if lay is not None:
                scale, new_fmt, tail = lay
                if fmt is not None and rows_t and new_fmt != fmt:
                    raise ValueError(f"{p}:{lineno}: coordinate format changes from {fmt} to "
                                     f"{new_fmt} inside the file")
                fmt = new_fmt
            continue
        toks = line.split()
        try:
            t, used = _parse_time(toks)
            line_fmt = fmt
            if line_fmt is None:
                # No column header: guess from magnitudes (ECEF coordinates are ~6.4e6 m).
                c = [float(v) for v in toks[used:used + 3]]
                line_fmt = "ecef" if math.sqrt(sum(v * v for v in c)) > 1e6 else "llh"
                fmt = line_fmt
            ncoord = 7 if line_fmt == "llh-dms" else 3   # d m s d m s h
            vals = toks[used:used + ncoord]
            if len(vals) < ncoord or len(toks) < used + ncoord + 2:
                raise ValueError(f"too few fields ({len(toks)})")
            if line_fmt == "llh-dms":
                c = [_dms(*vals[0:3]), _dms(*vals[3:6]), float(vals[6])]
            else:
                c = [float(v) for v in vals]
            q = int(toks[used + ncoord])
            ns = int(toks[used + ncoord + 1])
            if q not in STATUS_NAMES:
                raise ValueError(f"solution status Q={q} not in 1..6")
            rest = [float(v) for v in toks[used + ncoord + 2:]]
            if not all(math.isfinite(v) for v in c):
                raise ValueError("non-finite coordinate")
            if line_fmt in ("llh", "llh-dms") and not (abs(c[0]) <= 90.0 and abs(c[1]) <= 360.0):
                raise ValueError(f"latitude/longitude out of range: {c[0]} {c[1]}")
        except IndexError:
            bad.append(BadLine(lineno, f"too few fields ({len(toks)})", raw[:120]))
            continue
        except ValueError as exc:
            bad.append(BadLine(lineno, str(exc) or "unreadable value", raw[:120]))
            continue
        if scale == "UTC":
            t += leap_seconds(GPS_EPOCH + _dt.timedelta(seconds=t))
        elif scale == "JST":
            t += leap_seconds(GPS_EPOCH + _dt.timedelta(seconds=t)) - 9 * 3600.0
        rows_t.append(t)
        rows_c.append(c)
        rows_q.append(q)
        rows_ns.append(ns)
        rows_tail.append(rest)
    if not rows_t:
        why = "empty file" if not text.strip() else "no valid solution epoch"
        extra = f"; {len(bad)} malformed line(s), first at line {bad[0].line}: {bad[0].reason}" if bad else ""
        raise ValueError(f"{p}: {why}{extra}")
    sol = _assemble(p, fmt, scale, tail, rows_t, rows_c, rows_q, rows_ns, rows_tail,
                    ref_pos, header, bad, len(lines) - (lines[-1] == ""))
    sol.reasons = reasons
    return sol


def _assemble(p, fmt, scale, tail, rows_t, rows_c, rows_q, rows_ns, rows_tail,
              ref_pos, header, bad, nlines) -> PosSolution:
    n = len(rows_t)
    t = np.asarray(rows_t, dtype=float)
    c = np.asarray(rows_c, dtype=float)
    if fmt in ("llh", "llh-dms"):
        c = geodetic_to_ecef(np.column_stack([np.radians(c[:, 0]), np.radians(c[:, 1]), c[:, 2]]))
    extra = np.full((n, len(tail)), np.nan)
    for i, r in enumerate(rows_tail):
        k = min(len(r), len(tail))
        extra[i, :k] = r[:k]
    # Map the named tail columns; the six sd columns are the first six whose name starts "sd"
    # and is not a velocity sigma (sdv*).
    sd_idx = [i for i, nm in enumerate(tail) if nm.startswith("sd") and not nm.startswith("sdv")][:6]
    sd = np.full((n, 6), np.nan)
    sd[:, :len(sd_idx)] = extra[:, sd_idx] if sd_idx else sd[:, :0]
    age = extra[:, tail.index("age")] if "age" in tail else np.full(n, np.nan)
    ratio = extra[:, tail.index("ratio")] if "ratio" in tail else np.full(n, np.nan)
    order = np.argsort(t, kind="stable")
    t = t[order]
    keep = np.ones(n, dtype=bool)
    keep[1:] = np.diff(t) > 1e-6   # repeated epochs: keep the first
    idx = order[keep]
    return PosSolution(
        path=str(p), kind="enu" if fmt == "enu" else "ecef", source_format=fmt, time_scale=scale,
        t=t[keep], xyz=c[idx], q=np.asarray(rows_q, dtype=int)[idx],
        ns=np.asarray(rows_ns, dtype=int)[idx], sd=sd[idx], age=age[idx], ratio=ratio[idx],
        ref_pos=ref_pos, header=header, bad_lines=bad, duplicates=int(n - keep.sum()),
        lines_total=nlines)
