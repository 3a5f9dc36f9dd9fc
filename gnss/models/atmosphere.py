"""Broadcast ionosphere (Klobuchar) and Saastamoinen troposphere delays, vectorized over
satellites. Delays are in metres on the signal path (positive: the pseudorange is too long).
"""

from __future__ import annotations

import math

import numpy as np

from gnss.models.ephemeris import KlobucharParams
from gnss.obs import CLIGHT

F_L1 = 1575.42e6
# IS-GPS-200 default coefficients (RTKLIB's ion_default, 2004/1/1) for when no model was decoded.
KLOBUCHAR_DEFAULT = KlobucharParams(
    alpha=(0.1118e-07, -0.7451e-08, -0.5961e-07, 0.1192e-06),
    beta=(0.1167e+06, -0.2294e+06, -0.1311e+06, 0.1049e+07), source="IS-GPS-200 default")


def klobuchar_delay_m(params: KlobucharParams | None, tow_s: float, lat: float, lon: float,
                      az, el, freq_hz=F_L1) -> np.ndarray:
    """Klobuchar ionospheric delay [m] (IS-GPS-200 20.3.3.5.2.5) at GPS time of week ``tow_s``
    for a receiver at geodetic ``lat``/``lon`` [rad] and satellites at azimuth ``az`` /
    elevation ``el`` [rad] (arrays), scaled from L1 to ``freq_hz`` by (f1/f)^2."""
    p = params or KLOBUCHAR_DEFAULT
    az = np.asarray(az, dtype=float)
    el = np.asarray(el, dtype=float)
    el_sc = el / math.pi                        # semicircles
    psi = 0.0137 / (el_sc + 0.11) - 0.022       # Earth-centred angle [sc]
    phi_u, lam_u = lat / math.pi, lon / math.pi
    phi_i = np.clip(phi_u + psi * np.cos(az), -0.416, 0.416)
    lam_i = lam_u + psi * np.sin(az) / np.cos(phi_i * math.pi)
    phi_m = phi_i + 0.064 * np.cos((lam_i - 1.617) * math.pi)
    t = np.mod(4.32e4 * lam_i + tow_s, 86400.0)
    f = 1.0 + 16.0 * (0.53 - el_sc) ** 3        # obliquity factor
    amp = sum(a * phi_m ** k for k, a in enumerate(p.alpha))
    per = sum(b * phi_m ** k for k, b in enumerate(p.beta))
    amp = np.maximum(amp, 0.0)
    per = np.maximum(per, 72000.0)
    x = 2.0 * math.pi * (t - 50400.0) / per
    night = 5e-9
    delay_s = np.where(np.abs(x) < 1.57, f * (night + amp * (1.0 - x * x / 2.0 + x ** 4 / 24.0)),
                       f * night)
    return CLIGHT * delay_s * (F_L1 / np.asarray(freq_hz, dtype=float)) ** 2


def standard_atmosphere(height_m: float) -> tuple[float, float, float]:
    """Pressure [hPa], temperature [K] and water-vapour partial pressure [hPa] of a standard
    atmosphere at ``height_m`` above sea level (relative humidity 70 %, as RTKLIB)."""
    h = min(max(height_m, -100.0), 1e4)
    pres = 1013.25 * (1.0 - 2.2557e-5 * h) ** 5.2568
    temp = 15.0 - 6.5e-3 * h + 273.16
    humi = 0.7
    # Magnus-type saturation pressure with T in kelvin (RTKLIB tropmodel).
    e = 6.108 * humi * math.exp((17.15 * temp - 4684.0) / (temp - 38.45))
    return pres, temp, e


def saastamoinen_zenith_m(lat: float, height_m: float) -> tuple[float, float]:
    """Zenith hydrostatic and wet delays [m] (Saastamoinen 1972) with a standard atmosphere at
    geodetic latitude ``lat`` [rad] and ellipsoidal height ``height_m`` (geoid ignored: the
    few-tens-of-metres difference changes the delay by about 1 cm)."""
    pres, temp, e = standard_atmosphere(height_m)
    zhd = 0.0022768 * pres / (1.0 - 0.00266 * math.cos(2.0 * lat) - 0.00028 * height_m / 1e3)
    zwd = 0.002277 * (1255.0 / temp + 0.05) * e
    return zhd, zwd


def tropo_mapping(el) -> np.ndarray:
    """Simple elevation mapping function 1.001/sqrt(0.002001 + sin^2 el) (Black & Eisner 1984);
    within about 1 % of the Niell mapping above 10 degrees and finite at the horizon."""
    s = np.sin(np.asarray(el, dtype=float))
    return 1.001 / np.sqrt(0.002001 + s * s)


def saastamoinen_delay_m(lat: float, height_m: float, el) -> np.ndarray:
    """Slant tropospheric delay [m] for elevations ``el`` [rad]; zero for receivers far above
    the troposphere or below ground (the model is meaningless there)."""
    el = np.asarray(el, dtype=float)
    if height_m < -500.0 or height_m > 1e4:
        return np.zeros_like(el)
    zhd, zwd = saastamoinen_zenith_m(lat, height_m)
    return (zhd + zwd) * tropo_mapping(el)
