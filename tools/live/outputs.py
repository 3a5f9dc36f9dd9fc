"""Solution outputs of a live session: a format (pos, nmea, json) over a transport (file,
stdout, TCP server/client, UDP, serial: :mod:`tools.live.out_transports`). Whole lines are
written and flushed per epoch.

``pos``: the RTKLIB .pos of ``coopland post`` (same header lines, same columns, epochs
without a solution as ``%`` comments); a TCP client gets the header when it connects.
``nmea``: GGA and RMC (:mod:`gnss.solution.output`), plus HDT (base -> rover heading) in
moving-base mode. ``json``: one object per line — time, status, position, ENU baseline,
sigmas, satellites, ratio, age of differential, latency.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass, field

import numpy as np

from tools.live.out_transports import TRANSPORTS
from tools.live.spec import StreamSpec, parse_output
from tools.live.status import LiveSolution


@dataclass(frozen=True)
class OutputContext:
    """What the formats need to know of the session."""

    mode: str = "single"
    options: object = None          # RtkOptions (RTK modes) or None
    enu: bool = False               # pos: ENU baseline columns instead of llh
    time_format: str = "tow"
    inputs: list = field(default_factory=list)
    spp_options: object = None      # SppOptions of single mode (None: the defaults)
    geoid: object = None            # GeoidGrid of the NMEA altitudes (None: ellipsoidal)


# --- formats ---------------------------------------------------------------------------
class PosFormat:
    def __init__(self, ctx: OutputContext) -> None:
        from gnss.solution.output import PosWriter

        if ctx.mode == "single":
            from gnss.spp.solver import SppOptions

            from tools.cli.post import spp_header_lines

            extra = spp_header_lines(ctx.spp_options or SppOptions())
        else:
            from tools.cli.post_rtk import rtk_header_lines

            extra = rtk_header_lines(ctx.options)
        self.enu = ctx.enu and ctx.mode != "single"
        self._buf = io.StringIO()
        self.writer = PosWriter(self._buf, "enu" if self.enu else "llh", ctx.time_format,
                                comment_failures=True, program=f"coopland live --mode {ctx.mode}",
                                inputs=ctx.inputs, extra=extra)
        self.writer.write_header()
        self.header = self._take()

    def _take(self) -> str:
        text = self._buf.getvalue()
        self._buf.seek(0)
        self._buf.truncate()
        return text

    def format(self, ls: LiveSolution) -> str:
        s = ls.solution
        if self.enu:
            from tools.cli.post_rtk import relative_or_none

            s = relative_or_none(s)
        self.writer.write(s)
        return self._take()


class NmeaFormat:
    header = ""

    def __init__(self, ctx: OutputContext) -> None:
        self.heading = ctx.mode == "moving-base"
        self.geoid = ctx.geoid

    def format(self, ls: LiveSolution) -> str:
        from gnss.solution.output import nmea_gga, nmea_hdt, nmea_rmc

        s = ls.solution
        out = nmea_gga(s, geoid=self.geoid) + "\r\n" + nmea_rmc(s) + "\r\n"
        if self.heading:
            out += nmea_hdt(ls.heading_deg) + "\r\n"
        return out


def _num(v: float, nd: int = 4):
    return round(float(v), nd) if math.isfinite(v) else None


class JsonFormat:
    header = ""

    def __init__(self, ctx: OutputContext) -> None:
        pass

    def format(self, ls: LiveSolution) -> str:
        return json.dumps(solution_record(ls), separators=(",", ":")) + "\n"


def solution_record(ls: LiveSolution) -> dict:
    """The JSON object of one solution (positions ECEF and geodetic WGS84, baseline ENU at
    the base [m], sigmas ENU [m], times GPST)."""
    s = ls.solution
    week, tow = s.time.week_tow(3)
    rec = {"time": s.time.iso(), "week": week, "tow": tow,
           "status": ls.status_name, "q": s.status, "ns": s.ns, "sats": list(s.sats),
           "ratio": _num(s.ratio, 2), "age_s": _num(s.age_s, 3),
           "latency_ms": _num(1e3 * ls.latency_s, 2), "wait_ms": _num(1e3 * ls.wait_s, 2),
           "solve_ms": _num(1e3 * ls.solve_s, 2), "base_late": ls.base_late,
           "ecef": None, "llh": None, "enu": None, "sd_enu": None, "heading_deg": None}
    if s.ok and np.all(np.isfinite(s.pos)):
        lat, lon, h = s.llh
        rec["ecef"] = [float(v) for v in s.pos]  # full precision: comparable with post
        rec["llh"] = [_num(math.degrees(lat), 9), _num(math.degrees(lon), 9), _num(h)]
        rec["sd_enu"] = [_num(v) for v in s.sd_enu]
        enu = ls.baseline_enu
        if enu is not None:
            rec["enu"] = [_num(v) for v in enu]
            hd = ls.heading_deg
            rec["heading_deg"] = None if hd is None else _num(hd, 3)
    if s.reason:
        rec["reason"] = s.reason
    return rec


FORMATS = {"pos": PosFormat, "nmea": NmeaFormat, "json": JsonFormat}


class Output:
    """One output SPEC: ``open()``, ``write(LiveSolution)``, ``flush()``, ``close()``."""

    def __init__(self, spec: StreamSpec, ctx: OutputContext) -> None:
        if spec.kind not in TRANSPORTS:
            raise ValueError(f"{spec.redacted()}: not an output")
        self.spec = spec
        self.format = FORMATS[spec.fmt or "pos"](ctx)
        self.transport = TRANSPORTS[spec.kind](spec)
        self.written = 0

    def open(self) -> None:
        self.transport.open(self.format.header)

    def write(self, ls: LiveSolution) -> None:
        self.transport.send(self.format.format(ls))
        self.written += 1

    def flush(self) -> None:
        f = getattr(self.transport, "f", None)
        if f is not None:
            f.flush()

    def close(self) -> None:
        self.transport.close()

    def __str__(self) -> str:
        return self.spec.redacted()


def make_output(o, ctx: OutputContext) -> Output:
    """An :class:`Output` from a SPEC string, a parsed spec, or an Output (returned as is)."""
    if isinstance(o, Output) or hasattr(o, "write") and hasattr(o, "open"):
        return o
    spec = o if isinstance(o, StreamSpec) else parse_output(str(o))
    return Output(spec, ctx)
