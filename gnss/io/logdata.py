"""Everything read from one log (:class:`LogData`), filled by :func:`collect` from the
decoded objects of any reader (binary stream or RINEX)."""
from __future__ import annotations

from dataclasses import dataclass, field

from gnss.io.events import Problem, ReceiverPvt, RelPosNed, StationInfo
from gnss.io.framing import Reject
from gnss.models.ephemeris import (EphemerisStore, GlonassEphemeris, KeplerEphemeris, KlobucharParams,
                                   UtcParams)
from gnss.obs import Epoch
from gnss.time import GPSTime


@dataclass
class LogData:
    """Everything read from one log. Times GPST; positions ECEF [m]."""

    path: str
    format: str
    size: int = 0
    epochs: list[Epoch] = field(default_factory=list)
    nav: EphemerisStore = field(default_factory=EphemerisStore)
    stations: dict[int, StationInfo] = field(default_factory=dict)
    pvt: list[ReceiverPvt] = field(default_factory=list)
    relpos: list[RelPosNed] = field(default_factory=list)
    messages: dict[str, int] = field(default_factory=dict)
    rejects: list[Reject] = field(default_factory=list)
    problems: list[Problem] = field(default_factory=list)
    time_hint: GPSTime | None = None

    @property
    def rejected_bytes(self) -> int:
        return sum(r.length for r in self.rejects)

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
    elif isinstance(obj, ReceiverPvt):
        data.pvt.append(obj)
    elif isinstance(obj, RelPosNed):
        data.relpos.append(obj)
