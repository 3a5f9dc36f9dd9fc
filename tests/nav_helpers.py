"""Shared helpers of the tests/test_nav_*.py files: real-log readers built on pyubx2/pyrtcm
(independent of our framer) and the pseudorange consistency check of decoded ephemerides."""

from __future__ import annotations

import functools
import math
from collections import defaultdict

import numpy as np
from pyrtcm import RTCMReader
from pyubx2 import UBXReader

from gnss.geodesy import azel, ecef_to_geodetic, geodetic_to_ecef
from gnss.io.nav import SubframeDecoder
from gnss.models.atmosphere import klobuchar_delay_m, saastamoinen_delay_m
from gnss.models.ephemeris import EphemerisStore
from gnss.models.orbit import geometric_range, group_delay_m, transmit_states
from gnss.obs import CLIGHT, carrier_frequency
from gnss.time import GPSTime

PYGNSS_LOG = "pygnssutils/pygpsdata_testobsnavdata.log"
WALK_LOG = "rtklibexplorer-gnss-imu/gnss_1730.ubx"
# SPP of the pygnssutils log (data README): a few metres is plenty for a 50 m test.
PYGNSS_RCV = np.array([3803656.6, -148799.4, 5100641.1])
UBX_SYS = {0: "G", 2: "E", 3: "C", 5: "J", 6: "R"}
# (gnssId, sigId) -> RINEX code of the first-frequency signal whose clock/TGD we use
# (X20-class receivers such as the gnss_1730 one track BeiDou B3I, sigId 4, instead of B1I)
L1_CODES = {(0, 0): "1C", (2, 0): "1C", (2, 1): "1C", (3, 0): "2I", (3, 4): "6I", (6, 0): "1C",
            (5, 0): "1C"}


@functools.lru_cache(maxsize=None)
def ubx_messages(path: str) -> tuple:
    """(identity, message) of every UBX message pyubx2 parses in ``path``."""
    out = []
    with open(path, "rb") as f:
        for _raw, msg in UBXReader(f, protfilter=2, quitonerror=0):
            if msg is not None:
                out.append((msg.identity, msg))
    return tuple(out)


def sfrbx_records(path: str) -> list[tuple[int, int, int, int, list[int]]]:
    recs = []
    for ident, m in ubx_messages(path):
        if ident == "RXM-SFRBX":
            words = [getattr(m, f"dwrd_{i + 1:02d}") for i in range(m.numWords)]
            recs.append((m.gnssId, m.svId, m.sigId, m.freqId, words))
    return recs


@functools.lru_cache(maxsize=None)
def decode_log(path: str, near: GPSTime | None = None):
    """(products, stats, incomplete) of all SFRBX messages of ``path`` through one
    SubframeDecoder."""
    dec = SubframeDecoder()
    out = []
    for rec in sfrbx_records(path):
        out.extend(dec.feed(*rec, near))
    return tuple(out), dict(dec.stats), dec.incomplete()


def rawx_epochs(path: str, codes: dict | None = None
                ) -> list[tuple[GPSTime, list[tuple[str, str, float]]]]:
    """Per RAWX epoch: receive time and (sat, code, pseudorange [m]) of the signals in
    ``codes`` ((gnssId, sigId) -> RINEX code; default first-frequency) with prValid."""
    codes = L1_CODES if codes is None else codes
    eps = []
    for ident, m in ubx_messages(path):
        if ident != "RXM-RAWX":
            continue
        t = GPSTime(int(m.week), float(m.rcvTow))
        meas = []
        for i in range(1, m.numMeas + 1):
            g, sig = getattr(m, f"gnssId_{i:02d}"), getattr(m, f"sigId_{i:02d}")
            if (g, sig) not in codes or not getattr(m, f"prValid_{i:02d}"):
                continue
            sat = f"{UBX_SYS[g]}{getattr(m, f'svId_{i:02d}'):02d}"
            meas.append((sat, codes[(g, sig)], float(getattr(m, f"prMes_{i:02d}"))))
        eps.append((t, meas))
    return eps


def nav_pvt_positions(path: str) -> dict[float, np.ndarray]:
    """GPS TOW [s] -> the receiver's own NAV-PVT position (ECEF m) of a UBX log."""
    out = {}
    for ident, m in ubx_messages(path):
        if ident == "NAV-PVT" and m.fixType >= 3:
            llh = np.array([math.radians(m.lat), math.radians(m.lon), m.height * 1e-3])
            out[m.iTOW * 1e-3] = geodetic_to_ecef(llh)
    return out


def receiver_clock_residuals(ephs, epochs, rcv, iono=None,
                             min_el_deg: float = 10.0) -> list[dict[str, np.ndarray]]:
    """Per system, per epoch: pseudorange - geometric range + c dt_sv - group delay - modelled
    troposphere (Saastamoinen) and ionosphere (Klobuchar ``iono``, default coefficients if None)
    [m] for every satellite above ``min_el_deg`` with an ephemeris. ``rcv``: ECEF [m] or a
    function of the epoch time giving it. For a correct orbit and
    clock this is the receiver clock (common to a system) plus metre-level model errors.
    Returns one {system: residuals} dict per epoch."""
    store = EphemerisStore()
    for e in ephs:
        store.add(e)
    res: list[dict[str, np.ndarray]] = []
    for t, meas in epochs:
        r_ecef = rcv(t) if callable(rcv) else rcv
        lat, lon, h = ecef_to_geodetic(r_ecef)
        rows = [(store.select(sat, t, allow_unhealthy=True), code, pr) for sat, code, pr in meas]
        rows = [r for r in rows if r[0] is not None]
        if not rows:
            continue
        ephs_e = [r[0] for r in rows]
        pr = np.array([r[2] for r in rows])
        st = transmit_states(ephs_e, t, pr)
        rng, _ = geometric_range(st.pos, r_ecef)
        gd = np.array([group_delay_m(e, code) for e, (_, code, _) in zip(ephs_e, rows)])
        az, el = azel(st.pos, r_ecef)
        freq = np.array([carrier_frequency(e.sat, code, getattr(e, "fcn", None))
                         for e, (_, code, _) in zip(ephs_e, rows)])
        atmo = saastamoinen_delay_m(lat, h, el) + klobuchar_delay_m(iono, t.tow, lat, lon, az,
                                                                     el, freq)
        r = pr - rng + CLIGHT * st.clk - gd - atmo
        by_sys = defaultdict(list)
        for e, v, elv in zip(ephs_e, r, el):
            if np.degrees(elv) >= min_el_deg:
                by_sys[e.sat[0]].append(v)
        res.append({sys: np.array(vals) for sys, vals in by_sys.items()})
    return res


def rtcm_messages(path: str, ids: set[str]) -> list:
    out = []
    with open(path, "rb") as f:
        # msgfilter: pyrtcm parses only these (the MSM of STR17 would take seconds)
        for _raw, msg in RTCMReader(f, quitonerror=0, msgfilter=tuple(int(i) for i in ids)):
            if msg is not None and msg.identity in ids:
                out.append(msg)
    return out


def orbit_norm_km(pos) -> float:
    return math.sqrt(sum(c * c for c in pos)) / 1e3
