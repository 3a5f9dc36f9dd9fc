"""Everything read from one log (:class:`LogData`), filled by :func:`collect` from the
decoded objects of any reader (binary stream or RINEX)."""
from __future__ import annotations

from dataclasses import dataclass, field

from gnss.io.events import Problem, ReceiverInfo, ReceiverPvt, RelPosNed, StationInfo
from gnss.io.framing import Reject
from gnss.io.sources import SourceReport
from gnss.models.ephemeris import (EphemerisStore, GlonassEphemeris, KeplerEphemeris, KlobucharParams,
                                   UtcParams)
from gnss.obs import Epoch
from gnss.time import GPSTime


@dataclass
class LogData:
    """Everything read from one log. Times GPST; positions ECEF [m].

    ``epochs`` are those of one observation source, the richest (:mod:`gnss.io.sources`);
    ``sources`` reports every source found (the used one first) and ``source_epochs`` holds
    each source's epochs by name (:meth:`use_source` switches). ``receiver``: the receiver's
    own description (UBX MON-VER), if the log has one."""

    path: str
    format: str
    size: int = 0
    epochs: list[Epoch] = field(default_factory=list)
    nav: EphemerisStore = field(default_factory=EphemerisStore)
    stations: dict[int, StationInfo] = field(default_factory=dict)
    # (GPST [s] of the last epoch decoded before it, or None; station ID; ECEF [m]) of every
    # station position record that differs from the one before it: a stream that switches
    # stations (an NTRIP nearest-station mount) changes position part-way
    station_positions: list[tuple[float | None, int, tuple]] = field(default_factory=list)
    station_receivers: list[str] = field(default_factory=list)   # receiver types named, in order
    pvt: list[ReceiverPvt] = field(default_factory=list)
    relpos: list[RelPosNed] = field(default_factory=list)
    messages: dict[str, int] = field(default_factory=dict)
    rejects: list[Reject] = field(default_factory=list)
    problems: list[Problem] = field(default_factory=list)
    time_hint: GPSTime | None = None
    sources: list[SourceReport] = field(default_factory=list)
    source_epochs: dict[str, list[Epoch]] = field(default_factory=dict)
    receiver: ReceiverInfo | None = None

    @property
    def source(self) -> SourceReport | None:
        """The source whose epochs are in ``epochs``."""
        return next((r for r in self.sources if r.used), None)

    @property
    def doppler_usable(self) -> bool:
        """Whether the used source's Doppler agrees with its carrier phase (slip tests may
        use it); True when unchecked."""
        src = self.source
        return src is None or src.doppler.usable

    def use_source(self, name: str) -> None:
        """Hand on the epochs of source ``name`` (one of ``sources``) instead of the
        richest; ValueError naming the sources if there is none of that name."""
        if name not in self.source_epochs:
            raise ValueError(f"{self.path}: no observation source {name!r} (sources: "
                             f"{', '.join(r.name for r in self.sources) or 'none'})")
        self.epochs = self.source_epochs[name]
        for r in self.sources:
            r.used = r.name == name

    @property
    def rejected_bytes(self) -> int:
        return sum(r.length for r in self.rejects)

    def left_out(self) -> str:
        """'' or what reading the log left out: bytes not decoded and records skipped,
        counted, with the first of each (what a command says so that nothing is lost
        silently; ``coopland info`` lists every one). Findings about the whole log (several
        observation sources, Doppler: offset < 0) lose no data and are not counted."""
        parts = []
        if self.rejects:
            first, n = self.rejects[0], len(self.rejects)
            where = f"{n} ranges, the first {first.length} at" if n > 1 else "at"
            parts.append(f"{self.rejected_bytes} bytes not decoded ({where} offset "
                         f"{first.offset}: {first.reason})")
        probs = [pr for pr in self.problems if pr.offset >= 0]
        if probs:
            parts.append(f"{len(probs)} problem{'s' if len(probs) != 1 else ''} "
                         f"(first: {probs[0].reason})")
        return "; ".join(parts)

    def base_positions(self) -> list[tuple[float | None, int | None, tuple]]:
        """The station position over the log: [(GPST [s] after which it holds (None: from
        the start), station ID, ECEF [m])]: the first record's, then each change as the stream
        sent it (what ``coopland live`` applies as it arrives); [(None, None, station_ecef)]
        for a log with one position (RINEX APPROX POSITION), [] without one."""
        out: list[tuple[float | None, int | None, tuple]] = []
        for t, sid, ecef in self.station_positions:
            if t is None or not out:   # sent before the first epoch: the start's, the last such
                out[:1] = [(None, sid, ecef)]
            else:
                out.append((t, sid, ecef))
        if not out and self.station_ecef is not None:
            out.append((None, None, self.station_ecef))
        return out

    @property
    def station_ecef(self) -> tuple[float, float, float] | None:
        for st in self.stations.values():
            if st.ecef is not None:
                return st.ecef
        return None

    def dataframe(self):
        from gnss.obs import epochs_to_dataframe

        return epochs_to_dataframe(self.epochs)


def collect(obj, data: LogData) -> None:
    """File one decoded object into ``data``."""
    if isinstance(obj, Epoch):
        data.epochs.append(obj)
    elif isinstance(obj, (KeplerEphemeris, GlonassEphemeris)):
        data.nav.add(obj)
    elif isinstance(obj, KlobucharParams):
        if obj.source.startswith("BDS"):
            data.nav.iono_bds = obj
        else:
            data.nav.iono = obj
    elif isinstance(obj, UtcParams):
        data.nav.utc = obj
    elif isinstance(obj, StationInfo):
        data.stations[obj.station_id] = obj
        if obj.ecef is not None and (not data.station_positions
                                     or data.station_positions[-1][2] != tuple(obj.ecef)):
            data.station_positions.append((data.epochs[-1].time.seconds if data.epochs else None,
                                           obj.station_id, tuple(obj.ecef)))
        if obj.receiver and obj.receiver.strip() and obj.receiver not in data.station_receivers:
            data.station_receivers.append(obj.receiver)
    elif isinstance(obj, ReceiverPvt):
        data.pvt.append(obj)
    elif isinstance(obj, RelPosNed):
        data.relpos.append(obj)
    elif isinstance(obj, ReceiverInfo):
        data.receiver = obj
