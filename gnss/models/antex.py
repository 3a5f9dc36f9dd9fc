"""Receiver antenna phase-centre models from IGS ANTEX 1.4 files (e.g. igs20.atx).

ANTEX is a fixed-column text format (record label in columns 61-80). Only type-mean
*receiver* antennas are kept: satellite antennas (serial field holding a PRN such as
``G01``) and individually calibrated antennas (a serial number) are counted in
:attr:`AntexFile.skipped`, not returned. We parse ANTEX ourselves because no maintained
Python package for it is installed here and the format is small.

Correction (RTKLIB ``antmodel`` convention, the one its RTK filter uses): the range model to
the antenna reference point (ARP) gets ``dant = -(pco_enu . e_enu) + pcv(zenith, azimuth)``
added, with ``e_enu`` the unit vector receiver -> satellite in the local ENU frame. Why
that sign: the phase centre sits at ARP + pco, so its distance to a far satellite is
|sat - ARP| - pco . e (shorter when the offset points towards the satellite); the PCV is the
angle-dependent remainder of the electrical phase centre, ANTEX values being added to that
range. Filter positions computed with this model are therefore ARPs.
"""

from __future__ import annotations

import difflib
import os
import re
from dataclasses import dataclass, field

import numpy as np

# ANTEX frequency code -> GPS code of the nearest GPS carrier, for antennas calibrated on GPS
# only (older files, many type-mean entries). RTKLIB applies its G01/G02/G05 values to every
# system by frequency slot; we prefer the system's own calibration and fall back by carrier
# proximity: E5b 1207.14 / B2I 1207.14 / B3 1268.52 / E6 1278.75 / L6 1278.75 MHz are closer
# to L2 (1227.60) than to L5 (1176.45); E5 AltBOC 1191.795 and B2a are taken as L5.
GPS_FALLBACK: dict[str, str] = {
    "R01": "G01", "R02": "G02",
    "E01": "G01", "E05": "G05", "E07": "G02", "E08": "G05", "E06": "G02",
    "C01": "G01", "C02": "G01", "C05": "G05", "C06": "G02", "C07": "G02", "C08": "G05",
    "J01": "G01", "J02": "G02", "J05": "G05", "J06": "G02",
}

_SAT_SERIAL = re.compile(r"^[GRECJSI]\d{2}$")
_AZI_FIELD = re.compile(r"^\s*[-+]?\d+(\.\d*)?\s*$")
_LABELS = frozenset((
    "ANTEX VERSION / SYST", "PCV TYPE / REFANT", "COMMENT", "END OF HEADER",
    "START OF ANTENNA", "TYPE / SERIAL NO", "METH / BY / # / DATE", "DAZI",
    "ZEN1 / ZEN2 / DZEN", "# OF FREQUENCIES", "VALID FROM", "VALID UNTIL", "SINEX CODE",
    "START OF FREQUENCY", "NORTH / EAST / UP", "END OF FREQUENCY", "START OF FREQ RMS",
    "END OF FREQ RMS", "END OF ANTENNA"))


def antenna_key(name: str) -> str:
    """Normalised antenna name ``"TYPE RADOME"`` of a user's or a log's descriptor
    (``"LEIAR25.R3 NONE"``, the 20-column ``"LEIAR25.R3      NONE"``, ``"LEIAR25.R3"``):
    upper case, one blank between type and radome, no radome means NONE. IGS type names
    hold no blanks, so the last word is the radome."""
    parts = name.strip().upper().split()
    if not parts:
        return ""
    if len(parts) == 1:
        t = parts[0]
        # a 16-character type run into its radome (columns 1-16 and 17-20 of ANTEX)
        return f"{t[:16]} {t[16:20]}" if len(t) > 16 else f"{t} NONE"
    return f"{' '.join(parts[:-1])} {parts[-1]}"


def _antex_type_key(field20: str) -> str:
    """:func:`antenna_key` of ANTEX ``TYPE / SERIAL NO`` columns 1-20 (type 1-16, radome
    17-20, blank radome = NONE)."""
    typ, rad = field20[:16].strip().upper(), field20[16:20].strip().upper()
    return f"{typ} {rad or 'NONE'}"


@dataclass(frozen=True)
class FrequencyPattern:
    """One ANTEX frequency block: pco_neu_m (3,) north/east/up [m]; zen_deg (k,) zenith
    nodes [deg]; noazi_m (k,) PCV [m]; azi_deg (j,) azimuth nodes [deg from north,
    clockwise] and pcv_m (j, k) [m], both empty when the file has no azimuth table."""

    pco_neu_m: np.ndarray
    zen_deg: np.ndarray
    noazi_m: np.ndarray
    azi_deg: np.ndarray
    pcv_m: np.ndarray

    def pcv(self, zen_deg, az_deg) -> np.ndarray:
        """PCV [m] at zenith angles / azimuths [deg]: linear in zenith (clamped to the grid
        ends, like RTKLIB's interpvar), bilinear with the azimuth table when there is one."""
        zen = np.asarray(zen_deg, float)
        if self.azi_deg.size == 0:
            return np.interp(zen, self.zen_deg, self.noazi_m)
        az = np.mod(np.asarray(az_deg, float), 360.0)
        # value per azimuth node at each zenith, then linear between azimuth nodes
        cols = np.stack([np.interp(zen, self.zen_deg, row) for row in self.pcv_m], axis=-1)
        j = np.clip(np.searchsorted(self.azi_deg, az, side="right") - 1, 0,
                    len(self.azi_deg) - 2)
        a0, a1 = self.azi_deg[j], self.azi_deg[j + 1]
        w = np.clip((az - a0) / (a1 - a0), 0.0, 1.0)
        v0 = np.take_along_axis(cols, np.asarray(j)[..., None], axis=-1)[..., 0]
        v1 = np.take_along_axis(cols, np.asarray(j + 1)[..., None], axis=-1)[..., 0]
        return v0 * (1.0 - w) + v1 * w


@dataclass(frozen=True)
class ReceiverAntenna:
    """Type-mean receiver antenna: ``name`` as :func:`antenna_key`; ``freqs`` ANTEX code
    (``G01``, ``E07``...) -> :class:`FrequencyPattern`; ``source`` file:line of the entry."""

    name: str
    freqs: dict[str, FrequencyPattern]
    source: str = ""

    def pattern(self, freq_code: str) -> FrequencyPattern:
        """The block for ``freq_code``, else that of the GPS code of the same band
        (:data:`GPS_FALLBACK`); ValueError when neither is in the file."""
        p = self.freqs.get(freq_code)
        if p is None:
            p = self.freqs.get(GPS_FALLBACK.get(freq_code, ""))
        if p is None:
            raise ValueError(f"antenna {self.name!r} ({self.source}): no {freq_code} pattern "
                             f"and no GPS fallback {GPS_FALLBACK.get(freq_code, '-')} "
                             f"(has {', '.join(sorted(self.freqs))})")
        return p

    def correction_m(self, freq_code: str, el_rad, az_rad):
        """Range correction [m] added to the model range to the ARP (RTKLIB convention, see
        the module docstring): -(pco_enu . e_enu) + pcv. ``el_rad`` elevation, ``az_rad``
        azimuth (from north, clockwise) of the satellite [rad]; scalars or arrays."""
        p = self.pattern(freq_code)
        el = np.asarray(el_rad, float)
        az = np.asarray(az_rad, float)
        ce = np.cos(el)
        n, e, u = p.pco_neu_m
        proj = n * np.cos(az) * ce + e * np.sin(az) * ce + u * np.sin(el)
        out = -proj + p.pcv(90.0 - np.degrees(el), np.degrees(az))
        return float(out) if out.ndim == 0 else out


@dataclass
class AntexFile:
    """Parsed ANTEX: ``receivers`` by :func:`antenna_key`; ``skipped`` reason -> count."""

    path: str
    receivers: dict[str, ReceiverAntenna] = field(default_factory=dict)
    skipped: dict[str, int] = field(default_factory=dict)

    def find(self, name: str) -> ReceiverAntenna:
        """The receiver antenna ``name`` (any spacing; no radome = NONE); ValueError listing
        the closest names in the file otherwise."""
        key = antenna_key(name)
        hit = self.receivers.get(key)
        if hit is not None:
            return hit
        typ = key.split(" ")[0]
        close = [k for k in self.receivers if k.split(" ")[0] == typ]
        close += [k for k in difflib.get_close_matches(key, self.receivers, n=5, cutoff=0.6)
                  if k not in close]
        raise ValueError(f"{self.path}: receiver antenna {key!r} not in the file "
                         f"({len(self.receivers)} receiver antennas); closest: "
                         f"{', '.join(close[:8]) or 'none'}")


class _Parser:
    def __init__(self, path: str) -> None:
        self.out = AntexFile(path)
        self.path = path

    def fail(self, lineno: int, msg: str) -> ValueError:
        return ValueError(f"{self.path}:{lineno}: {msg}")

    def num(self, lineno: int, text: str, what: str) -> float:
        try:
            return float(text)
        except ValueError:
            raise self.fail(lineno, f"{what}: not a number ({text.strip()!r})") from None

    def skip(self, why: str) -> None:
        self.out.skipped[why] = self.out.skipped.get(why, 0) + 1

    def parse(self, lines) -> AntexFile:
        ant = None          # dict of the antenna being read
        freq = None         # (code, dict) of the frequency block being read
        in_rms = False
        header = True
        for lineno, raw in enumerate(lines, 1):
            line = raw.rstrip("\r\n")
            # PCV rows (19+ values of 8 columns) run past column 60: their columns 61-80
            # are numbers, not a label
            label = line[60:80].strip()
            data_row = freq is not None and not in_rms and label not in _LABELS and (
                line[3:8] == "NOAZI" or _AZI_FIELD.match(line[:8]) is not None)
            if data_row:
                label = ""
            if header:
                if label == "END OF HEADER":
                    header = False
                elif label == "START OF ANTENNA":
                    raise self.fail(lineno, "START OF ANTENNA before END OF HEADER")
                continue
            if in_rms:
                in_rms = label != "END OF FREQ RMS"
                continue
            if label == "START OF ANTENNA":
                if ant is not None:
                    raise self.fail(lineno, "START OF ANTENNA inside an antenna "
                                            f"(started line {ant['line']})")
                ant = {"line": lineno, "freqs": {}, "dazi": None, "zen": None, "type": None}
            elif label == "END OF ANTENNA":
                if ant is None or freq is not None:
                    raise self.fail(lineno, "END OF ANTENNA without a matching start"
                                    if ant is None else "END OF ANTENNA inside a frequency")
                self._finish(ant, lineno)
                ant = None
            elif ant is None:
                if label and label != "COMMENT" and line.strip():
                    raise self.fail(lineno, f"record {label!r} outside an antenna")
            elif label == "TYPE / SERIAL NO":
                ant["type"] = line[0:20]
                ant["serial"] = line[20:40].strip()
            elif label == "DAZI":
                ant["dazi"] = self.num(lineno, line[2:8], "DAZI")
            elif label == "ZEN1 / ZEN2 / DZEN":
                z = [self.num(lineno, line[2 + 6 * i:8 + 6 * i], "ZEN1/ZEN2/DZEN")
                     for i in range(3)]
                if not (z[2] > 0 and z[1] > z[0]):
                    raise self.fail(lineno, f"zenith grid {z} (need ZEN2 > ZEN1, DZEN > 0)")
                ant["zen"] = z
            elif label == "START OF FREQUENCY":
                if freq is not None:
                    raise self.fail(lineno, "START OF FREQUENCY inside a frequency")
                if ant["zen"] is None or ant["dazi"] is None:
                    raise self.fail(lineno, "frequency before DAZI and ZEN1 / ZEN2 / DZEN")
                code = (line[3:4] + line[4:6].replace(" ", "0")).strip()  # 3X,A1,I2: "G 1"
                if not re.fullmatch(r"[A-Z]\d\d", code):
                    raise self.fail(lineno, f"frequency code {code!r} (expected e.g. G01)")
                freq = (code, {"line": lineno, "neu": None, "noazi": None, "azi": []})
            elif label == "END OF FREQUENCY":
                if freq is None:
                    raise self.fail(lineno, "END OF FREQUENCY without a matching start")
                ant["freqs"][freq[0]] = self._pattern(ant, freq[1], lineno)
                freq = None
            elif label == "START OF FREQ RMS":
                in_rms = True
            elif label == "NORTH / EAST / UP" and freq is not None:
                freq[1]["neu"] = [self.num(lineno, line[10 * i:10 * i + 10], "NORTH/EAST/UP")
                                  for i in range(3)]
            elif data_row:
                self._pcv_row(ant, freq[1], line, lineno)
            elif freq is not None and not label and line.strip():
                raise self.fail(lineno, f"unexpected record in frequency {freq[0]}: "
                                        f"{line[:40].strip()!r}")
            # other labelled records (METH / BY, SINEX CODE, VALID FROM, # OF FREQUENCIES,
            # COMMENT) carry nothing the range model uses
        if header:
            raise ValueError(f"{self.path}: no END OF HEADER (not an ANTEX file?)")
        if ant is not None:
            raise ValueError(f"{self.path}: antenna started at line {ant['line']} has no "
                             "END OF ANTENNA (truncated file?)")
        return self.out

    def _pcv_row(self, ant, f, line, lineno) -> None:
        z1, z2, dz = ant["zen"]
        k = int(round((z2 - z1) / dz)) + 1
        vals = []
        for i in range(k):
            text = line[8 + 8 * i:16 + 8 * i]
            if not text.strip():
                raise self.fail(lineno, f"{k} PCV values expected (zenith {z1:g}..{z2:g} "
                                        f"step {dz:g}), found {i}")
            vals.append(self.num(lineno, text, "PCV value") * 1e-3)
        if line[3:8] == "NOAZI":
            f["noazi"] = vals
        else:
            f["azi"].append((self.num(lineno, line[0:8], "azimuth"), vals, lineno))

    def _pattern(self, ant, f, lineno) -> FrequencyPattern:
        if f["neu"] is None or f["noazi"] is None:
            raise self.fail(lineno, "frequency block (started line "
                                    f"{f['line']}) lacks NORTH / EAST / UP or the NOAZI row")
        z1, z2, dz = ant["zen"]
        zen = z1 + dz * np.arange(len(f["noazi"]))
        azi = np.array([a for a, _, _ in f["azi"]], float)
        pcv = np.array([v for _, v, _ in f["azi"]], float).reshape(len(azi), len(zen))
        if ant["dazi"] > 0:
            want = np.arange(0.0, 360.0 + 1e-9, ant["dazi"])
            if azi.shape != want.shape or not np.allclose(azi, want):
                raise self.fail(lineno, f"DAZI {ant['dazi']:g}: azimuth rows 0..360 step "
                                        f"{ant['dazi']:g} expected, found {len(azi)} rows")
        elif len(azi):
            raise self.fail(f["azi"][0][2], "azimuth row although DAZI is 0")
        return FrequencyPattern(np.array(f["neu"], float) * 1e-3, zen,
                                np.array(f["noazi"], float), azi, pcv)

    def _finish(self, ant, lineno) -> None:
        if ant["type"] is None:
            raise self.fail(lineno, f"antenna started line {ant['line']} has no "
                                    "TYPE / SERIAL NO")
        if _SAT_SERIAL.match(ant["serial"]):
            self.skip("satellite antenna")
            return
        if ant["serial"]:
            self.skip("individually calibrated receiver antenna (serial number)")
            return
        key = _antex_type_key(ant["type"])
        if key in self.out.receivers:
            self.skip("duplicate receiver antenna (first kept)")
            return
        self.out.receivers[key] = ReceiverAntenna(key, ant["freqs"],
                                                  f"{self.path}:{ant['line']}")


_CACHE: dict[tuple, AntexFile] = {}


def load_antex(path: str | os.PathLike) -> AntexFile:
    """Parse the ANTEX file ``path`` (cached per path, size and mtime: igs20.atx is several
    MB and every solver of a run asks for it). OSError when unreadable, ValueError naming
    the file and line of a malformed record."""
    p = os.fspath(path)
    try:
        st = os.stat(p)
    except OSError as e:
        raise OSError(f"{p}: cannot read ANTEX file ({e.strerror})") from None
    key = (os.path.realpath(p), st.st_size, st.st_mtime_ns)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    with open(p, encoding="ascii", errors="replace") as f:
        out = _Parser(p).parse(f)
    if len(_CACHE) > 8:
        _CACHE.clear()
    _CACHE[key] = out
    return out


def read_antex(path: str | os.PathLike) -> dict[str, ReceiverAntenna]:
    """Type-mean receiver antennas of an ANTEX file by :func:`antenna_key`."""
    return load_antex(path).receivers


def antex_code(sat: str, rinex_code: str) -> str:
    """ANTEX frequency code of a signal: system letter + '0' + the RINEX band digit
    (G 1C -> G01, E 7Q -> E07, C 2I -> C02, C 6I -> C06, R 2C -> R02)."""
    return f"{sat[0]}0{rinex_code[0]}"


def row_corrections(antenna: ReceiverAntenna, sats: np.ndarray, codes: np.ndarray,
                    el_rad: np.ndarray, az_rad: np.ndarray) -> np.ndarray:
    """:meth:`ReceiverAntenna.correction_m` [m] of rows (satellite, RINEX code, el, az),
    one vectorized evaluation per ANTEX frequency code present."""
    out = np.zeros(len(sats))
    if len(sats) == 0:
        return out
    fc = np.char.add(np.char.add(np.asarray(sats).astype("U1"), "0"),
                     np.asarray(codes).astype("U1"))
    for c in np.unique(fc).tolist():
        sel = fc == c
        out[sel] = antenna.correction_m(c, el_rad[sel], az_rad[sel])
    return out


__all__ = ["AntexFile", "FrequencyPattern", "GPS_FALLBACK", "ReceiverAntenna", "antenna_key",
           "antex_code", "load_antex", "read_antex", "row_corrections"]
