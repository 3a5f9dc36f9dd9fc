"""Simulated receivers as RTCM3 streams: everything a decoder needs arrives, in order."""

import numpy as np

from gnss.geodesy import geodetic_to_ecef
from gnss.io.reader import StreamDecoder
from gnss.models.ephemeris import EphemerisStore, GlonassEphemeris
from gnss.obs import Epoch
from gnss.sim.constellation import make_constellation
from gnss.sim.observations import ObservationSimulator
from gnss.sim.receiver import ErrorModel
from gnss.sim.stream import RtcmStreamer, StreamOptions
from gnss.spp.solver import SppSolver
from gnss.time import GPSTime

T0 = GPSTime(2410, 36000.0)


def test_stream_across_an_issue_change_decodes_to_the_simulated_epochs():
    const = make_constellation(T0, "GECR", seed=9)
    site = geodetic_to_ecef(np.radians([52.0, 4.4, 0.0]) + np.array([0, 0, 10.0]))
    t_switch = const.ephemeris("G01", T0).toe + 3600.0     # GPS/Galileo issues change here
    start = t_switch - 6.0
    sim = ObservationSimulator(const, {"base": site}, ErrorModel(), seed=1)
    st = RtcmStreamer(const, 7, StreamOptions(station_ecef=tuple(site), station_every_s=5.0,
                                              ephemeris_every_s=30.0))
    sims = [sim.step(start + k)["base"] for k in range(12)]
    data = b"".join(st.encode(se) for se in sims)
    dec = StreamDecoder()                                   # dated by the stream's 1013
    objs = dec.feed(data) + dec.finish()
    assert not dec.framer.rejects and not dec.problems()
    eps = [o for o in objs if isinstance(o, Epoch)]
    assert [e.time for e in eps] == [se.epoch.time for se in sims]
    counts = dec.message_counts()
    assert counts["RTCM 1013"] == 1 and counts["RTCM 1005"] == 3
    assert counts["RTCM 1087"] == 12 and counts["RTCM 1020"] >= 5
    gps = sorted(s for s in sims[0].epoch.sats if s[0] == "G")
    # once at the start, once more at the switch-over: two issues per GPS satellite
    assert counts["RTCM 1019"] == 2 * len(gps)
    ephs = [o for o in objs if hasattr(o, "iode") and o.sat in gps]
    assert {o.sat for o in ephs} == set(gps)
    assert all(len({(e.iode) for e in ephs if e.sat == s}) == 2 for s in gps)
    assert any(isinstance(o, GlonassEphemeris) for o in objs)
    # a receiver of the stream positions itself with what the stream carried
    store = EphemerisStore()
    for o in objs:
        if hasattr(o, "iode"):
            store.add(o)
    solver = SppSolver(store)
    err = [np.linalg.norm(solver.solve(e).pos - site) for e in eps]
    assert max(err) < 5.0
