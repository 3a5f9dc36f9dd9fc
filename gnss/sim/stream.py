"""Simulated epochs as the RTCM3 byte stream a receiver or base station would send.

:class:`RtcmStreamer` turns one antenna's :class:`~gnss.sim.observations.SimEpoch` sequence
into bytes: 1013 (dates the stream) first, 1005 station position every ``station_every_s``
(base stations only), each tracked satellite's broadcast ephemeris when first seen, when its
issue changes and every ``ephemeris_every_s``, and MSM7 (or MSM4) observations every epoch.
The bytes go through :class:`gnss.io.reader.StreamDecoder` like a real receiver's, which is how
the landing simulator puts GNSS in the loop.

:class:`UbxStreamer` writes the same epochs as a u-blox receiver logs them (MON-VER once, then
RXM-RAWX every epoch); concatenating its bytes with an RtcmStreamer's makes a base log that
holds one receiver's observations twice, in two protocols, as u-blox bases record them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gnss.io.rtcm.encode import RtcmEncoder, encode_1013, encode_ephemeris, encode_station
from gnss.io.ubx_encode import encode_mon_ver, encode_rawx
from gnss.sim.constellation import Constellation
from gnss.sim.observations import SimEpoch


@dataclass(frozen=True, slots=True)
class StreamOptions:
    """What a stream carries besides observations. ``station_ecef`` [m] makes it a base
    stream (1005); ``msm`` 4 or 7; ``systems`` to encode (MSM and ephemerides); ``rate_sign``
    -1: MSM7 phase-range rates with the wrong sign (see :func:`gnss.io.rtcm.encode.encode_msm`)."""

    station_ecef: tuple[float, float, float] | None = None
    station_every_s: float = 10.0
    ephemeris_every_s: float = 60.0
    msm: int = 7
    systems: str = "GRECJ"
    date_message: bool = True
    rate_sign: int = 1


class RtcmStreamer:
    """Bytes of one station's RTCM3 stream, epoch by epoch (see module docstring)."""

    def __init__(self, constellation: Constellation, station_id: int,
                 options: StreamOptions = StreamOptions()) -> None:
        self.const = constellation
        self.station_id = station_id
        self.opts = options
        self.encoder = RtcmEncoder(station_id, options.msm, options.systems, options.rate_sign)
        self._started = False
        self._next_station: float | None = None
        self._next_eph: float | None = None
        self._sent: dict[str, tuple[int, float]] = {}

    def encode(self, se: SimEpoch) -> bytes:
        """The frames to send at this epoch, in the order a receiver sends them."""
        o = self.opts
        t = se.epoch.time
        out = []
        if not self._started:
            self._started = True
            if o.date_message:
                out.append(encode_1013(self.station_id, t))
            self._next_station = self._next_eph = t.seconds
        if o.station_ecef is not None and t.seconds >= self._next_station - 1e-6:
            out.append(encode_station(self.station_id, np.asarray(o.station_ecef), systems=o.systems))
            self._next_station += o.station_every_s
        periodic = t.seconds >= self._next_eph - 1e-6
        if periodic:
            self._next_eph += o.ephemeris_every_s
        for sat in sorted(se.epoch.sats):
            if sat[0] not in o.systems:
                continue
            eph = self.const.ephemeris(sat, se.truth.t_true)
            key = (eph.iode, eph.toe.seconds)
            if periodic or self._sent.get(sat) != key:
                out.append(encode_ephemeris(eph))
                self._sent[sat] = key
        out.append(self.encoder.epoch(se.epoch))
        return b"".join(out)


# What a NEO-M8P base says in MON-VER (the simulator's default u-blox receiver)
M8P_VERSION = ("ROM CORE 3.01 (107888)", "00080000",
               ("FWVER=HPG 1.40", "PROTVER=20.30", "MOD=NEO-M8P-2", "GPS;GLO;GAL;BDS"))


class UbxStreamer:
    """Bytes of a u-blox receiver's UBX log, epoch by epoch: MON-VER (``version``: software,
    hardware, extensions; None writes none) before the first epoch, then RXM-RAWX."""

    def __init__(self, version: tuple | None = M8P_VERSION, rawx_version: int = 1) -> None:
        self.version = version
        self.rawx_version = rawx_version
        self._started = False

    def encode(self, se: SimEpoch) -> bytes:
        out = b""
        if not self._started:
            self._started = True
            if self.version is not None:
                out = encode_mon_ver(*self.version)
        return out + encode_rawx(se.epoch, version=self.rawx_version)
