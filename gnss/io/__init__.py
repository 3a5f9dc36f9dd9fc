"""Reading receiver data: framing of mixed binary streams, the UBX / RTCM3 / RINEX decoders,
navigation-message decoders, and :func:`read_log` / :class:`StreamDecoder` over all of them
(bytes -> messages -> observations, ephemerides, station and receiver products)."""

from gnss.io.logdata import LogData, collect
from gnss.io.reader import StreamDecoder, iter_log, read_log, time_hint_from_name

__all__ = ["LogData", "StreamDecoder", "collect", "iter_log", "read_log", "time_hint_from_name"]
