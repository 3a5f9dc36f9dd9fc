"""Simulated GNSS: a synthetic constellation with broadcast ephemerides and raw observations
of one or more antennas, in the project's own observation model (see :mod:`gnss.obs`), and
their RTCM3 byte streams.

Typical use (two antennas, RTCM bytes that :class:`gnss.io.reader.StreamDecoder` reads)::

    const = make_constellation(t0, "GEC", seed=1)
    sim = ObservationSimulator(const, {"base": base_ecef, "rover": rover_traj}, ErrorModel())
    base_tx = RtcmStreamer(const, 1, StreamOptions(station_ecef=tuple(base_ecef)))
    rover_tx = RtcmStreamer(const, 2)
    for k in range(n):
        ep = sim.step(t0 + k)               # {"base": SimEpoch, "rover": SimEpoch}
        base_bytes = base_tx.encode(ep["base"])
        rover_bytes = rover_tx.encode(ep["rover"])
"""

from gnss.sim.constellation import Constellation, galileo_fnav, make_constellation
from gnss.sim.observations import DEFAULT_SIGNALS, AntennaTruth, ObservationSimulator, SimEpoch
from gnss.sim.receiver import ErrorModel
from gnss.sim.stream import RtcmStreamer, StreamOptions
from gnss.sim.trajectory import as_trajectory, boat_path

__all__ = ["AntennaTruth", "Constellation", "DEFAULT_SIGNALS", "ErrorModel",
           "ObservationSimulator", "RtcmStreamer", "SimEpoch", "StreamOptions", "as_trajectory",
           "boat_path", "galileo_fnav", "make_constellation"]
