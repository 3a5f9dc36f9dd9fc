"""SPP on the u-blox logs (RXM-RAWX + RXM-SFRBX ephemerides) against the receiver's own
NAV-PVT solution and the README's approximate position."""

import math

import numpy as np

from gnss.geodesy import ecef_to_enu, enu_rotation, geodetic_to_ecef
from gnss.spp.solver import SppSolver


def _solve(path):
    from gnss.io.reader import read_log

    log = read_log(path)
    solver = SppSolver(log.nav)
    return log, [solver.solve(e) for e in log.epochs]


def test_pygnssutils_rawx_sfrbx_solves_near_reference(shared):
    log, sols = _solve(shared("pygnssutils/pygpsdata_testobsnavdata.log"))
    assert len(sols) == 75 and all(s.ok for s in sols)
    enu = np.array([ecef_to_enu(s.pos, [3803656.6, -148799.4, 5100641.1]) for s in sols])
    assert np.linalg.norm(enu.mean(axis=0)) < 5.0     # README: "within a few metres"
    assert np.all(np.linalg.norm(enu, axis=1) < 15.0)


def test_walk_matches_nav_pvt_track_and_velocity(shared):
    log, sols = _solve(shared("rtklibexplorer-gnss-imu/gnss_1730.ubx"))
    assert len(sols) == len(log.epochs) > 500 and all(s.ok for s in sols)
    pvt = {round(p.time.seconds, 1): p for p in log.pvt}
    dpos, dvel = [], []
    for s in sols:
        k = round(s.time.seconds, 1)
        p = pvt.get(k) or pvt.get(round(k + 0.1, 1)) or pvt.get(round(k - 0.1, 1))
        if p is None:
            continue
        lat, lon = math.radians(p.lat_deg), math.radians(p.lon_deg)
        dpos.append(ecef_to_enu(s.pos, geodetic_to_ecef([lat, lon, p.height_m])))
        ve, vn, vu = enu_rotation(lat, lon) @ s.vel
        dvel.append(np.array([vn, ve, -vu]) - np.array(p.vel_ned))
    dpos, dvel = np.array(dpos), np.array(dvel)
    assert len(dpos) > 500
    # The receiver's NAV-PVT here is a carrier-phase solution whose base coordinates differ
    # from ours by a constant few metres (G, E and C solved alone all show it); the track
    # itself must follow within SPP noise.
    assert np.linalg.norm(dpos.mean(axis=0)[:2]) < 10.0
    assert np.all(dpos.std(axis=0)[:2] < 2.5)
    # Doppler velocity vs the receiver's: unbiased and at the 0.2 m/s level while walking.
    assert np.all(np.abs(dvel.mean(axis=0)) < 0.1)
    assert np.all(np.sqrt(np.mean(dvel[:, :2] ** 2, axis=0)) < 0.3)
