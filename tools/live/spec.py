"""Stream SPECs: one readable syntax for the inputs and outputs of ``coopland live``.

Inputs::

    serial:/dev/ttyACM0[:BAUD]               pyserial, default 115200 baud
    tcp://HOST:PORT                          TCP client
    tcpsrv://[HOST]:PORT                     TCP server (listens; reads every client)
    udp://[HOST]:PORT                        UDP datagrams received on PORT
    ntrip://[USER[:PASS]@]HOST[:PORT]/MOUNT[?v=1|2][&gga=S]
                                             NTRIP client (port 2101; v: protocol, default
                                             2 with a fall-back to 1; gga: send the rover's
                                             GGA upstream every S seconds)
    file:PATH[?speed=1|10|max]               replay of a log paced by its own epoch times

Outputs: ``[FORMAT+]TRANSPORT`` with FORMAT ``pos`` (RTKLIB .pos lines, the default),
``nmea`` (GGA, RMC, HDT in moving-base) or ``json`` (one object per line), and TRANSPORT
``file:PATH``, ``tcpsrv://[HOST]:PORT``, ``tcp://HOST:PORT``, ``udp://HOST:PORT``,
``serial:DEVICE[:BAUD]`` or ``stdout``.

Passwords never leave this module in clear text: :meth:`StreamSpec.redacted` (also ``str``)
writes ``user:***@host``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from urllib.parse import parse_qsl, unquote

INPUT_FORMS = (
    "serial:DEVICE[:BAUD]",
    "tcp://HOST:PORT",
    "tcpsrv://[HOST]:PORT",
    "udp://[HOST]:PORT",
    "ntrip://[USER[:PASS]@]HOST[:PORT]/MOUNT[?v=1|2][&gga=SECONDS]",
    "file:PATH[?speed=1|10|max]",
)
OUTPUT_FORMATS = ("pos", "nmea", "json")
OUTPUT_FORMS = (
    "file:OUT.pos",
    "[pos|nmea|json]+file:PATH",
    "[pos|nmea|json]+tcpsrv://[HOST]:PORT",
    "[pos|nmea|json]+tcp://HOST:PORT",
    "[pos|nmea|json]+udp://HOST:PORT",
    "[pos|nmea|json]+serial:DEVICE[:BAUD]",
    "[pos|nmea|json+]stdout",
)
NTRIP_PORT = 2101
DEFAULT_BAUD = 115200


class SpecError(ValueError):
    """A SPEC that does not parse: the message names it and lists the accepted forms."""


def forms_text(output: bool = False) -> str:
    return "\n".join("  " + f for f in (OUTPUT_FORMS if output else INPUT_FORMS))


@dataclass(frozen=True)
class StreamSpec:
    """A parsed SPEC. ``kind``: serial, tcp, tcpsrv, udp, ntrip, file, stdout. ``fmt``: the
    output format (pos, nmea, json) or "" for inputs. ``speed``: replay speed of a file
    (math.inf = as fast as possible). ``ntrip_version``: 1, 2 or 0 (2, falling back to 1).
    ``gga_s``: seconds between GGA sentences sent upstream (0 = none)."""

    kind: str
    text: str = field(repr=False)
    fmt: str = ""
    host: str = ""
    port: int = 0
    path: str = ""
    baud: int = DEFAULT_BAUD
    user: str = ""
    password: str = field(default="", repr=False)
    mount: str = ""
    ntrip_version: int = 0
    gga_s: float = 0.0
    speed: float = 1.0

    @property
    def realtime(self) -> bool:
        """False only for a file replayed as fast as possible (never late, only ended)."""
        return not (self.kind == "file" and math.isinf(self.speed))

    def redacted(self) -> str:
        """The SPEC as a user wrote it, with the password replaced by ``***``."""
        head = f"{self.fmt}+" if self.fmt else ""
        if self.kind == "ntrip":
            cred = ""
            if self.user or self.password:
                cred = self.user + (":***" if self.password else "") + "@"
            q = []
            if self.ntrip_version:
                q.append(f"v={self.ntrip_version}")
            if self.gga_s:
                q.append(f"gga={self.gga_s:g}")
            return (f"{head}ntrip://{cred}{self.host}:{self.port}/{self.mount}"
                    + (f"?{'&'.join(q)}" if q else ""))
        if self.kind == "serial":
            return f"{head}serial:{self.path}:{self.baud}"
        if self.kind in ("tcp", "tcpsrv", "udp"):
            return f"{head}{self.kind}://{self.host}:{self.port}"
        if self.kind == "file":
            sp = "" if self.fmt else ("?speed=max" if math.isinf(self.speed)
                                      else f"?speed={self.speed:g}")
            return f"{head}file:{self.path}{sp}"
        return f"{head}stdout"

    def __str__(self) -> str:
        return self.redacted()


def _fail(text: str, why: str, output: bool) -> SpecError:
    role = "output" if output else "input"
    shown = _mask_password(text)
    return SpecError(f"{role} SPEC {shown!r}: {why}. Accepted forms:\n{forms_text(output)}")


def _mask_password(text: str) -> str:
    """Best-effort masking of ``user:pass@`` in a string that may not even parse."""
    if "://" in text and "@" in text:
        scheme, rest = text.split("://", 1)
        cred, _, tail = rest.rpartition("@")
        if ":" in cred:
            cred = cred.split(":", 1)[0] + ":***"
        return f"{scheme}://{cred}@{tail}"
    return text


def _port(text: str, value: str, output: bool) -> int:
    try:
        p = int(value)
    except ValueError:
        raise _fail(text, f"port {value!r} is not a number", output) from None
    if not 0 < p < 65536:
        raise _fail(text, f"port {p} out of range 1..65535", output)
    return p


def _host_port(text: str, body: str, output: bool, need_host: bool) -> tuple[str, int]:
    host, sep, port = body.rpartition(":")
    if not sep:
        raise _fail(text, "expected HOST:PORT" if need_host else "expected [HOST]:PORT", output)
    host = host.strip("[]")
    if need_host and not host:
        raise _fail(text, "a host is needed", output)
    return host, _port(text, port, output)


def _serial(text: str, body: str, output: bool) -> StreamSpec:
    dev, baud = body, DEFAULT_BAUD
    head, sep, tail = body.rpartition(":")
    if sep and tail.isdigit():
        dev, baud = head, int(tail)
    if not dev:
        raise _fail(text, "a device path is needed (serial:/dev/ttyACM0:115200)", output)
    if baud <= 0:
        raise _fail(text, f"baud rate {baud} must be positive", output)
    return StreamSpec("serial", text, path=dev, baud=baud)


def _file(text: str, body: str, output: bool) -> StreamSpec:
    path, _, query = body.partition("?")
    if not path:
        raise _fail(text, "a file path is needed", output)
    speed = 1.0
    for k, v in parse_qsl(query, keep_blank_values=True):
        if k != "speed" or output:
            raise _fail(text, f"unknown option {k!r}" + ("" if output else " (only speed=)"),
                        output)
        if v == "max":
            speed = math.inf
        else:
            try:
                speed = float(v)
            except ValueError:
                raise _fail(text, f"speed {v!r}: a positive number or max", output) from None
            if not (speed > 0 and math.isfinite(speed)):
                raise _fail(text, f"speed {v!r}: a positive number or max", output)
    return StreamSpec("file", text, path=path, speed=speed)


def _ntrip(text: str, body: str) -> StreamSpec:
    rest, _, query = body.partition("?")
    cred, at, hostpart = rest.rpartition("@")
    if not at:
        hostpart = rest
    user, password = "", ""
    if cred:
        u, _, p = cred.partition(":")
        user, password = unquote(u), unquote(p)
    hp, slash, mount = hostpart.partition("/")
    if not slash or not mount or "/" in mount:
        raise _fail(text, "a mount point is needed (ntrip://HOST:PORT/MOUNT)", False)
    host, sep, port = hp.rpartition(":")
    if not sep:
        host, port = hp, str(NTRIP_PORT)
    if not host:
        raise _fail(text, "a caster host is needed", False)
    version, gga = 0, 0.0
    for k, v in parse_qsl(query, keep_blank_values=True):
        if k == "v":
            if v not in ("1", "2"):
                raise _fail(text, f"v={v!r}: NTRIP version 1 or 2", False)
            version = int(v)
        elif k == "gga":
            try:
                gga = float(v)
            except ValueError:
                raise _fail(text, f"gga={v!r}: seconds between GGA sentences", False) from None
            if not gga > 0:
                raise _fail(text, f"gga={v!r}: seconds between GGA sentences (> 0)", False)
        else:
            raise _fail(text, f"unknown option {k!r} (v=, gga=)", False)
    return StreamSpec("ntrip", text, host=host, port=_port(text, port, False), user=user,
                      password=password, mount=unquote(mount), ntrip_version=version,
                      gga_s=gga)


def parse_input(text: str) -> StreamSpec:
    """An input SPEC (see the module docstring); SpecError names it and lists the forms."""
    return _parse(text, output=False)


def parse_output(text: str) -> StreamSpec:
    """An output SPEC ``[FORMAT+]TRANSPORT``; the default format is ``pos``."""
    return _parse(text, output=True)


def _parse(text: str, output: bool) -> StreamSpec:
    if not isinstance(text, str) or not text.strip():
        raise _fail(str(text), "empty", output)
    text = text.strip()
    fmt, body = "", text
    if output:
        head, plus, tail = text.partition("+")
        if plus and head in OUTPUT_FORMATS:
            fmt, body = head, tail
        elif plus and ":" not in head and "/" not in head:
            raise _fail(text, f"unknown output format {head!r} (pos, nmea, json)", output)
        fmt = fmt or "pos"
    if body == "stdout":
        if not output:
            raise _fail(text, "stdout is an output, not an input", output)
        return StreamSpec("stdout", text, fmt=fmt)
    scheme, sep, rest = body.partition("://")
    if sep:
        if scheme == "ntrip":
            if output:
                raise _fail(text, "NTRIP is an input here (caster client)", output)
            spec = _ntrip(text, rest)
        elif scheme in ("tcp", "tcpsrv", "udp"):
            host, port = _host_port(text, rest, output,
                                    need_host=scheme == "tcp" or (output and scheme == "udp"))
            spec = StreamSpec(scheme, text, host=host, port=port)
        else:
            raise _fail(text, f"unknown stream type {scheme!r}", output)
    else:
        scheme, sep, rest = body.partition(":")
        if sep and scheme == "serial":
            spec = _serial(text, rest, output)
        elif sep and scheme == "file":
            spec = _file(text, rest, output)
        else:
            raise _fail(text, "no stream type (serial:, tcp://, tcpsrv://, udp://, ntrip://, "
                        "file:" + (", stdout" if output else "") + ")", output)
    if output:
        return StreamSpec(**{**spec.__dict__, "fmt": fmt})
    return spec
