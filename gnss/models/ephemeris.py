"""Broadcast navigation data: ephemerides, ionosphere and UTC parameters, and their store.

Every time here is GPST (:class:`gnss.time.GPSTime`): decoders convert BDT and GLONASS time when
they build these objects, so orbit code never needs to know the source time scale.
Angles are in radians (not semicircles), distances in metres, clock terms in seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from gnss.time import GPSTime


@dataclass(frozen=True, slots=True)
class KeplerEphemeris:
    """GPS / QZSS LNAV, Galileo I/NAV-F/NAV, BeiDou D1/D2 broadcast ephemeris.

    ``toe``/``toc`` are GPST. For BeiDou the source BDT values were shifted by +14 s, and
    ``toe.tow`` is therefore not the broadcast BDT toe: use ``toe_sys`` [s of the system week]
    for the broadcast value. ``tgd`` [s]: GPS/QZSS TGD, Galileo BGD(E1,E5a), BeiDou TGD1 (B1I);
    ``tgd2`` [s]: Galileo BGD(E1,E5b), BeiDou TGD2 (B2I), NaN elsewhere.
    ``iode`` identifies the issue (GPS IODE, Galileo IODnav, BeiDou AODE or toe-derived).
    ``health``: 0 = healthy (system-specific bits otherwise). ``ura_m``: accuracy [m] (GPS URA,
    Galileo SISA, BeiDou URA), NaN if unknown. ``fit_h``: fit interval [h].
    """

    sat: str
    iode: int
    iodc: int
    toe: GPSTime
    toc: GPSTime
    toe_sys: float
    sqrt_a: float
    e: float
    i0: float
    omega0: float
    omega: float
    m0: float
    delta_n: float
    idot: float
    omega_dot: float
    cuc: float
    cus: float
    crc: float
    crs: float
    cic: float
    cis: float
    af0: float
    af1: float
    af2: float
    tgd: float = 0.0
    tgd2: float = math.nan
    health: int = 0
    ura_m: float = math.nan
    fit_h: float = 4.0
    source: str = ""        # e.g. "RTCM 1019", "UBX SFRBX", "RINEX"
    data_source: int = 0    # Galileo data-source bits (I/NAV 517 / F/NAV 258); 0 elsewhere

    @property
    def system(self) -> str:
        return self.sat[0]

    @property
    def is_beidou_geo(self) -> bool:
        """BeiDou GEO satellites (C01-C05, C59-C63) need the special orbit rotation."""
        if self.sat[0] != "C":
            return False
        prn = int(self.sat[1:])
        return prn <= 5 or prn >= 59


@dataclass(frozen=True, slots=True)
class GlonassEphemeris:
    """GLONASS broadcast ephemeris (state vector in PZ-90.11 ECEF at ``toe``).

    ``pos`` [m], ``vel`` [m/s], ``acc`` [m/s^2] luni-solar acceleration. ``toe``/``tof`` in GPST.
    ``taun`` [s] satellite clock bias (t_sys = t_sv + taun - gamn (t - toe) in RTKLIB convention:
    clock correction dts = -taun + gamn (t - toe)). ``gamn`` relative frequency bias [-].
    ``dtaun`` [s] L1/L2 delay difference. ``fcn``: frequency channel number -7..+6.
    ``iode``: tb index (7 bits) identifying the issue.
    """

    sat: str
    iode: int
    fcn: int
    toe: GPSTime
    tof: GPSTime
    pos: tuple[float, float, float]
    vel: tuple[float, float, float]
    acc: tuple[float, float, float]
    taun: float
    gamn: float
    dtaun: float = 0.0
    health: int = 0
    age_d: int = 0
    source: str = ""

    @property
    def system(self) -> str:
        return "R"


Ephemeris = KeplerEphemeris | GlonassEphemeris


@dataclass(frozen=True, slots=True)
class KlobucharParams:
    """GPS (or BeiDou) broadcast ionosphere model: alpha [s, s/sc, s/sc^2, s/sc^3], beta [s ...]."""

    alpha: tuple[float, float, float, float]
    beta: tuple[float, float, float, float]
    source: str = ""


@dataclass(frozen=True, slots=True)
class UtcParams:
    """GPS-UTC relation: UTC = GPST - (dt_ls + a0 + a1 (t - tot)) [s]."""

    a0: float
    a1: float
    tot: float       # reference time of week [s]
    wnt: int         # reference week (full GPS week)
    dt_ls: int       # current leap seconds
    wn_lsf: int      # week of the future leap second (full)
    dn: int          # day number of the future leap second
    dt_lsf: int      # future leap seconds
    source: str = ""


# Validity limits (RTKLIB's MAXDTOE* defaults) [s].
MAX_AGE_S = {"G": 7200.0, "J": 7200.0, "E": 14400.0, "C": 21600.0, "R": 1800.0, "S": 360.0,
             "I": 7200.0}


@dataclass
class EphemerisStore:
    """All navigation data decoded so far, keyed by satellite and issue of data.

    ``add`` keeps the first copy of an issue (sat, iode, toe, Galileo data source); the same IODE
    with another toe is another issue (IODE reuse across days). ``select`` picks the healthy ephemeris whose toe is
    nearest ``t`` within the system's age limit.
    """

    ephs: dict[str, dict[tuple[int, float], Ephemeris]] = field(default_factory=dict)
    iono: KlobucharParams | None = None
    iono_bds: KlobucharParams | None = None
    utc: UtcParams | None = None

    @staticmethod
    def key(eph: Ephemeris) -> tuple[int, float, int]:
        """Identity of an issue within its satellite: (iode, toe [s], Galileo data source).
        Galileo I/NAV and F/NAV of one IODnav differ in clock terms (E1/E5b vs E1/E5a)."""
        return (eph.iode, round(eph.toe.seconds, 3), getattr(eph, "data_source", 0))

    def find(self, sat: str, iode: int, toe: GPSTime) -> list[Ephemeris]:
        """Every stored issue of ``sat`` with this IODE and toe (any Galileo data source)."""
        return [e for k, e in self.ephs.get(sat, {}).items()
                if k[0] == iode and abs(k[1] - toe.seconds) < 1e-3]

    def add(self, eph: Ephemeris) -> bool:
        """Store ``eph``; True if it was new."""
        per_sat = self.ephs.setdefault(eph.sat, {})
        key = self.key(eph)
        if key in per_sat:
            return False
        per_sat[key] = eph
        return True

    def select(self, sat: str, t: GPSTime, allow_unhealthy: bool = False,
               max_age_s: float | None = None) -> Ephemeris | None:
        cands = self.ephs.get(sat)
        if not cands:
            return None
        limit = MAX_AGE_S.get(sat[0], 7200.0) if max_age_s is None else max_age_s
        best, best_key = None, (math.inf, 0)
        for eph in cands.values():
            if eph.health and not allow_unhealthy:
                continue
            dt = abs(t - eph.toe)
            # at equal age prefer Galileo I/NAV (E1/E5b clock, the E1 user's) over F/NAV
            key = (dt, 1 if getattr(eph, "data_source", 0) & 0x2 else 0)
            if dt <= limit and key < best_key:
                best, best_key = eph, key
        return best

    def all(self) -> list[Ephemeris]:
        return [e for per in self.ephs.values() for e in per.values()]

    def __len__(self) -> int:
        return sum(len(v) for v in self.ephs.values())

    def satellites(self) -> list[str]:
        return sorted(self.ephs)

    def coverage_gap(self, t0: GPSTime, t1: GPSTime, systems: str, span: str = "") -> str:
        """'' when some ephemeris of the observed ``systems`` (letters) is within its age
        limit of an observation time in [t0, t1] (health not asked); else why not, naming
        what the store holds (``span``: how to name [t0, t1] in it; default "observations
        T0 .. T1 GPST"). Catches the navigation file of another day or another
        constellation, which otherwise leaves every epoch unsolved without a word why."""
        mine = [e for sys in systems for sat, per in self.ephs.items() if sat[0] == sys
                for e in per.values()]
        lo, hi = t0.seconds, t1.seconds
        for e in mine:
            limit = MAX_AGE_S.get(e.sat[0], 7200.0)
            if lo - limit <= e.toe.seconds <= hi + limit:
                return ""
        span = span or f"observations {t0.iso()} .. {t1.iso()} GPST"
        if not len(self):
            return f"no ephemerides ({span})"
        from gnss.obs import system_list

        if not mine:
            return (f"the {len(self)} ephemerides are of {system_list(s[0] for s in self.ephs)} "
                    f"only, the {span} of {system_list(systems)}")
        toes = sorted(e.toe.seconds for e in mine)
        a, b = GPSTime.from_seconds(toes[0]), GPSTime.from_seconds(toes[-1])
        names = system_list(e.sat[0] for e in mine)
        return (f"none of the {len(mine)} {names} ephemerides is within its age limit of the "
                f"{span}: their reference times are {a.iso()} .. {b.iso()} GPST "
                "(navigation data of another day?)")

    def merge(self, other: "EphemerisStore") -> None:
        for e in other.all():
            self.add(e)
        self.iono = self.iono or other.iono
        self.iono_bds = self.iono_bds or other.iono_bds
        self.utc = self.utc or other.utc

    def latest_week(self) -> int | None:
        """GPS week of the newest ephemeris, for dating MSM epochs that carry no week."""
        weeks = [e.toe.week for e in self.all()]
        return max(weeks) if weeks else None

