"""RINEX 2.10/2.11/3.0x observation and navigation readers, RINEX 3.04 writers.

Readers produce the project's model (:class:`gnss.obs.Epoch`,
:class:`gnss.models.ephemeris.EphemerisStore`),
all times GPST. Malformed lines are reported as :class:`Reject` (file, line, reason), never raised;
a file that is not RINEX raises ValueError naming it, an unreadable path OSError.
"""

from gnss.io.rinex.common import Reject, RinexKind, is_rinex, sniff
from gnss.io.rinex.nav_reader import (RinexNavFile, RinexNavHeader, RinexNavReader, iter_rinex_nav,
                                      read_rinex_nav)
from gnss.io.rinex.nav_writer import write_rinex_nav
from gnss.io.rinex.obs_header import RinexObsHeader, v2_to_v3
from gnss.io.rinex.obs_reader import RinexObsFile, RinexObsReader, iter_rinex_obs, read_rinex_obs
from gnss.io.rinex.obs_writer import build_obs_header, write_rinex_obs

__all__ = [
    "Reject", "RinexKind", "is_rinex", "sniff", "RinexNavFile", "RinexNavHeader", "RinexNavReader",
    "iter_rinex_nav", "read_rinex_nav", "write_rinex_nav", "RinexObsHeader", "v2_to_v3",
    "RinexObsFile", "RinexObsReader", "iter_rinex_obs", "read_rinex_obs", "build_obs_header",
    "write_rinex_obs",
]
