"""Type and range checks of option dataclasses (gnss.rtk.RtkOptions, gnss.spp.SppOptions) and
their TOML files, in one place for every front end (``coopland post``, ``coopland live``, the
Python API).

A field's type comes from its annotation (bool, int, float, str, a tuple of floats, each
optionally ``| None``), so options added later are type-checked without being listed; its range
or choices from the ``ranges`` table of its class. Every check returns '' when the value may be
used, else why not in words; the callers name the file, key or command-line option.
"""

from __future__ import annotations

import math
import os
import tomllib
import types
import typing
from dataclasses import dataclass, fields
from functools import lru_cache


@dataclass(frozen=True)
class Range:
    """Allowed values of a number: [lo, hi] with either end open, in ``unit``; or ``choices``
    for a string."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    choices: tuple = ()

    def problem(self, v) -> str:
        if self.choices:
            return "" if v in self.choices else f"expected one of {', '.join(map(str, self.choices))}"
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            ok_lo = v > self.lo if self.lo_open else v >= self.lo
            ok_hi = v < self.hi if self.hi_open else v <= self.hi
            if not (ok_lo and ok_hi):
                unit = " " + self.unit if self.unit else ""
                if self.hi == math.inf:
                    return f"must be {'>' if self.lo_open else '>='} {self.lo:g}{unit}"
                if self.lo == -math.inf:
                    return f"must be {'<' if self.hi_open else '<='} {self.hi:g}{unit}"
                return f"must be in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}" \
                       f"{')' if self.hi_open else ']'}{unit}"
        return ""


def positive(unit: str = "") -> Range:
    return Range(0.0, math.inf, lo_open=True, unit=unit)


def at_least(lo: float, unit: str = "") -> Range:
    return Range(lo, math.inf, unit=unit)


ELEVATION_MASK = Range(0.0, 90.0, hi_open=True, unit="deg")  # 90 deg leaves no satellite


@lru_cache(maxsize=16)
def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def _kinds(tp) -> tuple[set, object]:
    """(allowed base kinds, tuple element type or None) of an annotation; kinds from
    {bool, int, float, str, tuple, None}; an empty set = not checked (e.g. a nested dataclass)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        kinds, elem = set(), None
        for a in typing.get_args(tp):
            k, e = _kinds(a)
            if not k:
                return set(), None
            kinds |= k
            elem = elem or e
        return kinds, elem
    if tp is type(None):
        return {None}, None
    if origin is tuple:
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        return {tuple}, (args[0] if args else float)
    if tp in (bool, int, float, str):
        return {tp}, None
    return set(), None


def show(v) -> str:
    """A value as TOML writes it (true, "15", [1, 2])."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(show(x) for x in v) + "]"
    return repr(v)


def _kind_name(kinds: set) -> str:
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a string",
             tuple: "a list of numbers", None: "absent (None)"}
    return " or ".join(names[k] for k in (bool, int, float, str, tuple, None) if k in kinds)


def value_problem(cls, name: str, value, ranges: dict) -> str:
    """'' if ``value`` is of the type of field ``name`` of dataclass ``cls`` and inside
    ``ranges[name]`` (if listed), else why not (e.g. "must be a number, got the string '15'")."""
    kinds, elem = _kinds(_hints(cls).get(name, object))
    if kinds:
        ok = (value is None and None in kinds
              or isinstance(value, bool) and bool in kinds
              or isinstance(value, int) and not isinstance(value, bool) and (int in kinds or float in kinds)
              or isinstance(value, float) and float in kinds
              or isinstance(value, str) and str in kinds
              or isinstance(value, (tuple, list)) and tuple in kinds)
        if not ok:
            what = "a string" if isinstance(value, str) else "a list" if isinstance(value, (list, tuple)) else \
                "true/false" if isinstance(value, bool) else "a table" if isinstance(value, dict) else \
                "an integer" if isinstance(value, int) else "a number" if isinstance(value, float) else \
                type(value).__name__
            return f"must be {_kind_name(kinds)}, got {what}"
        if isinstance(value, float) and not math.isfinite(value):
            return "must be a finite number"
        if isinstance(value, (tuple, list)):
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
                return "must be a list of finite numbers"
    rng = ranges.get(name)
    return rng.problem(value) if rng is not None and value is not None else ""


def check_fields(obj, ranges: dict) -> None:
    """ValueError "<field> <value>: <why>" for the first field of dataclass ``obj`` that
    :func:`value_problem` refuses."""
    cls = type(obj)
    for f in fields(cls):
        v = getattr(obj, f.name)
        why = value_problem(cls, f.name, v, ranges)
        if why:
            raise ValueError(f"{f.name} = {show(v)}: {why}")


def read_toml(path: str | os.PathLike) -> dict:
    """A TOML file as a dict; ValueError naming the file for anything that is not TOML text
    (a binary file, an encoding error, a syntax error)."""
    with open(path, "rb") as f:
        raw = f.read()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a TOML text file (byte 0x{raw[e.start]:02x} at offset {e.start} "
                         "is not UTF-8)") from None
    if "\x00" in text:
        raise ValueError(f"{path}: not a TOML text file (NUL byte at offset {text.index(chr(0))})")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML ({e})") from None


def table_options(cls, table: dict, ranges: dict, where: str, skip: tuple = ()) -> dict:
    """Keyword arguments for dataclass ``cls`` from a TOML table (dashes allowed for
    underscores), every key checked: ValueError "<where>: key 'k' = v: <why>" for an unknown
    key or a value of the wrong type or range. Keys in ``skip`` are left to the caller."""
    names = {f.name for f in fields(cls)}
    kw = {}
    for k, v in table.items():
        key = k.replace("-", "_")
        if key in skip:
            continue
        if key not in names:
            raise ValueError(f"{where}: unknown option {k!r} (known: {', '.join(sorted(names))})")
        if key in kw:
            raise ValueError(f"{where}: option {key!r} given twice (as {k!r} and with "
                             f"{'underscores' if '-' in k else 'dashes'})")
        why = value_problem(cls, key, v, ranges)
        if why:
            raise ValueError(f"{where}: key {k!r} = {show(v)}: {why}")
        kw[key] = tuple(v) if isinstance(v, list) else v
    return kw
