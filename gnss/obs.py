"""The one observation model every reader (UBX, RTCM3, RINEX, simulator) produces.

Satellites are named RINEX-style: system letter + two-digit PRN ("G05", "R12", "E30", "C23",
"J02", "S28"). Signals are RINEX 3 codes without the observable letter ("1C", "2W", "5Q", "7Q",
"2I"); the RINEX observation type is the observable letter + code (C1C, L1C, D1C, S1C).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Iterable, Iterator

from gnss.time import GPSTime

NAN = math.nan
SYSTEMS = "GREJCSI"  # GPS, GLONASS, Galileo, QZSS, BeiDou, SBAS, NavIC
SYSTEM_NAMES = {"G": "GPS", "R": "GLONASS", "E": "Galileo", "J": "QZSS", "C": "BeiDou",
                "S": "SBAS", "I": "NavIC"}

# RINEX LLI bits.
LLI_SLIP = 1         # loss of lock / possible cycle slip since the previous epoch
LLI_HALF_CYCLE = 2   # half-cycle ambiguity not resolved (phase may be off by 0.5 cycle)

CLIGHT = 299792458.0

# Carrier frequency [Hz] by system and the band digit of the signal code.
_FREQ = {
    "G": {"1": 1575.42e6, "2": 1227.60e6, "5": 1176.45e6},
    "J": {"1": 1575.42e6, "2": 1227.60e6, "5": 1176.45e6, "6": 1278.75e6},
    "E": {"1": 1575.42e6, "5": 1176.45e6, "7": 1207.140e6, "8": 1191.795e6, "6": 1278.75e6},
    "C": {"2": 1561.098e6, "1": 1575.42e6, "5": 1176.45e6, "7": 1207.140e6, "6": 1268.52e6,
          "8": 1191.795e6},
    "S": {"1": 1575.42e6, "5": 1176.45e6},
    "I": {"5": 1176.45e6, "9": 2492.028e6},
}
_GLO_F1, _GLO_DF1 = 1602.0e6, 0.5625e6
_GLO_F2, _GLO_DF2 = 1246.0e6, 0.4375e6


def carrier_frequency(sat: str, code: str, glo_fcn: int | None = None) -> float:
    """Carrier frequency [Hz] of signal ``code`` on ``sat``; NaN if unknown (GLONASS FDMA
    signals need the frequency channel number ``glo_fcn``, -7..+6)."""
    sys, band = sat[0], code[0]
    if sys == "R":
        if band in "12":
            if glo_fcn is None:
                return NAN
            return (_GLO_F1 + glo_fcn * _GLO_DF1) if band == "1" else (_GLO_F2 + glo_fcn * _GLO_DF2)
        return {"3": 1202.025e6, "4": 1600.995e6, "6": 1248.06e6}.get(band, NAN)
    return _FREQ.get(sys, {}).get(band, NAN)


@lru_cache(maxsize=1024, typed=True)  # called per signal by the decoders; a few hundred names
def sat_name(system: str, prn: int) -> str:
    return f"{system}{prn:02d}"


@dataclass(slots=True)
class SignalObs:
    """One signal of one satellite at one epoch.

    Units: pseudorange ``pr`` [m], carrier phase ``cp`` [cycles], Doppler ``dop`` [Hz]
    (positive when approaching, RINEX convention), ``cn0`` [dB-Hz], ``lock_s`` lock time [s]
    (a lower bound; NaN if unknown). ``lli`` carries RINEX LLI bits (LLI_SLIP, LLI_HALF_CYCLE).
    ``ssi`` is the RINEX signal strength indicator (1..9, 0 unknown).
    Standard deviations are in the same units as their observable; NaN where not given.
    """

    code: str
    pr: float = NAN
    cp: float = NAN
    dop: float = NAN
    cn0: float = NAN
    lock_s: float = NAN
    lli: int = 0
    pr_std: float = NAN
    cp_std: float = NAN
    dop_std: float = NAN
    ssi: int = 0  # RINEX signal strength indicator 1..9 (0 = not given), kept for round trips

    @property
    def slip(self) -> bool:
        return bool(self.lli & LLI_SLIP)

    @property
    def half_cycle(self) -> bool:
        return bool(self.lli & LLI_HALF_CYCLE)


@dataclass(slots=True)
class SatObs:
    """All signals of one satellite at one epoch, keyed by signal code."""

    sat: str
    signals: dict[str, SignalObs] = field(default_factory=dict)
    glo_fcn: int | None = None  # GLONASS frequency channel number, where known

    @property
    def system(self) -> str:
        return self.sat[0]


@dataclass(slots=True)
class Epoch:
    """Observations of one receiver at one instant of reception (GPST).

    ``flag`` is the RINEX epoch flag (0 ok, 1 power failure since the previous epoch).
    ``clock_offset_s`` is the receiver clock offset where the receiver reports it applied.
    ``station_id`` identifies the RTCM reference station, or None.
    """

    time: GPSTime
    sats: dict[str, SatObs] = field(default_factory=dict)
    flag: int = 0
    clock_offset_s: float = NAN
    station_id: int | None = None
    source: str = ""

    def signal(self, sat: str, code: str) -> SignalObs | None:
        s = self.sats.get(sat)
        return None if s is None else s.signals.get(code)

    def add(self, sat: str, sig: SignalObs, glo_fcn: int | None = None) -> None:
        so = self.sats.get(sat)
        if so is None:
            so = self.sats[sat] = SatObs(sat, glo_fcn=glo_fcn)
        elif glo_fcn is not None and so.glo_fcn is None:
            so.glo_fcn = glo_fcn
        so.signals[sig.code] = sig

    def iter_signals(self) -> Iterator[tuple[str, SignalObs]]:
        for sat, so in self.sats.items():
            for sig in so.signals.values():
                yield sat, sig

    @property
    def n_signals(self) -> int:
        return sum(len(s.signals) for s in self.sats.values())

    @property
    def systems(self) -> set[str]:
        return {s[0] for s in self.sats}


def epochs_to_dataframe(epochs: Iterable[Epoch]):
    """A long-format pandas DataFrame, one row per (epoch, satellite, signal).

    Columns: time (GPST datetime), week, tow, sat, system, code, pr, cp, dop, cn0, lock_s, lli,
    pr_std, cp_std, dop_std, glo_fcn.
    """
    import pandas as pd

    rows = []
    for ep in epochs:
        dt = ep.time.to_datetime()
        for sat, so in ep.sats.items():
            for s in so.signals.values():
                rows.append((dt, ep.time.week, ep.time.tow, sat, sat[0], s.code, s.pr, s.cp, s.dop,
                             s.cn0, s.lock_s, s.lli, s.pr_std, s.cp_std, s.dop_std, so.glo_fcn))
    cols = ["time", "week", "tow", "sat", "system", "code", "pr", "cp", "dop", "cn0", "lock_s",
            "lli", "pr_std", "cp_std", "dop_std", "glo_fcn"]
    return pd.DataFrame(rows, columns=cols)


def observed_systems(epochs: list[Epoch], sample: int = 200) -> str:
    """The system letters of the satellites in ``epochs`` (up to ``sample`` of them, evenly
    spread: a check of what navigation data is needed, not a census)."""
    step = max(1, len(epochs) // sample)
    return "".join(sorted({sat[0] for ep in epochs[::step] for sat in ep.sats}))


def systems_gap(selected: str, observed: str, what: str = "the log has") -> str:
    """'' when the ``selected`` constellations (letters) include one the log ``observed``; else
    why not (a --systems / config ``systems`` that leaves nothing to solve with). ``what``:
    the subject of the observations in the message."""
    if set(selected) & set(observed):
        return ""
    return (f"systems {','.join(selected)} (--systems or the config's systems) selects "
            f"{system_list(selected)}, and {what} observations of {system_list(observed)} only")


def system_list(letters) -> str:
    """'BeiDou, Galileo, GPS' for 'CEG' (sorted by letter); 'none' for none."""
    return ", ".join(SYSTEM_NAMES.get(c, c) for c in sorted(set(letters))) or "none"
