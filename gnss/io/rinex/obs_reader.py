"""RINEX 2.10/2.11 and 3.0x observation reader producing :class:`gnss.obs.Epoch`.

Incremental: :class:`RinexObsReader` takes any iterable of text lines (a file, a socket's lines)
and yields epochs; the header is parsed when the reader is built. Malformed lines are recorded in
``reader.rejects`` (file, line number, reason) and the reader resynchronises on the next epoch line.

Units as in the model: pr [m], cp [cycles], dop [Hz], cn0 [dB-Hz] (RINEX S observations; RINEX 2
S values are receiver-dependent and are taken as dB-Hz). LLI bits are taken from the phase (L)
observation, where RINEX defines them; SSI from the phase if present, else the first observable.
Event epochs (flags 2-5) and cycle-slip records (flag 6) are skipped and counted.
RINEX <= 3.02 BeiDou band-1 types (C1I, L1I ...) are B1I and become code 2I, as in RINEX 3.03+
(RTKLIB does the same).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from typing import Iterable, Iterator

from gnss.io.rinex.common import (DIGITS, MAX_LEADING_BLANK_LINES, Reject, flag_digit, label,
                                  leading_blank_reject, obs_value, parse_datetime, read_lines,
                                  sat_id, to_gpst)
from gnss.io.rinex.obs_header import RinexObsHeader, parse_obs_header, v2_to_v3
from gnss.obs import Epoch, SatObs, SignalObs

_V2_EPOCH = re.compile(r"^ [ \d]\d [ \d]\d [ \d]\d [ \d]\d [ \d]\d[ \d]{2}\d\.\d+  [0-6][ \d]{2}\d")
# RINEX 3's satellite count is I3 in columns 33-35; a count written a column early (' 8'
# in columns 33-34, then a blank or the end of a trimmed line) is read as Fortran and RTKLIB
# read the field: ' 8 ' is 8 satellites
_V3_EPOCH = re.compile(r"^> \d{4} [ \d]\d [ \d]\d [ \d]\d [ \d]\d[ \d]{2}\d\.\d+  [0-6](?:[ \d]{2}\d|[ \d]?\d(?= |$))")


# The characters of an undamaged observation record: with only these in a line, float() of a
# field accepts exactly what obs_value's pattern does, and a flag column is blank or a digit.
_RECORD_CHARS = str.maketrans("", "", " 0123456789.+-")
_FLAG = {"": 0, " ": 0, **{d: i for i, d in enumerate(DIGITS)}}


def _is_event(line: str, fc: int, n0: int, n1: int) -> bool:
    """An event epoch line (flag 2-6): the time fields may be blank for events."""
    if len(line) <= fc or line[fc] not in "23456" or line[fc - 2:fc] != "  ":
        return False
    head = line[1:fc - 2]
    n = line[n0:n1].strip()
    return (not head.strip() or bool((_V3_EPOCH if line[0] == ">" else _V2_EPOCH).match(line))) \
        and bool(n) and all(c in DIGITS for c in n)


@dataclass
class RinexObsFile:
    """A whole RINEX observation file: header, epochs (GPST, in file order) and what was skipped.

    ``rejects``: malformed lines/records (file, line, reason). ``events``: special-event epochs
    (flags 2-5) skipped. ``slip_records``: flag-6 cycle-slip records skipped."""

    path: str
    header: RinexObsHeader
    epochs: list[Epoch]
    rejects: list[Reject] = field(default_factory=list)
    events: int = 0
    slip_records: int = 0

    @property
    def n_epochs(self) -> int:
        return len(self.epochs)


class _Lines:
    """Numbered lines with one-line push-back (for resynchronising on epoch lines)."""

    def __init__(self, lines: Iterable[str]):
        self._it = iter(lines)
        self._no = 0
        self._back: tuple[int, str] | None = None

    def next(self) -> tuple[int, str] | None:
        if self._back is not None:
            item, self._back = self._back, None
            return item
        try:
            line = next(self._it)
        except StopIteration:
            return None
        self._no += 1
        return self._no, line.rstrip("\r\n")

    def push(self, item: tuple[int, str]) -> None:
        self._back = item


def _readable(t3: str | None) -> bool:
    return bool(t3) and len(t3) == 3 and t3[0] in "CLDS"


class RinexObsReader:
    """Iterate the epochs of a RINEX observation stream; ``header`` is available at once.

    ValueError (naming ``name``) if the stream is not a RINEX observation file."""

    def __init__(self, lines: Iterable[str], name: str = "<stream>"):
        self.name = name
        self.rejects: list[Reject] = []
        self.events = 0
        self.slip_records = 0
        self._lines = _Lines(lines)
        head: list[str] = []
        blanks = 0
        while True:
            item = self._lines.next()
            if item is None:
                break
            if not head and not item[1].strip() and blanks < MAX_LEADING_BLANK_LINES:
                blanks += 1
                continue
            head.append(item[1])
            if len(head) == 1 and "RINEX VERSION / TYPE" not in item[1][60:80]:
                break  # not RINEX: let the parser raise without reading the whole stream
            if label(item[1]) == "END OF HEADER":
                break
        if blanks and head:
            self.rejects.append(leading_blank_reject(name, blanks))
        self.header = parse_obs_header(head, name, self.rejects, first_line=blanks + 1)
        h = self.header
        self._v3 = h.version >= 3.0
        self._default_sys = h.sat_system if h.sat_system in "GREJCS" else "G"
        # Per system: list of (column index, observable letter, signal code) for supported types.
        self._cols: dict[str, list[tuple[int, str, str]]] = {}
        self._spans: dict[str, list[tuple[int, int, str, str]]] = {}
        self._sat_ids: dict[str, str] = {}
        ignored: set[str] = set()
        for sys, types in h.obs_types.items():
            src = h.v2_obs_types if not self._v3 else types
            cols = []
            for j, t in enumerate(src):
                t3 = v2_to_v3(sys, t) if not self._v3 else t
                if self._v3 and sys == "C" and h.version < 3.025 and t3[1:2] == "1":
                    t3 = t3[0] + "2" + t3[2:]  # RINEX 3.02 named BeiDou B1I band 1 (3.03+: 2)
                if _readable(t3):
                    cols.append((j, t3[0], t3[1:]))
                elif self._v3:
                    ignored.add(f"{sys}:{t}")
            self._cols[sys] = cols
            # (line, first column, observable, code) of each field, for _put_fast
            self._spans[sys] = [((j // 5, 16 * (j % 5)) if not self._v3 else (0, 3 + 16 * j))
                                + (obs, code) for j, obs, code in cols]
        if not self._v3:
            # one list for every system: a type is unread only when no system has it (C7 is
            # Galileo E5b, no GPS signal, and is read for Galileo satellites)
            ignored = {t for t in h.v2_obs_types
                       if not any(_readable(v2_to_v3(sys, t)) for sys in h.obs_types)}
        if ignored:
            self.rejects.append(Reject(name, h.n_header_lines, "observation types not in the "
                                       f"model, ignored: {' '.join(sorted(ignored))}"))
        self._ntypes = len(h.v2_obs_types)

    def _reject(self, no: int, reason: str) -> None:
        self.rejects.append(Reject(self.name, no, reason))

    def __iter__(self) -> Iterator[Epoch]:
        return self._iter_v3() if self._v3 else self._iter_v2()

    # --- shared -----------------------------------------------------------------------------
    def _put(self, so: SatObs, cols: list[tuple[int, str, str]], text_of, no: int) -> None:
        """The observations of one satellite record; a damaged field (not a number, an LLI or
        signal-strength column that is not a digit) loses only its observation, counted in
        ``rejects`` with the line: an LLI that cannot be read may hide a cycle slip."""
        for j, obs, code in cols:
            f = text_of(j)
            v = f[:14].strip()
            if not v:
                continue
            try:
                val = obs_value(v)
            except ValueError as e:
                self._reject(no, f"{so.sat} {obs}{code}: {e}: observation skipped")
                continue
            lli, ssi_v = flag_digit(f[14:15]), flag_digit(f[15:16])
            if lli is None or ssi_v is None:
                what, ch = ("LLI", f[14:15]) if lli is None else ("signal strength", f[15:16])
                self._reject(no, f"{so.sat} {obs}{code}: damaged {what} field {ch!r} (not a digit): "
                                 "observation skipped")
                continue
            sig = so.signals.get(code)
            if sig is None:
                sig = so.signals[code] = SignalObs(code)
            if obs == "C":
                sig.pr = val
            elif obs == "L":
                sig.cp = val
                sig.lli = lli
            elif obs == "D":
                sig.dop = val
            else:
                sig.cn0 = val
            if obs == "L" or sig.ssi == 0:
                sig.ssi = ssi_v or sig.ssi

    def _put_fast(self, so: SatObs, spans: list[tuple[int, int, str, str]], lines,
                  first: int = 0) -> bool:
        """:meth:`_put` for a record whose ``lines`` (from column ``first``) hold nothing but
        blanks, digits, signs and points (nearly every record), without its per-field checks:
        False, with nothing stored, when a field is not a number or a flag not a digit, and
        _put must judge it. Reading RINEX field by field was most of the reading time of a
        multi-GNSS log."""
        for ln in lines:
            if ln[first:].translate(_RECORD_CHARS):
                return False
        signals = so.signals
        try:
            for k, c, obs, code in spans:
                ln = lines[k]
                v = ln[c:c + 14].strip()
                if not v:
                    continue
                val = float(v)
                lli = _FLAG[ln[c + 14:c + 15]]
                ssi_v = _FLAG[ln[c + 15:c + 16]]
                # _put's storing, kept inline on purpose: this loop runs once per field of every
                # record, and the fast path exists only for its speed
                sig = signals.get(code)
                if sig is None:
                    sig = signals[code] = SignalObs(code)
                if obs == "C":
                    sig.pr = val
                elif obs == "L":
                    sig.cp = val
                    sig.lli = lli
                elif obs == "D":
                    sig.dop = val
                else:
                    sig.cn0 = val
                if obs == "L" or sig.ssi == 0:
                    sig.ssi = ssi_v or sig.ssi
        except (ValueError, KeyError):
            signals.clear()
            return False
        return True

    def _sat_id(self, text: str) -> str:
        sat = self._sat_ids.get(text)
        if sat is None:
            sat = sat_id(text, self._default_sys)  # ValueError for the caller
            if len(self._sat_ids) < 4096:
                self._sat_ids[text] = sat
        return sat

    def _new_sat(self, sat: str) -> SatObs:
        return SatObs(sat, glo_fcn=self.header.glo_fcn.get(sat) if sat[0] == "R" else None)

    def _skip_records(self, n: int, what: str, no: int) -> None:
        for _ in range(n):
            if self._lines.next() is None:
                self._reject(no, f"{what} at line {no}: file ends inside its {n} records")
                return

    def _epoch_time(self, d):
        return to_gpst(d, self.header.time_system)

    # --- RINEX 3 ----------------------------------------------------------------------------
    def _iter_v3(self) -> Iterator[Epoch]:
        while (item := self._lines.next()) is not None:
            no, line = item
            if not line.strip():
                continue
            if not line.startswith(">"):
                self._reject(no, f"expected an epoch line '>', got {line[:20]!r}: skipped")
                continue
            try:
                if _is_event(line, 31, 32, 35):
                    self._skip_special(int(line[31]), int(line[32:35]), no)
                    continue
                if not _V3_EPOCH.match(line):
                    raise ValueError("columns do not match '> yyyy mm dd hh mm ss.sssssss  f nnn'")
                flag, nsat = int(line[31]), int(line[32:35])
                d = parse_datetime(int(line[2:6]), int(line[7:9]), int(line[10:12]),
                                   int(line[13:15]), int(line[16:18]), float(line[18:29]))
                # the clock offset (F15.12, columns 42-56) read as the number after the count:
                # a line whose count came a column early has it there too (text after it,
                # past a blank, is passed over)
                clk = (line[35:].split() or ("",))[0]
                ep = Epoch(self._epoch_time(d), flag=flag,
                           clock_offset_s=float(clk) if clk else math.nan, source="RINEX")
            except ValueError as e:
                self._reject(no, f"bad epoch line: {e}")
                continue
            for k in range(nsat):
                sitem = self._lines.next()
                if sitem is None or sitem[1].startswith(">"):
                    self._reject(no, f"truncated epoch: {k} of {nsat} satellites present")
                    if sitem is not None:
                        self._lines.push(sitem)
                    break
                sno, sline = sitem
                try:
                    sat = self._sat_id(sline[0:3])
                except ValueError as e:
                    self._reject(sno, f"{e}: satellite line skipped")
                    continue
                cols = self._cols.get(sat[0])
                if cols is None:
                    self._reject(sno, f"{sat}: system {sat[0]} has no SYS / # / OBS TYPES")
                    continue
                so = self._new_sat(sat)
                if not self._put_fast(so, self._spans[sat[0]], (sline,), 3):
                    self._put(so, cols, lambda j: sline[3 + 16 * j:19 + 16 * j].ljust(16), sno)
                if so.signals:
                    ep.sats[sat] = so
            yield ep

    def _skip_special(self, flag: int, nsat: int, no: int) -> None:
        if flag == 6:
            self.slip_records += 1
            self._skip_records(nsat, "cycle-slip record (flag 6)", no)
        elif flag <= 5:
            self.events += 1
            self._skip_records(nsat, f"event (flag {flag})", no)
        else:
            raise ValueError(f"epoch flag {flag} undefined")

    # --- RINEX 2 ----------------------------------------------------------------------------
    def _iter_v2(self) -> Iterator[Epoch]:
        nlines = max(1, math.ceil(self._ntypes / 5))
        while (item := self._lines.next()) is not None:
            no, line = item
            if not line.strip():
                continue
            try:
                if _is_event(line, 28, 29, 32):
                    self._skip_special(int(line[28]), int(line[29:32]), no)
                    continue
                if not _V2_EPOCH.match(line):
                    raise ValueError(f"not an epoch line: {line[:32]!r}")
                flag, nsat = int(line[28]), int(line[29:32])
                sats_txt = line[32:68]
                while len(sats_txt) < 3 * nsat:
                    cont = self._lines.next()
                    if cont is None:
                        raise ValueError("file ends in the satellite list")
                    sats_txt += cont[1][32:68]
                sats = [self._sat_id(sats_txt[3 * k:3 * k + 3]) for k in range(nsat)]
                d = parse_datetime(int(line[1:3]), int(line[4:6]), int(line[7:9]),
                                   int(line[10:12]), int(line[13:15]), float(line[15:26]))
                clk = line[68:80].strip()
                ep = Epoch(self._epoch_time(d), flag=flag,
                           clock_offset_s=float(clk) if clk else math.nan, source="RINEX")
            except ValueError as e:
                self._reject(no, f"bad epoch line ({e}): skipped, resynchronising")
                continue
            truncated = False
            for k, sat in enumerate(sats):
                rec: list[str] = []
                first_no = None
                for _ in range(nlines):
                    oitem = self._lines.next()
                    if oitem is None or _V2_EPOCH.match(oitem[1]):
                        if oitem is not None:
                            self._lines.push(oitem)
                        truncated = True
                        break
                    first_no = first_no or oitem[0]
                    rec.append(oitem[1])
                if truncated:
                    self._reject(no, f"truncated epoch: {k} of {nsat} satellites complete")
                    break
                cols = self._cols.get(sat[0])
                if cols is None:
                    self._reject(first_no, f"{sat}: system {sat[0]} not supported in RINEX 2")
                    continue
                so = self._new_sat(sat)
                if not self._put_fast(so, self._spans[sat[0]], rec):

                    def text_of(j: int, rec=rec) -> str:
                        ln = rec[j // 5]
                        c = 16 * (j % 5)
                        return ln[c:c + 16].ljust(16)

                    self._put(so, cols, text_of, first_no)
                if so.signals:
                    ep.sats[sat] = so
            yield ep


def iter_rinex_obs(lines: Iterable[str], name: str = "<stream>") -> Iterator[Epoch]:
    """Epochs of a RINEX observation text stream, one at a time (header parsed first).
    Use :class:`RinexObsReader` directly to also get the header and rejects."""
    yield from RinexObsReader(lines, name)


def read_rinex_obs(path: str | os.PathLike) -> RinexObsFile:
    """Read a whole RINEX 2.10/2.11/3.0x observation file.

    OSError if unreadable (names the file); ValueError if it is not a RINEX observation file."""
    name = str(path)
    reader = RinexObsReader(read_lines(path), name)
    epochs = list(reader)
    return RinexObsFile(name, reader.header, epochs, reader.rejects, reader.events,
                        reader.slip_records)
