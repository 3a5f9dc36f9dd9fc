"""Geoid undulation N [m] (geoid above the WGS 84 ellipsoid) from a global grid, for heights
above mean sea level: H = h - N.

NMEA GGA carries the altitude above mean sea level and the geoid separation N; an autopilot
(ArduPilot's NMEA driver) takes the altitude as MSL. Writing the ellipsoidal height there puts
the vehicle tens of metres off (about +40 m in Trondheim, -30 m in India).

The grids are not bundled (EGM96 at 15' is 4 MB); they are read where the systems' packages
put them:
- the PROJ ``.gtx`` grids (NOAA VDatum layout): ``egm96_15.gtx`` of Debian/Ubuntu's
  ``proj-data`` (``/usr/share/proj``), or of PROJ's user data directory after ``projsync``;
- GeographicLib's ``.pgm`` geoids (``egm96-5.pgm``, ``egm2008-1.pgm``, ... as
  ``geographiclib-get-geoids`` installs them under ``/usr/share/GeographicLib/geoids`` or
  ``/usr/local/share/GeographicLib/geoids``).
Both are read with numpy in a few lines each (no PROJ/GDAL binding is a dependency), and
interpolated bilinearly as PROJ does for vertical grids; on the 15' EGM96 grid that is
within about 0.2 m of the spherical-harmonic model even in the Himalaya, far below the
model's own metre-level error.

``COOPLAND_GEOID`` (a grid file, or ``none``) overrides the search, as ``--geoid`` does on the
command line.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

GTX_HEADER = 40
GTX_MISSING = -88.8888   # NOAA VDatum's "no data"

# Searched in this order by :func:`find_geoid`: the finest model first.
GRID_NAMES = ("egm2008-1.pgm", "egm2008-2_5.pgm", "egm96-5.pgm", "us_nga_egm96_15.gtx",
              "egm96_15.gtx", "egm2008-5.pgm", "egm84-15.pgm")


@dataclass(frozen=True)
class GeoidGrid:
    """Undulations [m] on a regular grid: ``values[i, j]`` at latitude ``lat0 + i dlat`` and
    longitude ``lon0 + j dlon`` [deg] (latitude ascending, longitude eastward and global:
    the column after the last is the first again)."""

    path: str
    lat0: float
    lon0: float
    dlat: float
    dlon: float
    values: np.ndarray   # (rows, cols) float, NaN where the grid has no data

    @property
    def name(self) -> str:
        return Path(self.path).name

    def undulation(self, lat_deg, lon_deg):
        """N [m] at geodetic latitude / longitude [deg] (scalars or arrays, broadcast);
        bilinear. Latitudes beyond the grid take its edge rows."""
        lat = np.asarray(lat_deg, float)
        lon = np.asarray(lon_deg, float)
        rows, cols = self.values.shape
        y = np.clip((lat - self.lat0) / self.dlat, 0.0, rows - 1.0)
        x = np.mod(lon - self.lon0, 360.0) / self.dlon
        i = np.minimum(np.floor(y).astype(np.intp), rows - 2)
        j = np.floor(x).astype(np.intp) % cols
        fy, fx = y - i, x - np.floor(x)
        v = self.values
        j1 = (j + 1) % cols
        n = ((1 - fy) * ((1 - fx) * v[i, j] + fx * v[i, j1])
             + fy * ((1 - fx) * v[i + 1, j] + fx * v[i + 1, j1]))
        return float(n) if n.ndim == 0 else n


def read_gtx(path: str | Path) -> GeoidGrid:
    """A NOAA VDatum / PROJ ``.gtx`` grid: a 40-byte big-endian header (south-west latitude,
    longitude, latitude and longitude spacing [deg] as doubles, rows and columns as int32),
    then rows x columns big-endian float32, south to north, west to east."""
    p = str(path)
    with open(p, "rb") as f:
        head = f.read(GTX_HEADER)
        if len(head) < GTX_HEADER:
            raise ValueError(f"{p}: {len(head)} bytes, shorter than a .gtx header ({GTX_HEADER})")
        lat0, lon0, dlat, dlon = np.frombuffer(head, ">f8", 4, 0).tolist()
        rows, cols = np.frombuffer(head, ">i4", 2, 32).tolist()
        if not (rows >= 2 and cols >= 2 and dlat > 0 and dlon > 0 and -90 <= lat0 <= 90):
            raise ValueError(f"{p}: not a .gtx grid (header: south-west {lat0}, {lon0}, "
                             f"spacing {dlat} x {dlon} deg, {rows} x {cols} points)")
        data = np.frombuffer(f.read(), ">f4")
    if data.size != rows * cols:
        raise ValueError(f"{p}: {data.size} values after the header, {rows} x {cols} = "
                         f"{rows * cols} expected (truncated file?)")
    _need_global(p, cols, dlon)
    v = data.reshape(rows, cols).astype(float)
    v[np.abs(v - GTX_MISSING) < 1e-3] = np.nan
    return GeoidGrid(p, lat0, _west(lon0), dlat, dlon, v)


def read_pgm(path: str | Path) -> GeoidGrid:
    """A GeographicLib geoid ``.pgm``: binary 16-bit PGM whose comments give ``Offset`` and
    ``Scale`` (N = Offset + Scale v); rows from latitude 90 down to -90, columns eastward from
    longitude 0 (https://geographiclib.sourceforge.io/C++/doc/geoid.html)."""
    p = str(path)
    with open(p, "rb") as f:
        raw = f.read()
    if not raw.startswith(b"P5"):
        raise ValueError(f"{p}: not a binary PGM (no P5 magic)")
    fields: list[bytes] = []
    meta: dict[str, float] = {}
    pos = 2
    while len(fields) < 3:
        while pos < len(raw) and raw[pos:pos + 1].isspace():
            pos += 1
        if raw[pos:pos + 1] == b"#":
            end = raw.index(b"\n", pos)
            words = raw[pos + 1:end].split()
            if len(words) == 2 and words[0] in (b"Offset", b"Scale"):
                meta[words[0].decode()] = float(words[1])
            pos = end + 1
            continue
        end = pos
        while end < len(raw) and not raw[end:end + 1].isspace():
            end += 1
        if end == pos:
            raise ValueError(f"{p}: PGM header ends early")
        fields.append(raw[pos:end])
        pos = end
    cols, rows, maxval = (int(x) for x in fields)
    if "Offset" not in meta or "Scale" not in meta:
        raise ValueError(f"{p}: PGM without GeographicLib's Offset and Scale comments: "
                         "not a geoid grid")
    if maxval != 65535:
        raise ValueError(f"{p}: PGM maximum {maxval}: a GeographicLib geoid has 16-bit values")
    if len(raw) < pos + 1 + 2 * rows * cols:
        raise ValueError(f"{p}: {len(raw) - pos - 1} bytes of data, {2 * rows * cols} expected "
                         f"for {cols} x {rows} points (truncated file?)")
    data = np.frombuffer(raw, ">u2", rows * cols, pos + 1)
    dlat, dlon = 180.0 / (rows - 1), 360.0 / cols
    _need_global(p, cols, dlon)
    v = meta["Offset"] + meta["Scale"] * data.reshape(rows, cols)[::-1].astype(float)
    return GeoidGrid(p, -90.0, 0.0, dlat, dlon, v)


def _need_global(p: str, cols: int, dlon: float) -> None:
    if abs(cols * dlon - 360.0) > 1e-6 * 360.0:
        raise ValueError(f"{p}: spans {cols * dlon:g} deg of longitude; only global grids are "
                         "read")


def _west(lon0: float) -> float:
    return (lon0 + 180.0) % 360.0 - 180.0


def read_geoid(path: str | Path) -> GeoidGrid:
    """A grid file by its content (``.gtx`` or GeographicLib ``.pgm``)."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            magic = f.read(2)
    except OSError as e:
        raise ValueError(f"geoid grid {p}: {e.strerror or e}") from None
    if magic == b"P5":
        return read_pgm(p)
    if p.suffix.lower() in (".tif", ".tiff"):
        raise ValueError(f"{p}: a GeoTIFF grid; coopland reads .gtx and GeographicLib .pgm "
                         "(gdal_translate -of GTX converts it)")
    return read_gtx(p)


def search_dirs() -> list[Path]:
    """Where :func:`find_geoid` looks: PROJ's data directories (``PROJ_DATA`` / ``PROJ_LIB``,
    the user's, the system's) and GeographicLib's geoid directories."""
    out: list[Path] = []
    for var in ("PROJ_DATA", "PROJ_LIB"):
        out += [Path(d) for d in os.environ.get(var, "").split(os.pathsep) if d]
    xdg = os.environ.get("XDG_DATA_HOME") or os.path.join(os.path.expanduser("~"), ".local", "share")
    out.append(Path(xdg) / "proj")
    gl = os.environ.get("GEOGRAPHICLIB_GEOID_PATH") or os.environ.get("GEOGRAPHICLIB_DATA")
    if gl:
        out.append(Path(gl) if gl.endswith("geoids") else Path(gl) / "geoids")
    out += [Path("/usr/share/proj"), Path("/usr/local/share/proj"),
            Path("/usr/share/GeographicLib/geoids"), Path("/usr/local/share/GeographicLib/geoids")]
    return out


def find_geoid() -> Path | None:
    """The first grid of :data:`GRID_NAMES` in :func:`search_dirs`, or None."""
    for name in GRID_NAMES:
        for d in search_dirs():
            p = d / name
            if p.is_file():
                return p
    return None


@lru_cache(maxsize=8)
def _load(path: str) -> GeoidGrid:
    return read_geoid(path)


def resolve_geoid(spec: str | None = None) -> GeoidGrid | None:
    """``spec``: a grid file, ``"none"`` (no geoid: ellipsoidal heights, separation 0) or
    None / ``"auto"`` (``COOPLAND_GEOID``, else :func:`find_geoid`). Loaded once per path.
    Raises ValueError naming the file when a given grid cannot be read."""
    env = spec in (None, "auto")
    s = os.environ.get("COOPLAND_GEOID", "auto") if env else spec
    if s == "none":
        return None
    if s == "auto":
        p = find_geoid()
        return _load(str(p)) if p is not None else None
    try:
        return _load(str(Path(s).expanduser()))
    except ValueError as e:
        raise ValueError(f"COOPLAND_GEOID={s}: {e}" if env else str(e)) from None


def msl_height(grid: GeoidGrid | None, lat_rad: float, lon_rad: float, h: float) -> tuple[float, float]:
    """(height above mean sea level [m], geoid separation N [m]) of an ellipsoidal height
    ``h`` [m]; without a grid (h, 0), which is what an NMEA receiver without a geoid model
    reports. A point where the grid has no data gives (h, 0) too."""
    if grid is None:
        return h, 0.0
    n = grid.undulation(math.degrees(lat_rad), math.degrees(lon_rad))
    if not math.isfinite(n):
        return h, 0.0
    return h - n, n


NO_GEOID_HINT = ("no geoid grid found: NMEA GGA altitudes are ellipsoidal heights with geoid "
                 "separation 0, which an autopilot reads as above mean sea level (tens of "
                 "metres off); install one (Debian/Ubuntu: apt-get install proj-data) or give "
                 "--geoid FILE (.gtx or GeographicLib .pgm), or --geoid none to keep "
                 "ellipsoidal heights and silence this")
