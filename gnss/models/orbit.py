"""Broadcast orbits and clocks: satellite ECEF position [m], velocity [m/s], clock bias [s] and
drift [s/s] at a transmit time (GPST), vectorized over satellites.

Keplerian ephemerides (GPS, QZSS, Galileo, BeiDou incl. GEO) follow IS-GPS-200 Table 20-IV with
the analytic time derivatives for the velocity; GLONASS is integrated in :mod:`gnss.models.glonass_orbit`.
Positions are in the Earth-fixed frame *at the transmit time*; the rotation of the Earth during
the signal flight (Sagnac) is applied by :func:`sagnac_rotate` / the range model of the solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from gnss.models.ephemeris import Ephemeris, EphemerisStore, GlonassEphemeris, KeplerEphemeris
from gnss.models.glonass_orbit import glonass_states
from gnss.obs import CLIGHT, carrier_frequency
from gnss.time import GPSTime

# Gravitational constants [m^3/s^2] and Earth rotation rates [rad/s] per system ICD.
MU = {"G": 3.9860050e14, "J": 3.986005e14, "E": 3.986004418e14, "C": 3.986004418e14,
      "I": 3.986005e14}
OMGE = {"G": 7.2921151467e-5, "J": 7.2921151467e-5, "E": 7.2921151467e-5, "C": 7.292115e-5,
        "I": 7.2921151467e-5}
OMGE_WGS84 = 7.2921151467e-5
_SIN5, _COS5 = math.sin(math.radians(-5.0)), math.cos(math.radians(-5.0))


@dataclass(frozen=True, slots=True)
class SatStates:
    """States of n satellites: ``pos`` (n,3) ECEF [m], ``vel`` (n,3) [m/s], ``clk`` (n,) bias
    [s] (already including the relativistic term; group delays NOT applied), ``drift`` (n,)
    [s/s]. Rows whose ephemeris was missing are NaN."""

    sats: tuple[str, ...]
    pos: np.ndarray
    vel: np.ndarray
    clk: np.ndarray
    drift: np.ndarray


_KEPLER_FIELDS = ("sqrt_a", "e", "i0", "omega0", "omega", "m0", "delta_n", "idot", "omega_dot",
                  "cuc", "cus", "crc", "crs", "cic", "cis", "af0", "af1", "af2", "toe_sys")
# Parameter vectors per ephemeris object (the solver asks for the same ones every epoch); the
# object is kept in the value so its id cannot be reused while cached.
_PARAMS: dict[int, tuple[KeplerEphemeris, np.ndarray]] = {}


def _param_vector(e: KeplerEphemeris) -> np.ndarray:
    hit = _PARAMS.get(id(e))
    if hit is not None and hit[0] is e:
        return hit[1]
    if len(_PARAMS) > 20000:
        _PARAMS.clear()
    sysc = e.sat[0]
    v = np.array([getattr(e, n) for n in _KEPLER_FIELDS]
                 + [MU.get(sysc, MU["G"]), OMGE.get(sysc, OMGE["G"]), float(e.is_beidou_geo)],
                 dtype=float)
    _PARAMS[id(e)] = (e, v)
    return v


def _kepler_arrays(ephs: Sequence[KeplerEphemeris], t: GPSTime
                   ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """Parameter rows of ``ephs`` and their t - toe, t - toc [s] (``t``: one GPSTime, or one
    per ephemeris). Each distinct ephemeris is converted once: a batch of many epochs
    (``build_zd_many``) repeats the same few dozen."""
    first: dict[int, int] = {}
    uniq: list[KeplerEphemeris] = []
    idx = []
    for e in ephs:
        j = first.get(id(e))
        if j is None:
            j = first[id(e)] = len(uniq)
            uniq.append(e)
        idx.append(j)
    m = np.stack([_param_vector(e) for e in uniq], axis=1)
    if isinstance(t, GPSTime):
        tk = np.array([t - e.toe for e in uniq], dtype=float)
        tc = np.array([t - e.toc for e in uniq], dtype=float)
        if len(uniq) < len(idx):
            m, tk, tc = m[:, idx], tk[idx], tc[idx]
    else:
        tk = np.array([ti - e.toe for ti, e in zip(t, ephs)], dtype=float)
        tc = np.array([ti - e.toc for ti, e in zip(t, ephs)], dtype=float)
        if len(uniq) < len(idx):
            m = m[:, idx]
    out = {n: m[i] for i, n in enumerate(_KEPLER_FIELDS)}
    k = len(_KEPLER_FIELDS)
    out["mu"], out["omge"], out["geo"] = m[k], m[k + 1], m[k + 2].astype(bool)
    return out, tk, tc


def kepler_states(ephs: Sequence[KeplerEphemeris], t: GPSTime, dt=0.0):
    """Position, velocity, clock and drift from Keplerian ephemerides at times ``t + dt[i]``.

    ``t`` GPST, ``dt`` (n,) [s] per-satellite offsets (e.g. minus the flight time), so all
    differences to toe/toc are formed in double precision without week arithmetic.
    Returns pos (n,3) [m], vel (n,3) [m/s], clk (n,) [s] (polynomial + relativistic), drift (n,).
    Physically impossible elements (semi-major axis below 1000 km, e outside [0, 1)) give NaN
    rows instead of floating-point warnings.
    """
    p, tk, tc = _kepler_arrays(ephs, t)
    with np.errstate(all="ignore"):
        pos, vel, clk, drift = _kepler_states(p, tk, tc, dt)
    bad = ~((p["sqrt_a"] ** 2 > 1e6) & (p["e"] >= 0.0) & (p["e"] < 1.0))
    if bad.any():
        pos[bad], vel[bad], clk[bad], drift[bad] = np.nan, np.nan, np.nan, np.nan
    return pos, vel, clk, drift


def _from_anomaly(f, p: dict, a, e, nn, ek, tk, tc, om, om_rate) -> tuple:
    """Position, velocity, clock and drift from the eccentric anomaly ``ek`` (IS-GPS-200 table
    20-IV), without the BeiDou GEO rotation: one text for arrays (``f`` = numpy) and floats
    (``f`` = :data:`_SCALAR`, :func:`kepler_states_few`). ``om``/``om_rate``: the node's
    longitude and rate in the frame of the result."""
    sin_e, cos_e = f.sin(ek), f.cos(ek)
    den = 1.0 - e * cos_e
    sq1e2 = f.sqrt(1.0 - e * e)
    vk = f.arctan2(sq1e2 * sin_e, cos_e - e)
    phi = vk + p["omega"]
    s2, c2 = f.sin(2 * phi), f.cos(2 * phi)
    uk = phi + p["cus"] * s2 + p["cuc"] * c2
    rk = a * den + p["crs"] * s2 + p["crc"] * c2
    ik = p["i0"] + p["idot"] * tk + p["cis"] * s2 + p["cic"] * c2

    ek_dot = nn / den
    vk_dot = ek_dot * sq1e2 / den
    uk_dot = vk_dot * (1.0 + 2.0 * (p["cus"] * c2 - p["cuc"] * s2))
    rk_dot = a * e * sin_e * ek_dot + 2.0 * vk_dot * (p["crs"] * c2 - p["crc"] * s2)
    ik_dot = p["idot"] + 2.0 * vk_dot * (p["cis"] * c2 - p["cic"] * s2)

    cu, su = f.cos(uk), f.sin(uk)
    xp, yp = rk * cu, rk * su
    xp_dot = rk_dot * cu - rk * uk_dot * su
    yp_dot = rk_dot * su + rk * uk_dot * cu

    so, co = f.sin(om), f.cos(om)
    si, ci = f.sin(ik), f.cos(ik)
    x = xp * co - yp * ci * so
    y = xp * so + yp * ci * co
    z = yp * si
    vx = xp_dot * co - yp_dot * ci * so + yp * si * so * ik_dot - y * om_rate
    vy = xp_dot * so + yp_dot * ci * co - yp * si * co * ik_dot + x * om_rate
    vz = yp_dot * si + yp * ci * ik_dot

    # Relativistic clock term -2 sqrt(mu a) e sin E / c^2 (IS-GPS-200 20.3.3.3.3.1).
    fr = -2.0 * f.sqrt(p["mu"] * a) / CLIGHT ** 2
    clk = p["af0"] + p["af1"] * tc + p["af2"] * tc * tc + fr * e * sin_e
    drift = p["af1"] + 2.0 * p["af2"] * tc + fr * e * cos_e * ek_dot
    return x, y, z, vx, vy, vz, clk, drift


def _geo_rotate(f, x, y, z, vx, vy, vz, omge, tk) -> tuple:
    """BeiDou GEO: from the inertial-like frame of its ascending node into ECEF (BDS ICD
    5.2.4.12): -5 deg about x, then the Earth's rotation since toe."""
    ang = omge * tk
    sa, ca = f.sin(ang), f.cos(ang)
    rb = y * _COS5 + z * _SIN5
    rc = -y * _SIN5 + z * _COS5
    vb = vy * _COS5 + vz * _SIN5
    vc = -vy * _SIN5 + vz * _COS5
    gx, gy = x * ca + rb * sa, -x * sa + rb * ca
    return gx, gy, rc, vx * ca + vb * sa + omge * gy, -vx * sa + vb * ca - omge * gx, vc


class _SCALAR:
    """The functions :func:`_from_anomaly` needs, for floats."""

    sin, cos, sqrt, arctan2 = math.sin, math.cos, math.sqrt, math.atan2


def _kepler_states(p: dict[str, np.ndarray], tk: np.ndarray, tc: np.ndarray, dt):
    n = len(tk)
    dt = np.broadcast_to(np.asarray(dt, dtype=float), (n,))
    tk = tk + dt
    tc = tc + dt

    a = p["sqrt_a"] ** 2
    e = p["e"]
    n0 = np.sqrt(p["mu"] / a ** 3)
    nn = n0 + p["delta_n"]
    mk = p["m0"] + nn * tk
    ek = mk.copy()
    for _ in range(30):  # Newton on Kepler's equation; e < 0.03 converges in 3-4 steps
        f = ek - e * np.sin(ek) - mk
        step = f / (1.0 - e * np.cos(ek))
        ek -= step
        if np.all(np.abs(step) < 1e-14):
            break
    geo = p["geo"]
    omge = p["omge"]
    # BeiDou GEO: ascending node in the inertial-like frame, then rotate (BDS ICD 5.2.4.12).
    om_rate = np.where(geo, p["omega_dot"], p["omega_dot"] - omge)
    om = np.where(geo, p["omega0"] + p["omega_dot"] * tk - omge * p["toe_sys"],
                  p["omega0"] + (p["omega_dot"] - omge) * tk - omge * p["toe_sys"])
    x, y, z, vx, vy, vz, clk, drift = _from_anomaly(np, p, a, e, nn, ek, tk, tc, om, om_rate)
    pos = np.stack([x, y, z], axis=1)
    vel = np.stack([vx, vy, vz], axis=1)
    if geo.any():
        g = np.flatnonzero(geo)
        r = _geo_rotate(np, x[g], y[g], z[g], vx[g], vy[g], vz[g], omge[g], tk[g])
        pos[g] = np.stack(r[:3], axis=1)
        vel[g] = np.stack(r[3:], axis=1)
    return pos, vel, clk, drift


def kepler_states_few(ephs: Sequence[KeplerEphemeris], t: GPSTime, dt) -> tuple:
    """:func:`kepler_states` for a few satellites, one at a time in floats: numpy's ~100
    operations on length-1 arrays cost ~100 us per call, most of a base epoch's own work
    when it tracks a satellite its rover does not. The same formulas (:func:`_from_anomaly`),
    but its bits are not those of the vectorized path (libm against numpy's loops): callers
    use it for the same satellites in post-processing and live alike
    (:func:`gnss.rtk.zd.build_zd` for the satellites a ``ref`` does not have)."""
    n = len(ephs)
    pos, vel = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
    clk, drift = np.full(n, np.nan), np.full(n, np.nan)
    names = _KEPLER_FIELDS + ("mu", "omge", "geo")
    for i, eph in enumerate(ephs):
        p = dict(zip(names, _param_vector(eph).tolist()))
        e, omge = p["e"], p["omge"]
        if not (p["sqrt_a"] ** 2 > 1e6 and 0.0 <= e < 1.0):
            continue
        tk = (t - eph.toe) + float(dt[i])
        tc = (t - eph.toc) + float(dt[i])
        a = p["sqrt_a"] ** 2
        nn = math.sqrt(p["mu"] / a ** 3) + p["delta_n"]
        mk = p["m0"] + nn * tk
        ek = mk
        for _ in range(30):
            step = (ek - e * math.sin(ek) - mk) / (1.0 - e * math.cos(ek))
            ek -= step
            if abs(step) < 1e-14:
                break
        if p["geo"]:
            om_rate = p["omega_dot"]
            om = p["omega0"] + p["omega_dot"] * tk - omge * p["toe_sys"]
        else:
            om_rate = p["omega_dot"] - omge
            om = p["omega0"] + (p["omega_dot"] - omge) * tk - omge * p["toe_sys"]
        r = _from_anomaly(_SCALAR, p, a, e, nn, ek, tk, tc, om, om_rate)
        clk[i], drift[i] = r[6], r[7]
        if p["geo"]:
            r = _geo_rotate(_SCALAR, *r[:6], omge, tk)
        pos[i], vel[i] = r[:3], r[3:6]
    return pos, vel, clk, drift


FEW_SATELLITES = 4   # up to this many Kepler satellites: kepler_states_few when asked


def satellite_states(ephs: Sequence[Ephemeris | None], t, dt=0.0, few: bool = False) -> SatStates:
    """States for a mixed list of ephemerides (None -> NaN row) at ``t + dt[i]`` (GPST).
    ``t``: one GPSTime, or one per ephemeris (a batch of epochs: each row's differences to
    toe/toc are then formed exactly as for its epoch alone, so the batch gives the same bits).
    ``few``: up to :data:`FEW_SATELLITES` Kepler satellites at one ``t`` are evaluated by
    :func:`kepler_states_few` (the same values to rounding, not the same bits)."""
    n = len(ephs)
    dt = np.broadcast_to(np.asarray(dt, dtype=float), (n,)).copy()
    pos = np.full((n, 3), np.nan)
    vel = np.full((n, 3), np.nan)
    clk = np.full(n, np.nan)
    drift = np.full(n, np.nan)
    kep = [i for i, e in enumerate(ephs) if isinstance(e, KeplerEphemeris)]
    glo = [i for i, e in enumerate(ephs) if isinstance(e, GlonassEphemeris)]
    one = isinstance(t, GPSTime)
    if kep and few and one and len(kep) <= FEW_SATELLITES:
        r = kepler_states_few([ephs[i] for i in kep], t, dt[kep])
        pos[kep], vel[kep], clk[kep], drift[kep] = r
    elif kep:
        r = kepler_states([ephs[i] for i in kep], t if one else [t[i] for i in kep], dt[kep])
        pos[kep], vel[kep], clk[kep], drift[kep] = r
    if glo:
        r = glonass_states([ephs[i] for i in glo], t if one else [t[i] for i in glo], dt[glo])
        pos[glo], vel[glo], clk[glo], drift[glo] = r
    sats = tuple("" if e is None else e.sat for e in ephs)
    return SatStates(sats, pos, vel, clk, drift)


def satellite_clock(ephs: Sequence[Ephemeris], t: GPSTime, dt=0.0) -> np.ndarray:
    """Broadcast clock bias [s] (polynomial + relativistic for Kepler, -taun + gamn dt for
    GLONASS) at ``t + dt``: cheaper than full states when only the clock is needed."""
    return satellite_states(list(ephs), t, dt).clk


def transmit_states(ephs: Sequence[Ephemeris | None], t_rx: GPSTime, pr_m,
                    iterations: int = 2) -> SatStates:
    """Satellite states at the signal transmit time for pseudoranges ``pr_m`` (n,) [m]
    received at ``t_rx`` (receiver clock time, GPST).

    Algorithm 9's travel time tau = (P - c dt_r + c dt_s)/c gives the transmit time
    t_rx - dt_r - tau = t_rx - P/c - dt_s, independent of the receiver clock; only the
    satellite clock needs iterating: after the second evaluation the clock error left is
    drift x bias, about 1e-14 s.
    """
    pr = np.asarray(pr_m, dtype=float)
    dt = -pr / CLIGHT
    st = satellite_states(ephs, t_rx, dt)
    for _ in range(iterations - 1):
        clk = np.where(np.isfinite(st.clk), st.clk, 0.0)
        st = satellite_states(ephs, t_rx, dt - clk)
    return st


def sagnac_rotate(pos, tau_s) -> np.ndarray:
    """Rotate ECEF positions (n,3) at transmit time into the ECEF frame of the reception
    instant, ``tau_s`` (n,) [s] after (Earth rotation during the signal flight)."""
    pos = np.atleast_2d(np.asarray(pos, dtype=float))
    ang = OMGE_WGS84 * np.asarray(tau_s, dtype=float)
    c, s = np.cos(ang), np.sin(ang)
    return np.stack([c * pos[:, 0] + s * pos[:, 1], -s * pos[:, 0] + c * pos[:, 1], pos[:, 2]],
                    axis=1)


def geometric_range(sat_pos, rcv) -> tuple[np.ndarray, np.ndarray]:
    """Range [m] and unit line-of-sight vectors (receiver -> satellite) including the Sagnac
    term omega_e (xs*yr - ys*xr)/c (RTKLIB geodist), for ``sat_pos`` (n,3), ``rcv`` (3,)."""
    d = sat_pos - rcv
    r = np.linalg.norm(d, axis=1)
    e = d / r[:, None]
    sag = OMGE_WGS84 * (sat_pos[:, 0] * rcv[1] - sat_pos[:, 1] * rcv[0]) / CLIGHT
    return r + sag, e


# --- group delays ------------------------------------------------------------------------
_GPS_F1, _GPS_F2, _GPS_F5 = 1575.42e6, 1227.60e6, 1176.45e6


def group_delay_m(eph: Ephemeris, code: str) -> float:
    """Broadcast group delay [m] to subtract from a pseudorange of signal ``code`` (RINEX 3
    code, e.g. "1C") before using the broadcast clock; NaN when the broadcast message carries
    no delay for that signal (the signal can still enter an ionosphere-free combination whose
    clock reference it matches, see :func:`gnss.spp.pseudorange`).

    GPS/QZSS: L1 TGD, L2 gamma TGD with gamma = (f1/f2)^2 (IS-GPS-200 20.3.3.3.3.2);
    Galileo: E1 BGD(E1,E5b) for I/NAV (BGD(E1,E5a) if only F/NAV is known), E5a gamma15 BGD(E1,E5a),
    E5b gamma17 BGD(E1,E5b); BeiDou (clock referenced to B3I): B1I TGD1, B2I TGD2, B3I 0;
    GLONASS (clock referenced to L1): L1 0, L2 dtaun.
    """
    sys, band = eph.sat[0], code[0]
    if isinstance(eph, GlonassEphemeris):
        return {"1": 0.0, "2": eph.dtaun * CLIGHT}.get(band, math.nan)
    tgd, tgd2 = eph.tgd, eph.tgd2
    if sys in "GJ":
        if band == "1":
            return tgd * CLIGHT
        if band == "2":
            return (_GPS_F1 / _GPS_F2) ** 2 * tgd * CLIGHT
        return math.nan
    if sys == "E":
        return _galileo_delay_m(eph, code)
    if sys == "C":
        if band == "2":
            return tgd * CLIGHT
        if band == "7" and math.isfinite(tgd2):
            return tgd2 * CLIGHT
        if band == "6":
            return 0.0
        return math.nan
    return 0.0 if sys == "S" else math.nan


def _galileo_delay_m(eph: KeplerEphemeris, code: str) -> float:
    # The clock of an F/NAV ephemeris is referenced to the E1/E5a ionosphere-free combination,
    # that of I/NAV to E1/E5b; the delay of E1 with respect to each is its BGD, and the two
    # clocks differ by BGD(E1,E5b) - BGD(E1,E5a) (Galileo OS SIS ICD 5.1.5).
    b_a, b_b = eph.tgd, eph.tgd2
    fnav = bool(eph.data_source & 0x2) or not math.isfinite(b_b)
    band = code[0]
    if band not in "157":
        return math.nan
    f = carrier_frequency(eph.sat, code)
    g = (_GPS_F1 / f) ** 2
    if fnav:
        if band == "1":
            return b_a * CLIGHT
        if band == "5":
            return g * b_a * CLIGHT
        return (g * b_b + b_a - b_b) * CLIGHT if math.isfinite(b_b) else math.nan
    if band == "1":
        return b_b * CLIGHT
    if band == "7":
        return g * b_b * CLIGHT
    return (g * b_a + b_b - b_a) * CLIGHT if math.isfinite(b_a) else math.nan


def select_ephemerides(store: EphemerisStore, sats: Sequence[str], t: GPSTime
                       ) -> tuple[list[Ephemeris | None], dict[str, str]]:
    """The ephemeris ``store.select`` picks for each satellite at ``t`` (toe nearest, healthy,
    within the system's age limit), and for the missing ones a reason."""
    out: list[Ephemeris | None] = []
    why: dict[str, str] = {}
    for s in sats:
        e = store.select(s, t)
        if e is None:
            cands = store.ephs.get(s)
            if not cands:
                why[s] = "no ephemeris"
            elif all(c.health for c in cands.values()):
                why[s] = "unhealthy"
            else:
                why[s] = "ephemeris too old"
        out.append(e)
    return out, why
