"""Synthetic constellation and exact pseudoranges for orbit/SPP tests (no real data needed).

The pseudoranges are built by solving the light-time equation to a known receiver at a known
true time, independently of the solver's transmit-time shortcut, with known clock, inter-system
bias, ionosphere, troposphere and group delays.
"""

from __future__ import annotations

import math

import numpy as np

from gnss.geodesy import azel, ecef_to_geodetic
from gnss.models.atmosphere import klobuchar_delay_m, saastamoinen_delay_m
from gnss.models.ephemeris import EphemerisStore, KeplerEphemeris, KlobucharParams
from gnss.models.orbit import OMGE_WGS84, group_delay_m, kepler_states, satellite_states
from gnss.obs import CLIGHT, Epoch, SignalObs, carrier_frequency
from gnss.time import GPSTime

T0 = GPSTime(2009, 604000.0)
RCV = np.array([-4467074.3577, 2683011.9038, -3667008.2845])  # STR24 (Canberra)
IONO = KlobucharParams(alpha=(1.118e-08, 1.490e-08, -5.960e-08, -5.960e-08),
                       beta=(8.806e+04, 1.638e+04, -1.966e+05, -1.311e+05))


def kepler_eph(sat: str, omega0: float, m0: float, toe: GPSTime = T0, sqrt_a: float = 5153.7,
               i0: float = 0.96, e: float = 0.01, **kw) -> KeplerEphemeris:
    base = dict(sat=sat, iode=kw.pop("iode", 1), iodc=1, toe=toe, toc=toe, toe_sys=toe.tow,
                sqrt_a=sqrt_a, e=e, i0=i0, omega0=omega0, omega=0.5, m0=m0, delta_n=4.5e-9,
                idot=1e-10, omega_dot=-8e-9, cuc=1e-6, cus=5e-6, crc=250.0, crs=20.0,
                cic=1e-7, cis=-1e-7, af0=1e-4, af1=1e-11, af2=0.0, tgd=-5e-9, ura_m=2.0)
    base.update(kw)
    return KeplerEphemeris(**base)


def constellation(systems: str = "GE") -> list[KeplerEphemeris]:
    """Satellites spread over the sky of :data:`RCV` at :data:`T0`; only visible ones kept."""
    out = []
    params = {"G": (5153.7, 0.96), "E": (5440.6, 0.98), "C": (5282.6, 0.96)}
    for s in systems:
        sq, inc = params[s]
        for k in range(24):
            eph = kepler_eph(f"{s}{k + 1:02d}", omega0=2 * math.pi * (k % 6) / 6 + (0.3 if s == "E" else 0),
                             m0=2 * math.pi * (k // 6) / 4 + 0.4 * (k % 6), sqrt_a=sq, i0=inc,
                             tgd2=(-3e-9 if s in "EC" else math.nan),
                             data_source=(517 if s == "E" else 0))
            pos = kepler_states([eph], T0)[0]
            _, el = azel(pos, RCV)
            if el[0] > math.radians(12):
                out.append(eph)
    return out


def exact_epoch(ephs, t_true: GPSTime, rcv: np.ndarray, clock_m: dict[str, float],
                codes: dict[str, tuple[str, ...]], iono: KlobucharParams | None = IONO,
                noise_m: float = 0.0, rng=None, tropo: bool = True,
                glo_fcn: dict[str, int] | None = None) -> Epoch:
    """Epoch whose pseudoranges are exact for a receiver at ``rcv`` at true time ``t_true``."""
    ref_clk = clock_m[next(iter(clock_m))]
    t_tag = t_true + ref_clk / CLIGHT
    ep = Epoch(time=t_tag)
    lat, lon, h = ecef_to_geodetic(rcv)
    for eph in ephs:
        tau = 0.075
        for _ in range(10):  # light-time equation in the ECEF frame of reception
            st = satellite_states([eph], t_true, -tau)
            ang = OMGE_WGS84 * tau
            c, s = math.cos(ang), math.sin(ang)
            p = st.pos[0]
            pr_pos = np.array([c * p[0] + s * p[1], -s * p[0] + c * p[1], p[2]])
            tau = np.linalg.norm(pr_pos - rcv) / CLIGHT
        rho = tau * CLIGHT
        az, el = azel(pr_pos, rcv)
        fcn = (glo_fcn or {}).get(eph.sat)
        for code in codes[eph.sat[0]]:
            f = carrier_frequency(eph.sat, code, fcn)
            i = klobuchar_delay_m(iono, t_true.tow, lat, lon, az, el, f)[0] if iono else 0.0
            tr = saastamoinen_delay_m(lat, h, el)[0] if tropo else 0.0
            pr = (rho + clock_m[eph.sat[0]] - CLIGHT * st.clk[0] + i + tr
                  + group_delay_m(eph, code))
            if noise_m:
                pr += rng.normal(0, noise_m)
            ep.add(eph.sat, SignalObs(code, pr=pr, cn0=45.0), glo_fcn=fcn)
    return ep


def store_of(ephs, iono=IONO) -> EphemerisStore:
    st = EphemerisStore(iono=iono)
    for e in ephs:
        st.add(e)
    return st
