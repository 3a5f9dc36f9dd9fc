"""Reading receiver logs: one entry point for UBX, RTCM3 (mixed with NMEA) and RINEX.

``StreamDecoder`` is the incremental core (bytes in, model objects out) that live streams and
the landing loop drive; ``read_log`` runs it over a file and collects a :class:`LogData`.
"""

from __future__ import annotations

import datetime as _dt
import os
import re
from collections import Counter
from pathlib import Path
from typing import Callable, Iterable

from gnss.io.events import Problem, ReceiverPvt
from gnss.io.framing import RTCM3, UBX, Framer
from gnss.io.logdata import LogData, collect
from gnss.io.rtcm.decoder import RtcmDecoder
from gnss.io.sources import separate
from gnss.io.ubx import NOT_DECODED, UbxDecoder
from gnss.obs import Epoch
from gnss.time import GPSTime

CHUNK = 1 << 16


class StreamDecoder:
    """Incremental decoder of a mixed UBX / RTCM3 / NMEA byte stream.

    ``feed(data)`` returns the objects completed so far: :class:`Epoch`, ephemerides,
    :class:`KlobucharParams`, :class:`UtcParams`, :class:`StationInfo`, :class:`ReceiverPvt`,
    :class:`RelPosNed`. ``finish()`` flushes what is pending at the end of the stream.
    """

    def __init__(self, time_hint: GPSTime | None = None,
                 epoch_timeout_s: float | None = None) -> None:
        """``epoch_timeout_s`` (live streams): close an RTCM epoch whose closing message never
        came after this much wall time without a new message (see :meth:`poll`)."""
        self.framer = Framer()
        self.rtcm = RtcmDecoder(time_hint, epoch_timeout_s)
        self.ubx = UbxDecoder()
        self.nmea_counts: Counter = Counter()
        # the receiver's newest GGA with a position: what a live session sends a network
        # (VRS) caster before it has a solution of its own (tools.live.session)
        self.receiver_gga: str | None = None

    def feed(self, data: bytes) -> list:
        return list(self.feed_iter(data))

    def feed_iter(self, data: bytes):
        """:meth:`feed` as a generator: each object as soon as its frame is decoded, so a
        live reader hands an epoch on before decoding the ephemerides that follow it."""
        yield from self.rtcm.expire()
        for fr in self.framer.feed(data):
            yield from self._frame(fr)

    def poll(self) -> list:
        """Objects completed by the passing of time alone (epochs whose closing message was
        lost): call it when a live source has been silent for a while."""
        return self.rtcm.expire()

    def _frame(self, fr) -> list:
        if fr.kind == RTCM3:
            return self.rtcm.decode(fr.data, fr.offset)
        if fr.kind == UBX:
            res = self.ubx.decode(fr.data, fr.offset)
            if not self.rtcm.clock_exact:  # RAWX / NAV-PVT date RTCM in mixed base logs
                for obj in res:
                    t = getattr(obj, "time", None)
                    if isinstance(obj, (Epoch, ReceiverPvt)) and t is not None:
                        res = res + self.rtcm.external_time(t)
                        break
            return res
        kind = _nmea_type(fr.data)
        self.nmea_counts[kind] += 1
        if kind == "GGA":
            f = fr.data.split(b",")
            if len(f) > 6 and f[6] not in (b"", b"0") and f[2] and f[4]:
                self.receiver_gga = fr.data.decode("ascii", "replace").strip()
        return []

    def finish(self) -> list:
        out: list = []
        for fr in self.framer.finish():
            out.extend(self._frame(fr))
        return out + self.rtcm.flush()

    # ------------------------------------------------------------------------------------
    def message_counts(self) -> dict[str, int]:
        c: dict[str, int] = {}
        for k, v in sorted(self.rtcm.counts.items(), key=lambda kv: str(kv[0])):
            if isinstance(k, int):
                c[f"RTCM {k}"] = v
        for k, v in sorted(self.ubx.counts.items()):
            if not k.startswith("rawx_"):
                c[f"UBX {k}"] = v
        for k, v in sorted(self.nmea_counts.items()):
            c[f"NMEA {k}"] = v
        return c

    def problems(self) -> list[Problem]:
        ps = list(self.rtcm.problems)
        ps += [Problem(o, r) for o, r in self.ubx.problems]
        for name, why in NOT_DECODED.values():
            if self.ubx.counts.get(name):
                ps.append(Problem(-1, f"UBX {name}: {self.ubx.counts[name]} messages not decoded: "
                                      f"{why}"))
        n = self.ubx.counts.get("rawx_phase_std_too_large", 0)
        if n:
            ps.append(Problem(-1, f"RXM-RAWX: {n} carrier phases not used: cpStdev beyond "
                                  f"{'14 (Gen9)' if self.ubx.generation == 9 else '5 (Gen8)'}, "
                                  "the limit of RTKLIB demo5's u-blox decoder"))
        return sorted(ps, key=lambda p: p.offset)


def _nmea_type(sentence: bytes) -> str:
    head = sentence[1:sentence.find(b",")] if b"," in sentence else sentence[1:6]
    text = head.decode("ascii", "replace")
    return text[2:] if len(text) == 5 and not text.startswith("P") else text


_DATE_IN_NAME = re.compile(r"(?<!\d)((?:19|20)\d{2})[-_]?(\d{2})[-_]?(\d{2})(?!\d)")


def time_hint_from_name(path: str | os.PathLike) -> GPSTime | None:
    """A date written in the file name (e.g. GMSD7_20121014.rtcm3) as a time hint, if any."""
    m = _DATE_IN_NAME.search(Path(path).name)
    if not m:
        return None
    try:
        return GPSTime.from_datetime(_dt.datetime(int(m[1]), int(m[2]), int(m[3])))
    except ValueError:
        return None


def _check_path(path: str | os.PathLike) -> Path:
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such file")
    if p.is_dir():
        raise IsADirectoryError(f"{p}: is a directory, not a log file")
    if not os.access(p, os.R_OK):
        raise PermissionError(f"{p}: not readable")
    return p


def read_log(path: str | os.PathLike, time_hint: GPSTime | None = None,
             progress: Callable[[int], None] | None = None) -> LogData:
    """Read a whole UBX / RTCM3 / RINEX log. ``time_hint`` dates MSM streams (default: a date in
    the file name, then the week of decoded ephemerides). ``progress(nbytes)`` is called per
    chunk. Raises OSError for a missing/unreadable path; content problems are reported in the
    returned ``rejects``/``problems``, never raised. A gzip/bzip2/zip file is read unpacked
    (:mod:`gnss.io.compressed`), .Z and Hatanaka (CRINEX) files too with the ``rinex`` extra;
    without it a ValueError names the file and the command that unpacks it."""
    p = _check_path(path)
    from gnss.io.compressed import compression, unpacked

    kind = compression(p)
    if kind is not None:
        with unpacked(p, kind) as inner:
            data = read_log(inner, time_hint or time_hint_from_name(p))
        data.path, data.format = str(p), f"{kind}: {data.format}"
        if progress:
            progress(p.stat().st_size)
        return data
    from gnss.io.rinex import is_rinex

    if is_rinex(p):
        from gnss.io.rinex_log import read_rinex_log

        return split_sources(read_rinex_log(p))
    hint = time_hint or time_hint_from_name(p)
    data = LogData(str(p), "binary", p.stat().st_size, time_hint=hint)
    dec = StreamDecoder(hint)
    with open(p, "rb") as f:
        while chunk := f.read(CHUNK):
            for obj in dec.feed(chunk):
                collect(obj, data)
            if progress:
                progress(len(chunk))
    for obj in dec.finish():
        collect(obj, data)
    data.messages = dec.message_counts()
    data.rejects = list(dec.framer.rejects)
    data.problems = dec.problems()
    kinds = {k for k, v in dec.framer.frame_counts.items() if v}
    data.format = "+".join(sorted(kinds)) if kinds else "unknown"
    if not kinds and data.size:
        data.problems.insert(0, Problem(0, _unknown_format(p)))
    data = split_sources(data)
    if hint is not None and "RTCM3" in kinds:
        return _check_hint(p, data, hint, time_hint is not None, dec.rtcm.first_1013)
    return data


def _unknown_format(p: Path) -> str:
    """Why a log without a single frame was not read."""
    with open(p, "rb") as f:
        head = f.read(4096)
    at = head.find(b"RINEX VERSION / TYPE")
    if at >= 0:
        line = head.count(b"\n", 0, at) + 1
        return (f"the RINEX VERSION / TYPE line is line {line}, not line 1: remove the lines "
                "before it")
    # Android's GnssLogger writes its records as CSV lines tagged by kind, NMEA included
    # ("NMEA,$GPGGA,...*63,<ms>"): the sentences end in a timestamp, not CRLF, so none frames
    if any(line.split(b",", 1)[0] in (b"Raw", b"Fix", b"NMEA", b"Status", b"OrientationDeg")
           for line in head.splitlines()):
        return ("an Android GnssLogger log (CSV records 'Raw,' / 'Fix,' / 'NMEA,'): not a format "
                "coopland reads; convert its Raw measurements to RINEX first (GnssLogger's own "
                "RINEX output, or gnss_lib_py)")
    return ("no UBX, RTCM3, NMEA or RINEX content: not a format coopland reads (convert other "
            "receivers' logs to RINEX first, e.g. with RTKLIB's convbin)")


def split_sources(data: LogData) -> LogData:
    """Keep one observation source in ``data.epochs`` (:func:`gnss.io.sources.separate`), fill
    ``sources``/``source_epochs`` and report several sources and bad Doppler as problems."""
    used, reports, groups, problems = separate(data.epochs)
    data.epochs, data.sources, data.source_epochs = used, reports, groups
    data.problems = problems + data.problems
    return data


def _check_hint(p: Path, data: LogData, hint: GPSTime, explicit: bool, first_1013) -> LogData:
    """The log read with ``hint`` if the log's own dates agree with it (gnss.io.time_hint); else a
    ValueError for a hint the caller gave, or the log re-read with its own date for a hint taken
    from the file name (and a problem saying so)."""
    from gnss.io.time_hint import conflict_message, hint_conflict

    bad = hint_conflict(hint, data.nav, first_1013)
    if bad is None:
        return data
    own, what = bad
    day = lambda t: t.to_datetime().strftime("%Y-%m-%d")  # noqa: E731
    if explicit:
        raise ValueError(conflict_message(str(p), hint, own, what))
    fixed = read_log(p, own)
    fixed.problems.insert(0, Problem(0, f"the date {day(hint)} in the file name contradicts {what} "
                                        f"({own.iso()} GPST): dated by the log instead"))
    return fixed


def iter_log(chunks: Iterable[bytes], time_hint: GPSTime | None = None):
    """Generator over decoded objects of a byte-chunk iterable (a socket, a serial port)."""
    dec = StreamDecoder(time_hint)
    for chunk in chunks:
        yield from dec.feed(chunk)
    yield from dec.finish()
