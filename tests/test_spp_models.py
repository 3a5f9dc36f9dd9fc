"""Geodesy and atmosphere models against textbook values and identities."""

import math

import numpy as np
import pytest

from gnss.geodesy import (WGS84_A, WGS84_F, azel, ecef_to_enu, ecef_to_geodetic, enu_to_ecef,
                          geodetic_to_ecef, haversine_m)
from gnss.models.atmosphere import (F_L1, klobuchar_delay_m, saastamoinen_zenith_m, standard_atmosphere,
                                    tropo_mapping)
from gnss.obs import CLIGHT

from synth_gnss import IONO


def test_geodetic_known_points():
    np.testing.assert_allclose(ecef_to_geodetic([WGS84_A, 0, 0]), [0, 0, 0], atol=1e-9)
    b = WGS84_A * (1 - WGS84_F)
    np.testing.assert_allclose(ecef_to_geodetic([0, 0, b + 100.0]), [math.pi / 2, 0, 100.0],
                               atol=1e-6)
    np.testing.assert_allclose(geodetic_to_ecef([0, math.pi / 2, 10.0]), [0, WGS84_A + 10, 0],
                               atol=1e-6)


def test_geodetic_roundtrip_vectorized():
    rng = np.random.default_rng(1)
    llh = np.column_stack([rng.uniform(-math.pi / 2, math.pi / 2, 2000),
                           rng.uniform(-math.pi, math.pi, 2000), rng.uniform(-1e3, 3e7, 2000)])
    back = ecef_to_geodetic(geodetic_to_ecef(llh))
    np.testing.assert_allclose(back[:, 0], llh[:, 0], atol=1e-10)
    np.testing.assert_allclose(back[:, 2], llh[:, 2], atol=1e-4)
    dlon = np.angle(np.exp(1j * (back[:, 1] - llh[:, 1])))
    assert np.all(np.abs(dlon) < 1e-10)


def test_enu_and_azel():
    ref = geodetic_to_ecef([math.radians(45), math.radians(10), 100.0])
    up = geodetic_to_ecef([math.radians(45), math.radians(10), 1100.0])
    np.testing.assert_allclose(ecef_to_enu(up, ref), [0, 0, 1000.0], atol=1e-6)
    np.testing.assert_allclose(enu_to_ecef([3.0, -4.0, 5.0], ref),
                               ref + (enu_to_ecef([3.0, -4.0, 5.0], ref) - ref), atol=1e-9)
    np.testing.assert_allclose(ecef_to_enu(enu_to_ecef([3.0, -4.0, 5.0], ref), ref),
                               [3.0, -4.0, 5.0], atol=1e-8)
    north = enu_to_ecef([0.0, 1e6, 1e6], ref)
    east = enu_to_ecef([1e6, 0.0, 0.0], ref)
    az, el = azel(np.array([north, east]), ref)
    np.testing.assert_allclose(az, [0.0, math.pi / 2], atol=1e-9)
    np.testing.assert_allclose(el, [math.pi / 4, 0.0], atol=1e-9)


def test_haversine_one_degree_at_equator():
    r = 6371008.8
    assert haversine_m(0.0, 0.0, 0.0, math.radians(1)) == pytest.approx(2 * math.pi * r / 360)
    assert haversine_m(0.1, 0.2, 0.1, 0.2) == 0.0


def test_klobuchar_night_floor_and_frequency_scaling():
    # At local night the model is the constant 5 ns times the obliquity factor; at the zenith
    # F = 1 + 16 (0.53 - 0.5)^3.
    lat, lon = math.radians(35.0), 0.0
    tow_night = 2 * 3600.0  # 02:00 local at longitude 0
    d = klobuchar_delay_m(IONO, tow_night, lat, lon, np.array([0.0]), np.array([math.pi / 2]))
    assert d[0] == pytest.approx(CLIGHT * 5e-9 * (1 + 16 * 0.03 ** 3), rel=1e-12)
    day = klobuchar_delay_m(IONO, 14 * 3600.0, lat, lon, np.array([0.0]), np.array([math.pi / 2]))
    assert 2.0 < day[0] < 30.0
    f2 = 1227.60e6
    d2 = klobuchar_delay_m(IONO, 14 * 3600.0, lat, lon, np.array([0.0]), np.array([math.pi / 2]),
                           f2)
    assert d2[0] == pytest.approx(day[0] * (F_L1 / f2) ** 2)
    low = klobuchar_delay_m(IONO, 14 * 3600.0, lat, lon, np.array([0.0]), np.array([0.1]))
    assert low[0] > 2.5 * day[0]  # obliquity ~3 at 6 degrees


def test_saastamoinen_standard_values():
    pres, temp, e = standard_atmosphere(0.0)
    assert (pres, temp) == (pytest.approx(1013.25), pytest.approx(288.16))
    assert 10.0 < e < 14.0
    zhd, zwd = saastamoinen_zenith_m(math.radians(45), 0.0)
    # Hydrostatic zenith delay at sea level, 1013.25 hPa: 2.3 m (Saastamoinen 1972).
    assert zhd == pytest.approx(0.0022768 * 1013.25, rel=1e-6)
    assert 0.05 < zwd < 0.2
    assert tropo_mapping(math.pi / 2) == pytest.approx(1.0, abs=1e-6)
    assert tropo_mapping(math.radians(30)) == pytest.approx(2.0, rel=0.01)


@pytest.mark.parametrize("tow,alpha,beta,lat,lon,az,el,expected", [
    # Worked values from libswiftnav's tests/check_ionosphere.c (independent implementation);
    # the second is the classic Klobuchar example (40 N, 260 E, az 210, el 20 deg).
    (479820, (0.1583e-7, -0.7451e-8, -0.5960e-7, 0.1192e-6),
     (0.1290e6, -0.2130e6, 0.6554e5, 0.3277e6), -35.3, 149.1, 0.0, 15.0, 7.202),
    (593100, (0.3820e-7, 0.1490e-7, -0.1790e-6, 0.0), (0.1430e6, 0.0, -0.3280e6, 0.1130e6),
     40.0, 260.0, 210.0, 20.0, 23.784),
    (345600, (1.304e-8, 0, -5.96e-8, 5.96e-8), (1.106e5, -65540.0, -2.621e5, 3.932e5),
     math.degrees(0.70605), math.degrees(-0.076233), math.degrees(2.62049),
     math.degrees(0.2939), 3.4929),
])
def test_klobuchar_published_values(tow, alpha, beta, lat, lon, az, el, expected):
    from gnss.models.ephemeris import KlobucharParams

    d = klobuchar_delay_m(KlobucharParams(alpha, beta), tow, math.radians(lat),
                          math.radians(lon), np.array([math.radians(az)]),
                          np.array([math.radians(el)]))
    assert d[0] == pytest.approx(expected, abs=1e-3)
