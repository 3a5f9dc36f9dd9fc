"""RINEX observation header: the dataclass shared by reader and writer, its parser, and the
RINEX 2 -> RINEX 3 observation-type mapping.

RINEX 2 mapping (RTKLIB ``convcode`` for versions <= 2.11, which follows RINEX 3.04 Table A.x):

=========  ======  ==========  =======  =======  ==========
RINEX 2    GPS     GLONASS     Galileo  QZSS     SBAS
=========  ======  ==========  =======  =======  ==========
C1         C1C     C1C         C1X      C1C      C1C
P1         C1W     C1P         -        -        -
L1 D1 S1   x1C     x1C         x1X      x1C      x1C
C2         C2X     C2C         -        C2X      -
P2         C2W     C2P         -        -        -
L2 D2 S2   x2W     x2P         -        x2X      -
x5         x5X     -           x5X      x5X      x5X
x6 x7 x8   -       -           x6X..    x6X      -
=========  ======  ==========  =======  =======  ==========

So RINEX 2 L1 shares signal ``1C`` with C1 and L2 shares ``2W`` (GPS) / ``2P`` (GLONASS) with P2,
as the receivers of that era tracked them. GPS C2 in RINEX 2.10/2.11 is L2C, whose RINEX 3 code
depends on the tracked component (2S/2L/2X): like RTKLIB we use the generic ``2X``, not ``2C``
(which RINEX 3 reserves for L2 C/A).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from gnss.io.rinex.common import Reject, fnum, label, not_rinex, parse_datetime, sniff_line, to_gpst
from gnss.time import GPSTime

_V2_BAND = {  # band digit -> (GPS, GLONASS, Galileo, QZSS, SBAS) attribute
    "1": {"G": "C", "R": "C", "E": "X", "J": "C", "S": "C"},
    "2": {"G": "W", "R": "P", "J": "X"},
    "5": {"G": "X", "E": "X", "J": "X", "S": "X"},
    "6": {"E": "X", "J": "X"},
    "7": {"E": "X"},
    "8": {"E": "X"},
}
_V2_SPECIAL = {
    "P1": {"G": "C1W", "R": "C1P"},
    "P2": {"G": "C2W", "R": "C2P"},
    "C2": {"G": "C2X", "R": "C2C", "J": "C2X"},
}


def v2_to_v3(system: str, obs_type: str) -> str | None:
    """RINEX 3 observation type (``C1C``) for a RINEX 2 type (``C1``) on a system; None if the
    type has no meaning there."""
    t = obs_type.strip().upper()
    if len(t) != 2:
        return None
    if t in _V2_SPECIAL:
        return _V2_SPECIAL[t].get(system)
    if t[0] not in "CLDS":
        return None
    attr = _V2_BAND.get(t[1], {}).get(system)
    return None if attr is None else t[0] + t[1] + attr


@dataclass
class RinexObsHeader:
    """Header of a RINEX observation file (also the input of the writer).

    ``approx_pos``: approximate marker position, ECEF [m] (None if absent or zero).
    ``antenna_delta_hen``: antenna height, east, north eccentricity [m].
    ``obs_types``: RINEX 3 types per system (``{"G": ["C1C", "L1C", ...]}``); for RINEX 2 files
    these are the mapped types and ``v2_obs_types`` holds the original list.
    ``interval`` [s]; ``time_first``/``time_last`` GPST; ``time_system`` of the epoch lines.
    ``glo_fcn``: GLONASS frequency channel numbers by satellite (``{"R01": 1}``).
    """

    version: float = 3.04
    file_type: str = "O"
    sat_system: str = "M"
    program: str = ""
    run_by: str = ""
    date: str = ""
    marker_name: str = ""
    marker_number: str = ""
    observer: str = ""
    agency: str = ""
    receiver_number: str = ""
    receiver_type: str = ""
    receiver_version: str = ""
    antenna_number: str = ""
    antenna_type: str = ""
    approx_pos: tuple[float, float, float] | None = None
    antenna_delta_hen: tuple[float, float, float] = (0.0, 0.0, 0.0)
    obs_types: dict[str, list[str]] = field(default_factory=dict)
    v2_obs_types: list[str] = field(default_factory=list)
    interval: float | None = None
    time_first: GPSTime | None = None
    time_last: GPSTime | None = None
    time_system: str = "GPS"
    glo_fcn: dict[str, int] = field(default_factory=dict)
    leap_seconds: int | None = None
    signal_strength_unit: str = ""
    comments: list[str] = field(default_factory=list)
    n_header_lines: int = 0


_GLO_SLOT = re.compile(r"R\s?(\d{1,2})\s+([+-]?\d{1,2})")


def _time_line(line: str, h: RinexObsHeader) -> GPSTime:
    ts = line[48:51].strip() or h.time_system
    d = parse_datetime(int(line[0:6]), int(line[6:12]), int(line[12:18]), int(line[18:24]),
                       int(line[24:30]), float(line[30:43]))
    return to_gpst(d, ts)


def _three(line: str) -> tuple[float, float, float]:
    """The three F14.4 fields of an APPROX POSITION XYZ / ANTENNA: DELTA H/E/N line. F14.4
    keeps a blank before every value a station can have, so the fields are read as blank-
    separated numbers: that is the same for a file that follows the columns and right for
    writers one column off (gLAB's demo files: '   4789028.4701    176610.0133 ...', whose
    second column field read '1    176610.01' and the position was lost)."""
    parts = line[:60].split()
    if len(parts) == 3:
        return fnum(parts[0]), fnum(parts[1]), fnum(parts[2])
    return fnum(line[0:14]), fnum(line[14:28]), fnum(line[28:42])


def parse_obs_header(lines: list[str], name: str, rejects: list[Reject],
                     first_line: int = 1) -> RinexObsHeader:
    """Parse the header from ``lines`` (all lines of the file or at least the header), the
    first of them line ``first_line`` of the file (1-based; the lines of rejects count from it).

    ValueError (naming ``name``) if this is not a RINEX observation file or the header never ends;
    malformed optional lines are appended to ``rejects``.
    """
    if not lines:
        raise ValueError(f"{name}: empty file, not a RINEX observation file")
    kind = sniff_line(lines[0])
    if kind is None:
        raise not_rinex(name, lines[0])
    if kind.file_type != "O":
        raise ValueError(f"{name}: RINEX type {kind.file_type!r} is not an observation file")
    # RINEX 4 observation records are RINEX 3.05's; its header only adds labels (DOI, LICENSE
    # OF USE, STATION INFORMATION) that a reader may pass over
    if not 2.0 <= kind.version < 5.0:
        raise ValueError(f"{name}: RINEX version {kind.version} not supported (2.xx, 3.xx, 4.xx)")
    h = RinexObsHeader(version=kind.version, file_type="O", sat_system=kind.system.strip() or "G")
    h.time_system = "GLO" if (kind.version < 3 and h.sat_system == "R") else "GPS"
    v3_pending: tuple[str, int] | None = None  # (system, count) of a continued OBS TYPES
    v2_count = 0
    extra_types: list[tuple[int, str]] = []  # (line, type) listed beyond the header's count
    for i, line in enumerate(lines[1:], start=first_line + 1):
        lab = label(line)
        try:
            if lab == "END OF HEADER":
                h.n_header_lines = i
                break
            if lab == "PGM / RUN BY / DATE":
                h.program, h.run_by, h.date = (line[0:20].strip(), line[20:40].strip(),
                                               line[40:60].strip())
            elif lab == "COMMENT":
                h.comments.append(line[:60].rstrip())
            elif lab == "MARKER NAME":
                h.marker_name = line[:60].strip()
            elif lab == "MARKER NUMBER":
                h.marker_number = line[:20].strip()
            elif lab == "OBSERVER / AGENCY":
                h.observer, h.agency = line[0:20].strip(), line[20:60].strip()
            elif lab == "REC # / TYPE / VERS":
                h.receiver_number, h.receiver_type, h.receiver_version = (
                    line[0:20].strip(), line[20:40].strip(), line[40:60].strip())
            elif lab == "ANT # / TYPE":
                h.antenna_number, h.antenna_type = line[0:20].strip(), line[20:40].strip()
            elif lab == "APPROX POSITION XYZ":
                pos = _three(line)
                h.approx_pos = None if pos == (0.0, 0.0, 0.0) else pos
            elif lab == "ANTENNA: DELTA H/E/N":
                h.antenna_delta_hen = _three(line)
            elif lab == "# / TYPES OF OBSERV":
                if line[0:6].strip():
                    v2_count = int(line[0:6])
                for k in range(9):
                    t = line[6 + 6 * k:12 + 6 * k].strip()
                    if t and len(h.v2_obs_types) < v2_count:
                        h.v2_obs_types.append(t)
                    elif t:
                        extra_types.append((i, t))
            elif lab == "SYS / # / OBS TYPES":
                if line[0] != " ":
                    v3_pending = (line[0], int(line[3:6]))
                    h.obs_types[line[0]] = []
                if v3_pending is None:
                    raise ValueError("continuation without a system")
                sys, n = v3_pending
                for k in range(13):
                    t = line[7 + 4 * k:10 + 4 * k].strip()
                    if t and len(h.obs_types[sys]) < n:
                        h.obs_types[sys].append(t)
                    elif t:
                        extra_types.append((i, f"{sys} {t}"))
            elif lab == "INTERVAL":
                h.interval = fnum(line[0:10]) or None
            elif lab == "TIME OF FIRST OBS":
                h.time_system = line[48:51].strip() or h.time_system
                h.time_first = _time_line(line, h)
            elif lab == "TIME OF LAST OBS":
                h.time_last = _time_line(line, h)
            elif lab == "GLONASS SLOT / FRQ #":
                for m in _GLO_SLOT.finditer(line[4:60]):
                    h.glo_fcn[f"R{int(m.group(1)):02d}"] = int(m.group(2))
            elif lab == "LEAP SECONDS":
                h.leap_seconds = int(line[0:6])
            elif lab == "SIGNAL STRENGTH UNIT":
                h.signal_strength_unit = line[:20].strip()
        except (ValueError, IndexError) as e:
            rejects.append(Reject(name, i, f"malformed header line {lab!r}: {e}"))
    else:
        raise ValueError(f"{name}: RINEX header has no END OF HEADER ({len(lines)} lines)")
    if extra_types:
        # the records are read by the count, as RINEX says and RTKLIB does; the types past it
        # have no column, so their values in the records are passed over -- say so
        rejects.append(Reject(name, extra_types[0][0], "observation types listed beyond the header's "
                              f"count, not read: {' '.join(t for _, t in extra_types)}"))
    if kind.version < 3:
        if not h.v2_obs_types:
            raise ValueError(f"{name}: RINEX 2 header has no '# / TYPES OF OBSERV'")
        for sys in "GREJS":
            mapped = [v2_to_v3(sys, t) for t in h.v2_obs_types]
            h.obs_types[sys] = [t for t in mapped if t]
    elif not h.obs_types:
        # Legal for a file of empty epochs (our writer makes one from a log without signals);
        # any satellite line is then rejected as having no observation types.
        rejects.append(Reject(name, h.n_header_lines, "header has no SYS / # / OBS TYPES"))
    return h
