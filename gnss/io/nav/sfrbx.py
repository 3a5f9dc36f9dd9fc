"""u-blox RXM-SFRBX navigation words -> ephemerides, for every system the F9 family tracks.

:class:`SubframeDecoder` keeps per-satellite partial sets across calls (subframes, pages, strings
arrive one at a time, seconds apart) and returns each product once, when its set is complete.
"""

from __future__ import annotations

from gnss.io.nav.beidou_d1d2 import BeidouDecoder
from gnss.io.nav.common import bump
from gnss.io.nav.galileo_fnav import FnavDecoder
from gnss.io.nav.galileo_inav import InavDecoder
from gnss.io.nav.glonass_strings import GlonassDecoder
from gnss.io.nav.gps_lnav import LnavDecoder
from gnss.models.ephemeris import GlonassEphemeris, KeplerEphemeris, KlobucharParams, UtcParams
from gnss.time import GPSTime

NavProduct = KeplerEphemeris | GlonassEphemeris | KlobucharParams | UtcParams

# u-blox gnssId values
GNSS_GPS, GNSS_SBAS, GNSS_GALILEO, GNSS_BEIDOU = 0, 1, 2, 3
GNSS_IMES, GNSS_QZSS, GNSS_GLONASS = 4, 5, 6

# sigId values whose SFRBX payload is a message type decoded here (u-blox F9/X20 interface
# descriptions): GPS/QZSS L1 C/A LNAV; Galileo E1-B and E5b-I I/NAV, E5a-I F/NAV; BeiDou B1I,
# B2I, B3I D1/D2; GLONASS L1OF/L2OF. Others (GPS L2C/L5 CNAV, Galileo E6, BeiDou B1C/B2a, SBAS)
# are counted as ``unsupported_<system>_sig<id>``.
_LNAV_SIGS = {0}
_INAV_SIGS = {1, 5}
_FNAV_SIGS = {3}
_BDS_D1D2_SIGS = {0, 1, 2, 3, 4, 10}
_GLO_SIGS = {0, 2}
_NAMES = {GNSS_GPS: "gps", GNSS_SBAS: "sbas", GNSS_GALILEO: "galileo", GNSS_BEIDOU: "beidou",
          GNSS_IMES: "imes", GNSS_QZSS: "qzss", GNSS_GLONASS: "glonass"}


class SubframeDecoder:
    """Stateful decoder of RXM-SFRBX navigation data.

    ``stats`` counts every message by outcome: ``<system>_parity_fail`` / ``galileo_crc_fail`` /
    ``glonass_hamming_fail`` (rejected words), ``beidou_bch_corrected`` (codewords repaired),
    ``<system>_page_not_used`` (almanac and other content no product needs),
    ``galileo_alert_page``, ``unsupported_<system>_sig<id>``, ``<system>_ephemeris`` and
    ``gps_iono_utc`` (products emitted), and ``messages`` (all calls).
    """

    def __init__(self) -> None:
        self.stats: dict[str, int] = {}
        self._gps = LnavDecoder("G", self.stats)
        self._qzss = LnavDecoder("J", self.stats)
        self._gal = InavDecoder(self.stats)
        self._fnav = FnavDecoder(self.stats)
        self._bds = BeidouDecoder(self.stats)
        self._glo = GlonassDecoder(self.stats)

    def incomplete(self) -> dict[str, list[str]]:
        """Satellites whose navigation data arrived but never formed a complete set (yet), per
        system letter: what a log ends with still held (e.g. GPS subframes 1-2 without 3)."""
        out: dict[str, list[str]] = {}
        for dec in (self._gps, self._qzss, self._gal, self._fnav, self._bds, self._glo):
            for sat in dec.held_satellites():
                out.setdefault(sat[0], []).append(sat)
        return {k: sorted(v) for k, v in out.items()}

    @property
    def time_ref(self) -> GPSTime | None:
        """Newest transmission time [GPST] decoded from GPS/Galileo/BeiDou navigation data."""
        times = [d.last_time for d in (self._gps, self._gal, self._fnav, self._bds, self._qzss)
                 if d.last_time is not None]
        return max(times) if times else None

    def feed(self, gnss_id: int, sv_id: int, sig_id: int, freq_id: int, words: list[int],
             near: GPSTime | None = None) -> list[NavProduct]:
        """Decode one SFRBX message.

        ``gnss_id``/``sv_id``/``sig_id``/``freq_id``: the u-blox fields (GLONASS channel =
        ``freq_id`` - 7); ``words``: the dwrd values (unsigned 32-bit ints, as pyubx2 gives
        them). ``near``: a GPST within a few months of the data, to resolve truncated week
        numbers (GPS 10-bit etc.); None = use the times decoded so far. GLONASS is dated by
        its own N4/NT day numbers or, until string 5 arrives, by the GPS/Galileo/BeiDou time
        decoded here (never by ``near``, which may be only a date).

        Returns the ephemerides (:class:`KeplerEphemeris`, :class:`GlonassEphemeris`), GPS
        :class:`KlobucharParams`/:class:`UtcParams` and BeiDou :class:`KlobucharParams`
        (``source`` starting "BDS") this message completed (usually none); each issue of data
        is returned once. Bad input never raises: it is counted in ``stats``.
        """
        bump(self.stats, "messages")
        try:
            words = [int(w) & 0xFFFFFFFF for w in words]
        except (TypeError, ValueError):
            bump(self.stats, "bad_words")
            return []
        name = _NAMES.get(gnss_id, f"gnss{gnss_id}")
        if gnss_id == GNSS_GPS and sig_id in _LNAV_SIGS and 1 <= sv_id <= 32:
            return self._gps.feed(sv_id, words, near)
        if gnss_id == GNSS_QZSS and sig_id in _LNAV_SIGS and 1 <= sv_id <= 10:
            return self._qzss.feed(sv_id, words, near)
        if gnss_id == GNSS_GALILEO and sig_id in _INAV_SIGS and 1 <= sv_id <= 36:
            return self._gal.feed(sv_id, sig_id, words, near)
        if gnss_id == GNSS_GALILEO and sig_id in _FNAV_SIGS and 1 <= sv_id <= 36:
            return self._fnav.feed(sv_id, words, near)
        if gnss_id == GNSS_BEIDOU and sig_id in _BDS_D1D2_SIGS and 1 <= sv_id <= 63:
            return self._bds.feed(sv_id, words, near)
        if gnss_id == GNSS_GLONASS and sig_id in _GLO_SIGS and (1 <= sv_id <= 32 or sv_id == 255):
            return self._glo.feed(sv_id, freq_id, words, self.time_ref)
        bump(self.stats, f"unsupported_{name}_sig{sig_id}")
        return []
