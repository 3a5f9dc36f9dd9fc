"""A synthetic multi-GNSS constellation as broadcast ephemerides, deterministic with a seed.

Each satellite has one reference orbit (Walker-like plane and slot, small eccentricity, harmonic
corrections of broadcast size) and one clock (af0/af1 of real magnitudes). New issues (new IODE,
toe/toc on a grid, every 2 h by default) re-parameterise that same orbit and clock at their toe,
so consecutive issues describe one continuous orbit, as real ones do to decimetres.

Every parameter is quantised to the resolution of its RTCM field (1019 GPS, 1045/1046 Galileo,
1042 BeiDou), so an ephemeris sent through an RTCM encoder and our decoder comes back equal: the
orbit the simulator used is exactly the one the receiver of the stream computes.

GLONASS satellites (optional) are given as :class:`GlonassEphemeris` state vectors at toe
(every 30 min), derived from a Keplerian orbit; they are integrated by :mod:`gnss.models.glonass_orbit`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from gnss.models.ephemeris import EphemerisStore, GlonassEphemeris, KeplerEphemeris
from gnss.models.orbit import MU, OMGE, kepler_states
from gnss.time import BDT_GPST_OFFSET_S, GPSTime, leap_seconds

SC = math.pi  # semicircle -> rad, as the decoders use


def _q(x: float, lsb: float) -> float:
    return round(x / lsb) * lsb


def _q_sc(rad: float, lsb: float) -> float:
    """Quantise an angle [rad] transmitted in semicircles with resolution ``lsb`` [sc]."""
    return round(rad / SC / lsb) * lsb * SC


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


# Field resolutions per system: (toe step s, af0, af1, af2, tgd, crs/crc, cuc/cus/cic/cis,
# iode modulus). From RTCM 10403.3 DF081..DF101 (GPS), DF293..DF313 (Galileo), DF493..DF514 (BDS).
_RES = {
    "G": dict(t=16.0, af0=2.0 ** -31, af1=2.0 ** -43, af2=2.0 ** -55, tgd=2.0 ** -31,
              cr=2.0 ** -5, cu=2.0 ** -29, iode_mod=256),
    "J": dict(t=16.0, af0=2.0 ** -31, af1=2.0 ** -43, af2=2.0 ** -55, tgd=2.0 ** -31,
              cr=2.0 ** -5, cu=2.0 ** -29, iode_mod=256),
    "E": dict(t=60.0, af0=2.0 ** -34, af1=2.0 ** -46, af2=2.0 ** -59, tgd=2.0 ** -32,
              cr=2.0 ** -5, cu=2.0 ** -29, iode_mod=1024),
    "C": dict(t=8.0, af0=2.0 ** -33, af1=2.0 ** -50, af2=2.0 ** -66, tgd=1e-10,
              cr=2.0 ** -6, cu=2.0 ** -31, iode_mod=32),
}
# Angles in semicircles: M0, Omega0, i0, omega 2^-31; delta_n, idot, Omega_dot 2^-43 (all systems).
_ANG, _RATE = 2.0 ** -31, 2.0 ** -43
_E, _SQA = 2.0 ** -33, 2.0 ** -19


@dataclass(frozen=True, slots=True)
class ShellSpec:
    """One constellation shell: ``n_planes`` planes of ``per_plane`` slots at semi-major axis
    ``a_m`` [m] and inclination ``inc_deg``; ``prns`` in slot order; Walker phasing factor."""

    system: str
    prns: tuple[int, ...]
    n_planes: int
    a_m: float
    inc_deg: float
    phasing: int = 1


GPS_SHELL = ShellSpec("G", tuple(range(1, 32)), 6, 26559.7e3, 55.0)
GALILEO_SHELL = ShellSpec("E", (1, 2, 3, 4, 5, 7, 8, 9, 10, 11, 12, 13, 14, 15, 18, 19, 21, 24,
                                25, 26, 27, 30, 31, 33), 3, 29599.8e3, 56.0)
BEIDOU_MEO_SHELL = ShellSpec("C", tuple(range(19, 31)) + tuple(range(32, 38)) + (41, 42, 43, 44,
                                                                                 45, 46),
                             3, 27906.1e3, 55.0)
GLONASS_SHELL = ShellSpec("R", tuple(range(1, 25)), 3, 25508.2e3, 64.8)
# GLONASS frequency channels: antipodal satellites of a plane share a channel.
GLONASS_FCN = {1: 1, 2: -4, 3: 5, 4: 6, 5: 1, 6: -4, 7: 5, 8: 6, 9: -2, 10: -7, 11: 0, 12: -1,
               13: -2, 14: -7, 15: 0, 16: -1, 17: 4, 18: -3, 19: 3, 20: 2, 21: 4, 22: -3, 23: 3,
               24: 2}


@dataclass(frozen=True, slots=True)
class SatelliteModel:
    """Reference orbit and clock of one satellite at ``t_ref`` (GPST seconds since 1980).

    Elements: semi-major axis [m], eccentricity, inclination, node longitude ``omega0_ref`` in
    the broadcast convention at ``t_ref`` (with ``toe_sys_ref`` [s of the system week]),
    argument of perigee, mean anomaly at ``t_ref``; rates [rad/s]; harmonic terms as broadcast.
    Clock: bias ``af0`` [s] and drift ``af1`` [s/s] at ``t_ref``; ``tgd``/``tgd2`` [s].
    """

    sat: str
    a: float
    e: float
    i0: float
    omega0_ref: float
    toe_sys_ref: float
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
    tgd: float
    tgd2: float
    t_ref: float
    iode0: int
    fcn: int = 0


def _grid_shift(sys: str, t: GPSTime) -> float:
    """Offset [s] of the system's toe grid from GPST multiples of the interval: BeiDou toes are
    round in BDT; GLONASS tb must be an odd quarter hour of Moscow time (tb 1..95, never 0)."""
    if sys == "C":
        return BDT_GPST_OFFSET_S
    if sys == "R":
        return float((900 + leap_seconds(t.to_datetime()) - 10800) % 1800)
    return 0.0


def _system_toe_tow(sys: str, t: GPSTime) -> float:
    """toe in the system's own week seconds (BDT for BeiDou)."""
    return (t - BDT_GPST_OFFSET_S).tow if sys == "C" else t.tow


@dataclass
class Constellation:
    """A deterministic synthetic constellation.

    ``satellites`` maps names ("G05") to their :class:`SatelliteModel`. ``issue_interval_s``:
    spacing of ephemeris issues (toe grid; 7200 s, GLONASS 1800 s). Use :meth:`ephemeris` for the
    issue in force at a time, :meth:`store` for every issue over an interval.
    """

    satellites: dict[str, SatelliteModel]
    epoch: GPSTime
    issue_interval_s: float = 7200.0
    glonass_interval_s: float = 1800.0
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def sats(self) -> list[str]:
        return sorted(self.satellites)

    def issue_toe(self, sat: str, t: GPSTime) -> GPSTime:
        """toe (GPST) of the issue in force at ``t``: the grid point nearest ``t`` (what
        ``EphemerisStore.select`` picks when every issue is known). BeiDou's grid is in BDT."""
        step = self.glonass_interval_s if sat[0] == "R" else self.issue_interval_s
        shift = _grid_shift(sat[0], t)
        s = t.seconds - shift
        return GPSTime.from_seconds(round(s / step) * step + shift)

    def ephemeris(self, sat: str, t: GPSTime) -> KeplerEphemeris | GlonassEphemeris:
        """The broadcast ephemeris of ``sat`` whose toe is nearest ``t``."""
        toe = self.issue_toe(sat, t)
        key = (sat, toe.seconds)
        hit = self._cache.get(key)
        if hit is None:
            m = self.satellites[sat]
            hit = self._cache[key] = (_glonass_issue(m, toe) if sat[0] == "R"
                                      else _kepler_issue(m, toe, self.issue_interval_s))
        return hit

    def store(self, t0: GPSTime, t1: GPSTime, systems: str | None = None) -> EphemerisStore:
        """An :class:`EphemerisStore` with every issue whose toe is nearest some time in
        [t0, t1], for the satellites of ``systems`` (all by default)."""
        st = EphemerisStore()
        for sat in self.sats:
            if systems is not None and sat[0] not in systems:
                continue
            step = self.glonass_interval_s if sat[0] == "R" else self.issue_interval_s
            for dt in np.append(np.arange(0.0, max(t1 - t0, 0.0), step / 2), t1 - t0):
                st.add(self.ephemeris(sat, t0 + float(dt)))
        return st


def _kepler_issue(m: SatelliteModel, toe: GPSTime, interval_s: float,
                  system: str | None = None) -> KeplerEphemeris:
    """The issue with reference time ``toe`` of satellite model ``m``: mean elements carried
    from ``t_ref`` to toe, then quantised to the broadcast resolution of ``system`` (default
    the satellite's; GLONASS borrows GPS's constants for its reference orbit)."""
    sys = system or m.sat[0]
    r = _RES[sys]
    dt = toe.seconds - m.t_ref
    toe_sys = _system_toe_tow(sys, toe)
    mu, omge = MU[sys], OMGE[sys]
    n = math.sqrt(mu / m.a ** 3) + m.delta_n
    # Node: om(t) = Omega0 + (Odot - omge)(t - toe) - omge toe_sys must equal the reference's.
    omega0 = _wrap(m.omega0_ref + m.omega_dot * dt - omge * (dt + m.toe_sys_ref - toe_sys))
    k = int(round(dt / interval_s))
    iode = (m.iode0 + k) % r["iode_mod"]
    iodc = iode if sys != "G" else (iode + 256 * (m.iode0 % 4)) % 1024
    af0 = _q(m.af0 + m.af1 * dt, r["af0"])
    return KeplerEphemeris(
        sat=m.sat, iode=iode, iodc=iodc, toe=toe, toc=toe, toe_sys=toe_sys,
        sqrt_a=_q(math.sqrt(m.a), _SQA), e=_q(m.e, _E), i0=_q_sc(m.i0 + m.idot * dt, _ANG),
        omega0=_q_sc(omega0, _ANG), omega=_q_sc(_wrap(m.omega), _ANG),
        m0=_q_sc(_wrap(m.m0 + n * dt), _ANG), delta_n=_q_sc(m.delta_n, _RATE),
        idot=_q_sc(m.idot, _RATE), omega_dot=_q_sc(m.omega_dot, _RATE),
        cuc=_q(m.cuc, r["cu"]), cus=_q(m.cus, r["cu"]), crc=_q(m.crc, r["cr"]),
        crs=_q(m.crs, r["cr"]), cic=_q(m.cic, r["cu"]), cis=_q(m.cis, r["cu"]),
        af0=af0, af1=_q(m.af1, r["af1"]), af2=0.0, tgd=_q(m.tgd, r["tgd"]),
        tgd2=_q(m.tgd2, r["tgd"]) if sys in "EC" else math.nan, health=0,
        ura_m={"G": 2.4, "J": 2.4, "E": 3.12, "C": 2.4}[sys], fit_h=4.0, source="simulated",
        data_source=517 if sys == "E" else 0)


def galileo_fnav(eph: KeplerEphemeris) -> KeplerEphemeris:
    """The F/NAV (1045) counterpart of a simulated I/NAV ephemeris: its clock is referenced to
    E1/E5a, so af0 differs by BGD(E1,E5a) - BGD(E1,E5b) (Galileo OS SIS ICD 5.1.5)."""
    if eph.sat[0] != "E":
        raise ValueError(f"{eph.sat}: F/NAV exists for Galileo only")
    return replace(eph, af0=eph.af0 + eph.tgd - eph.tgd2, tgd2=math.nan, data_source=258)


def _glonass_issue(m: SatelliteModel, toe: GPSTime) -> GlonassEphemeris:
    """State vector at toe from the Keplerian reference orbit (ECEF, rotating frame)."""
    eph = _kepler_issue(m, toe, 1800.0, system="G")
    pos, vel, _, _ = kepler_states([eph], toe)
    dt = toe.seconds - m.t_ref
    taun = _q(-(m.af0 + m.af1 * dt), 2.0 ** -30)
    tb = int(round(((toe.tow - leap_seconds(toe.to_datetime()) + 10800.0) % 86400.0) / 900.0))
    return GlonassEphemeris(
        sat=m.sat, iode=tb, fcn=m.fcn, toe=toe, tof=toe - 900.0,
        pos=tuple(_q(float(x), 2.0 ** -11 * 1e3) for x in pos[0]),
        vel=tuple(_q(float(x), 2.0 ** -20 * 1e3) for x in vel[0]), acc=(0.0, 0.0, 0.0),
        taun=taun, gamn=_q(m.af1, 2.0 ** -40), dtaun=_q(m.tgd, 2.0 ** -30), source="simulated")


def make_constellation(epoch: GPSTime, systems: str = "GEC", seed: int = 0,
                       n_gps: int = 31, issue_interval_s: float = 7200.0) -> Constellation:
    """A constellation for ``systems`` (any of "G", "E", "C" (BeiDou MEO), "R", "J" (QZSS: three
    quasi-zenith orbits and one GEO over Japan)) around ``epoch``. ``n_gps`` (24..31) GPS satellites over 6 planes. Deterministic in ``seed``."""
    rng = np.random.default_rng(seed)
    sats: dict[str, SatelliteModel] = {}
    shells = {"G": GPS_SHELL, "E": GALILEO_SHELL, "C": BEIDOU_MEO_SHELL, "R": GLONASS_SHELL}
    for sys in systems:
        if sys == "J":
            for prn, model in _qzss(epoch, rng).items():
                sats[f"J{prn:02d}"] = model
            continue
        if sys not in shells:
            raise ValueError(f"system {sys!r}: the simulator knows G, E, C, R and J")
        shell = shells[sys]
        prns = shell.prns[: n_gps] if sys == "G" else shell.prns
        if sys == "G" and not 24 <= n_gps <= 31:
            raise ValueError(f"n_gps = {n_gps}: GPS has 24..31 satellites")
        for slot, prn in enumerate(prns):
            sat = f"{sys}{prn:02d}"
            sats[sat] = _satellite(sat, slot, len(prns), shell, epoch, rng)
    return Constellation(sats, epoch, issue_interval_s)


def _satellite(sat: str, slot: int, n: int, shell: ShellSpec, epoch: GPSTime,
               rng: np.random.Generator) -> SatelliteModel:
    sys = sat[0]
    per_plane = math.ceil(n / shell.n_planes)
    plane, k = slot % shell.n_planes, slot // shell.n_planes
    # Walker phasing: slot k of plane p at 2 pi (k / per_plane + F p / n).
    u = 2 * math.pi * (k / per_plane + shell.phasing * plane / (per_plane * shell.n_planes))
    u += rng.normal(0.0, 0.02)
    raan_inertial = 2 * math.pi * plane / shell.n_planes + rng.normal(0.0, 0.005)
    e = abs(rng.normal(0.006, 0.004)) + 1e-4
    omega = rng.uniform(-math.pi, math.pi)
    # Mean anomaly so that the argument of latitude is u (to first order in e).
    m0 = _wrap(u - omega)
    a = shell.a_m * (1.0 + rng.normal(0.0, 2e-5))
    toe_sys = _system_toe_tow(sys, epoch)
    # The node's Earth-fixed longitude at the reference epoch is Omega0 - omge toe_sys; the
    # planes' spacing is what matters, so Omega0 is taken as the plane angle itself.
    omega0 = _wrap(raan_inertial)
    af0 = rng.uniform(-4e-4, 4e-4) if sys != "R" else rng.uniform(-2e-4, 2e-4)
    return SatelliteModel(
        sat=sat, a=a, e=e, i0=math.radians(shell.inc_deg) + rng.normal(0.0, 0.005),
        omega0_ref=omega0, toe_sys_ref=toe_sys, omega=omega, m0=m0,
        delta_n=rng.uniform(3.5e-9, 5.5e-9), idot=rng.normal(0.0, 2e-10),
        omega_dot=rng.normal(-8.0e-9, 3e-10), cuc=rng.normal(0.0, 3e-6),
        cus=rng.normal(0.0, 5e-6), crc=rng.normal(200.0, 60.0), crs=rng.normal(0.0, 60.0),
        cic=rng.normal(0.0, 1e-7), cis=rng.normal(0.0, 1e-7), af0=af0,
        af1=rng.uniform(-5e-12, 5e-12), tgd=rng.uniform(-1.2e-8, 1.2e-8),
        tgd2=rng.uniform(-1.2e-8, 1.2e-8), t_ref=epoch.seconds, iode0=int(rng.integers(0, 32)),
        fcn=GLONASS_FCN.get(int(sat[1:]), 0) if sys == "R" else 0)


# ascending-node longitude of the quasi-zenith orbits: with e 0.075 and perigee 270 deg the
# figure-8 is lopsided, and this node puts its mean longitude at 135 E (as QZSS's)
QZSS_NODE_LON_DEG = 143.6
QZSS_GEO_LON_DEG = 127.0


def _qzss(epoch: GPSTime, rng: np.random.Generator) -> dict[int, SatelliteModel]:
    """J01-J03 on quasi-zenith orbits (geosynchronous, e 0.075, i 41 deg, perigee 270 deg) that
    follow one ground track 8 sidereal hours apart, and the GEO J07."""
    a = (MU["J"] / OMGE["J"] ** 2) ** (1.0 / 3.0)          # one revolution per sidereal day
    toe_sys = _system_toe_tow("J", epoch)
    out = {}
    for k, prn in enumerate((1, 2, 3, 7)):
        geo = prn == 7
        e = 2e-4 if geo else 0.075
        omega = 0.0 if geo else math.radians(270.0)
        # J01 is at its ascending node now (true anomaly 90 deg); satellite k reaches it k
        # thirds of a sidereal day later (mean anomaly 120 deg k behind), when the Earth has
        # turned by 120 deg k: its node is that much further east now.
        nu = -omega
        ecc = 2.0 * math.atan(math.sqrt((1 - e) / (1 + e)) * math.tan(nu / 2.0))
        m0 = _wrap(ecc - e * math.sin(ecc) - (0.0 if geo else 2 * math.pi * k / 3))
        node_lon = math.radians(QZSS_GEO_LON_DEG if geo else QZSS_NODE_LON_DEG) + \
            (0.0 if geo else 2 * math.pi * k / 3)
        out[prn] = SatelliteModel(
            sat=f"J{prn:02d}", a=a, e=e, i0=math.radians(0.05 if geo else 41.0), omega0_ref=
            _wrap(node_lon + OMGE["J"] * toe_sys), toe_sys_ref=toe_sys, omega=omega, m0=m0,
            delta_n=0.0, idot=0.0, omega_dot=rng.normal(-3e-9, 1e-10),
            cuc=rng.normal(0.0, 2e-6), cus=rng.normal(0.0, 2e-6), crc=rng.normal(0.0, 100.0),
            crs=rng.normal(0.0, 100.0), cic=rng.normal(0.0, 1e-7), cis=rng.normal(0.0, 1e-7),
            af0=rng.uniform(-4e-4, 4e-4), af1=rng.uniform(-5e-12, 5e-12),
            tgd=rng.uniform(-1.2e-8, 1.2e-8), tgd2=math.nan, t_ref=epoch.seconds,
            iode0=int(rng.integers(0, 32)))
    return out
