"""Broadcast navigation data decoders.

* :class:`SubframeDecoder` (:mod:`.sfrbx`): u-blox RXM-SFRBX words of GPS/QZSS LNAV, Galileo
  I/NAV, BeiDou D1/D2 and GLONASS strings -> :mod:`gnss.models.ephemeris` objects.
* :func:`ephemeris_from_rtcm` (:mod:`.rtcm_eph`): RTCM3 1019/1020/1042/1044/1045/1046.

All outputs follow :mod:`gnss.models.ephemeris` conventions: GPST times, radians, metres, seconds.
"""

from gnss.io.nav.rtcm_eph import EPHEMERIS_MESSAGES, ephemeris_from_rtcm
from gnss.io.nav.sfrbx import NavProduct, SubframeDecoder

__all__ = ["EPHEMERIS_MESSAGES", "NavProduct", "SubframeDecoder", "ephemeris_from_rtcm"]
