"""RINEX 3.04 observation writer from the project's :class:`gnss.obs.Epoch` model.

The header is built from the epochs: observation types per system (C/L/D/S of every signal code
seen, in code order), time of first/last observation, interval (median epoch spacing) and
GLONASS SLOT / FRQ #. Marker, receiver, antenna and approximate position come from an optional
:class:`RinexObsHeader`. Values are written F14.3 (the format's resolution: 1 mm, 0.001 cycle,
0.001 Hz, 0.001 dB-Hz); LLI on phase, SSI on every observable of the signal.

Not written: SYS / PHASE SHIFT (the model does not know the receivers' quarter-cycle alignment)
and GLONASS code-phase biases (the COD/PHS/BIS line is written with blank, i.e. unknown, values).
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from dataclasses import replace
from pathlib import Path
from typing import Iterable

from gnss.io.rinex.common import header_line
from gnss.io.rinex.obs_header import RinexObsHeader
from gnss.obs import Epoch, SignalObs

_MAX_F14_3 = 9999999999.999
_SYS_ORDER = "GRECJSI"


def _code_key(code: str) -> tuple[str, str]:
    return code[0], code[1:]


def build_obs_header(epochs: list[Epoch], info: RinexObsHeader | None = None) -> RinexObsHeader:
    """The header describing ``epochs``: ``info``'s station fields plus observation types,
    first/last epoch, interval (if not given) and GLONASS channels from the epochs."""
    h = replace(info) if info is not None else RinexObsHeader()
    h.version, h.file_type, h.time_system = 3.04, "O", "GPS"
    seen: dict[str, dict[str, set[str]]] = {}
    fcn = dict(h.glo_fcn)
    for ep in epochs:
        for sat, so in ep.sats.items():
            per = seen.setdefault(sat[0], {})
            if so.glo_fcn is not None:
                fcn[sat] = so.glo_fcn
            for sig in so.signals.values():
                obs = per.setdefault(sig.code, set())
                for letter, v in (("C", sig.pr), ("L", sig.cp), ("D", sig.dop), ("S", sig.cn0)):
                    if not math.isnan(v):
                        obs.add(letter)
    h.obs_types = {}
    for sys in sorted(seen, key=lambda s: _SYS_ORDER.find(s)):
        types = [o + code for code in sorted(seen[sys], key=_code_key) for o in "CLDS"
                 if o in seen[sys][code]]
        if types:
            h.obs_types[sys] = types
    h.glo_fcn = {s: fcn[s] for s in sorted(fcn)}
    systems = set(h.obs_types)
    h.sat_system = next(iter(systems)) if len(systems) == 1 else "M"
    if epochs:
        h.time_first, h.time_last = epochs[0].time, epochs[-1].time
        if h.interval is None and len(epochs) > 1:
            steps = sorted(b.time - a.time for a, b in zip(epochs, epochs[1:]))
            h.interval = round(steps[len(steps) // 2], 3) or None
    h.signal_strength_unit = "DBHZ"
    return h


def _time_fields(t: _dt.datetime) -> str:
    sec = t.second + t.microsecond * 1e-6
    return f"{t.year:6d}{t.month:6d}{t.day:6d}{t.hour:6d}{t.minute:6d}{sec:13.7f}"


def format_obs_header(h: RinexObsHeader) -> list[str]:
    """RINEX 3.04 header lines for ``h`` (each ends in a newline)."""
    out = [header_line(f"{3.04:9.2f}{'':11}{'OBSERVATION DATA':<20}{h.sat_system:<20}",
                       "RINEX VERSION / TYPE")]
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%d %H%M%S UTC")
    out.append(header_line(f"{'coopland':<20}{h.run_by[:20]:<20}{now:<20}", "PGM / RUN BY / DATE"))
    for c in h.comments:
        out.append(header_line(c[:60], "COMMENT"))
    out.append(header_line(h.marker_name[:60], "MARKER NAME"))
    if h.marker_number:
        out.append(header_line(h.marker_number[:20], "MARKER NUMBER"))
    out.append(header_line(f"{h.observer[:20]:<20}{h.agency[:40]:<40}", "OBSERVER / AGENCY"))
    out.append(header_line(f"{h.receiver_number[:20]:<20}{h.receiver_type[:20]:<20}"
                           f"{h.receiver_version[:20]:<20}", "REC # / TYPE / VERS"))
    out.append(header_line(f"{h.antenna_number[:20]:<20}{h.antenna_type[:20]:<20}", "ANT # / TYPE"))
    x, y, z = h.approx_pos if h.approx_pos is not None else (0.0, 0.0, 0.0)
    out.append(header_line(f"{x:14.4f}{y:14.4f}{z:14.4f}", "APPROX POSITION XYZ"))
    dh, de, dn = h.antenna_delta_hen
    out.append(header_line(f"{dh:14.4f}{de:14.4f}{dn:14.4f}", "ANTENNA: DELTA H/E/N"))
    for sys, types in h.obs_types.items():
        for k in range(0, len(types), 13):
            head = f"{sys}  {len(types):3d}" if k == 0 else " " * 6
            out.append(header_line(head + "".join(f" {t:3}" for t in types[k:k + 13]),
                                   "SYS / # / OBS TYPES"))
    out.append(header_line(h.signal_strength_unit or "DBHZ", "SIGNAL STRENGTH UNIT"))
    if h.interval:
        out.append(header_line(f"{h.interval:10.3f}", "INTERVAL"))
    if h.time_first is not None:
        out.append(header_line(_time_fields(h.time_first.to_datetime()) + "     GPS",
                               "TIME OF FIRST OBS"))
    if h.time_last is not None:
        out.append(header_line(_time_fields(h.time_last.to_datetime()) + "     GPS",
                               "TIME OF LAST OBS"))
    if "R" in h.obs_types or h.glo_fcn:
        items = list(h.glo_fcn.items())
        for k in range(0, max(1, len(items)), 8):
            head = f"{len(items):3d} " if k == 0 else " " * 4
            out.append(header_line(head + "".join(f"{s} {f:2d} " for s, f in items[k:k + 8]),
                                   "GLONASS SLOT / FRQ #"))
        out.append(header_line(" C1C " + " " * 8 + " C1P " + " " * 8 + " C2C " + " " * 8
                               + " C2P " + " " * 8, "GLONASS COD/PHS/BIS"))
    if h.leap_seconds is not None:
        out.append(header_line(f"{h.leap_seconds:6d}", "LEAP SECONDS"))
    out.append(header_line("", "END OF HEADER"))
    return out


def _field(v: float, lli: int, ssi: int) -> tuple[str, bool]:
    """A 16-column observation field and whether a value had to be dropped (out of F14.3)."""
    if math.isnan(v):
        return " " * 16, False
    if abs(v) > _MAX_F14_3:
        return " " * 16, True
    return f"{v:14.3f}{lli if lli else ' '}{ssi if ssi else ' '}", False


def format_epoch(ep: Epoch, obs_types: dict[str, list[str]]) -> tuple[list[str], int]:
    """Lines of one RINEX 3 epoch record and the number of values that did not fit F14.3."""
    t = ep.time.to_datetime()
    sec = t.second + t.microsecond * 1e-6
    sats = [s for s in sorted(ep.sats, key=lambda s: (_SYS_ORDER.find(s[0]), s))
            if ep.sats[s].signals and s[0] in obs_types]
    line = f"> {t.year:4d} {t.month:02d} {t.day:02d} {t.hour:02d} {t.minute:02d}{sec:11.7f}" \
           f"  {min(ep.flag, 1):1d}{len(sats):3d}"
    if not math.isnan(ep.clock_offset_s):
        line += f"{'':6}{ep.clock_offset_s:15.12f}"
    lines, dropped = [line + "\n"], 0
    for sat in sats:
        sigs = ep.sats[sat].signals
        parts = [sat]
        for typ in obs_types[sat[0]]:
            sig: SignalObs | None = sigs.get(typ[1:])
            if sig is None:
                parts.append(" " * 16)
                continue
            v = {"C": sig.pr, "L": sig.cp, "D": sig.dop, "S": sig.cn0}[typ[0]]
            f, bad = _field(v, sig.lli if typ[0] == "L" else 0, sig.ssi)
            dropped += bad
            parts.append(f)
        lines.append("".join(parts).rstrip() + "\n")
    return lines, dropped


def write_rinex_obs(path: str | os.PathLike, epochs: Iterable[Epoch],
                    header: RinexObsHeader | None = None) -> RinexObsHeader:
    """Write ``epochs`` (GPST) as a RINEX 3.04 observation file; returns the header written.

    ``header`` supplies station fields (marker, receiver, antenna, approx position ECEF [m],
    antenna delta [m]); observation types, times and GLONASS channels come from the epochs.
    Values beyond F14.3 are left blank and counted in the returned header's comments."""
    eps = list(epochs)
    h = build_obs_header(eps, header)
    body: list[str] = []
    dropped = 0
    for ep in eps:
        lines, bad = format_epoch(ep, h.obs_types)
        body.extend(lines)
        dropped += bad
    if dropped:
        h.comments = h.comments + [f"{dropped} values beyond F14.3 left blank"]
    p = Path(path)
    try:
        with open(p, "w", encoding="ascii", newline="\n") as f:
            f.writelines(format_obs_header(h))
            f.writelines(body)
    except OSError as e:
        raise OSError(f"{p}: cannot write RINEX observation file: {e.strerror or e}") from e
    return h
