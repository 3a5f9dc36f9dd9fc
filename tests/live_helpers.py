"""Real parts for the live tests and benchmark: a paced log served over TCP (the stand-in
for a receiver's TCP port, or the input of a str2str caster), str2str casters, socat pty
pairs. Every process started here is stopped by its PID; only loopback addresses."""

from __future__ import annotations

import math
import os
import random
import shutil
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import numpy as np

from tools.live.pacing import ReplayClock
from tools.live.spec import parse_input
from tools.live.transports import FileSource, StreamEnded, epoch_bursts

LOOP = "127.0.0.1"
ROOT = str(Path(__file__).resolve().parent.parent)


def free_port() -> int:
    with socket.socket() as s:
        s.bind((LOOP, 0))
        return s.getsockname()[1]


def need(tool: str) -> str:
    import pytest

    path = shutil.which(tool)
    if path is None:
        pytest.skip(f"{tool} not installed (apt-get install -y rtklib socat)")
    return path


def assert_same(live, post, tol=1e-6, skip=()):
    """Epoch for epoch: same time (to 1 ns: a solution's time is the epoch's tag minus the
    receiver clock estimated with its position, so it moves with the last bits of the position
    just as the position does), same status, positions within ``tol`` [m]."""
    assert len(live) == len(post)
    bad = []
    for i, (a, p) in enumerate(zip(live, post)):
        if i in skip:
            continue
        s = a.solution
        d = float(np.max(np.abs(s.pos - p.pos))) if s.ok and p.ok else 0.0
        if abs(s.time - p.time) > 1e-9 or s.status != p.status or s.ok != p.ok or d > tol:
            bad.append((i, s.status, p.status, d, s.reason, p.reason))
    assert not bad, f"{len(bad)} epochs differ from post, first: {bad[:3]}"


def excerpt(path, seconds: float, out: Path) -> Path:
    """The first ``seconds`` of data of a log (whole epoch bursts), written to ``out``."""
    with open(path, "rb") as f, open(out, "wb") as g:
        first = None
        for t, data in epoch_bursts(f):
            if t is not None:
                first = t if first is None else first
                if t - first >= seconds:
                    break
            g.write(data)
    return out


STR_DIR = "swift-gnss-converters"
STR24, STR17 = f"{STR_DIR}/week-rollover-STR24.rtcm3", f"{STR_DIR}/week-rollover-STR17.rtcm3"
# STR17's RTCM 1006 antenna reference point (ECEF m), as coopland post reads it from the log
STR17_ECEF = (-4467102.3061, 2683039.5304, -3666949.982)


class Feeder(threading.Thread):
    """Replays ``path`` at ``speed`` (epoch-paced bursts, :mod:`tools.live.pacing`) to every
    client of a TCP server on ``port``, or into ``write`` (a callable) when given. Feeders
    sharing ``clock`` keep the logs' relative timing. ``garbage``: every burst is preceded
    by that many random bytes (seeded). ``pause``: (start, length) in data seconds after the
    first epoch: the bursts of that interval are not sent. ``sent`` records (monotonic time
    of the last byte handed to the socket, burst) for latency measurements."""

    def __init__(self, path, speed: float, clock: ReplayClock, port: int | None = None,
                 write=None, garbage: int = 0, seed: int = 1, pause=None) -> None:
        super().__init__(daemon=True)
        sp = "max" if math.isinf(speed) else f"{speed:g}"
        self.src = FileSource(parse_input(f"file:{path}?speed={sp}"), clock)
        self.port = port
        self.write = write
        self.garbage, self.rng = garbage, random.Random(seed)
        self.pause = pause
        self.stop = threading.Event()
        self.clients: list[socket.socket] = []
        self.sent: list[tuple[float, bytes]] = []
        self.received = bytearray()  # what clients sent back (a caster's relayed GGA)
        self.garbage_sent = 0
        self.done = threading.Event()
        self.srv = None
        if port is not None:
            self.srv = socket.socket()
            self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.srv.bind((LOOP, port))
            self.srv.listen(4)
            self.srv.setblocking(False)  # never block the pacing loop (a blocked accept
            # delayed every burst by up to 50 ms, and at 20x the delay grew without bound)

    def _accept(self) -> None:
        try:
            c, _ = self.srv.accept()
            c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            c.setblocking(False)
            self.clients.append(c)
        except (socket.timeout, OSError):
            pass
        for c in list(self.clients):
            try:
                data = c.recv(4096)
                if data:
                    self.received += data
            except (BlockingIOError, OSError):
                pass

    def _send(self, data: bytes) -> None:
        if self.write is not None:
            self.write(data)
            return
        for c in list(self.clients):
            try:
                c.setblocking(True)
                c.sendall(data)
                c.setblocking(False)
            except OSError:
                self.clients.remove(c)
                c.close()

    def wait_clients(self, n: int, timeout: float = 10.0) -> None:
        end = time.monotonic() + timeout
        while len(self.clients) < n and time.monotonic() < end:
            self._accept()
            if len(self.clients) < n:
                time.sleep(0.01)
        if len(self.clients) < n:
            raise RuntimeError(f"feeder :{self.port}: {len(self.clients)} of {n} clients")

    def run(self) -> None:
        self.src.open()
        t_first = None
        try:
            while not self.stop.is_set():
                if self.srv is not None:
                    self._accept()
                try:
                    data = self.src.read(0.05)
                except StreamEnded:
                    break
                if data is None:
                    continue
                t = self.src.last_time
                if t is not None and t_first is None:
                    t_first = t
                if self.pause and t is not None and t_first is not None and \
                        self.pause[0] <= t - t_first < self.pause[0] + self.pause[1]:
                    continue
                if self.garbage:
                    junk = bytes(self.rng.getrandbits(8) for _ in range(self.garbage))
                    self._send(junk)
                    self.garbage_sent += len(junk)
                self._send(data)
                self.sent.append((time.monotonic(), data))
        finally:
            self.src.close()
            self.done.set()

    def close(self) -> None:
        self.stop.set()
        if self.ident is not None:
            self.join(5)
        for c in self.clients:
            c.close()
        if self.srv is not None:
            self.srv.close()


class Proc:
    """A started process, stopped by its PID (SIGTERM, then SIGKILL)."""

    def __init__(self, args, **kw) -> None:
        self.args = [str(a) for a in args]
        self.p = subprocess.Popen(self.args, stdin=kw.pop("stdin", subprocess.DEVNULL),
                                  stdout=kw.pop("stdout", subprocess.DEVNULL),
                                  stderr=kw.pop("stderr", subprocess.DEVNULL), **kw)

    @property
    def pid(self) -> int:
        return self.p.pid

    def stop(self, sig=signal.SIGTERM, timeout: float = 5.0) -> int | None:
        if self.p.poll() is None:
            os.kill(self.p.pid, sig)
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                os.kill(self.p.pid, signal.SIGKILL)
                self.p.wait(timeout)
        return self.p.returncode


def wait_port(port: int, timeout: float = 10.0, proc: "Proc | None" = None) -> None:
    """Until something listens on ``port``; RuntimeError after ``timeout`` s, or at once when
    ``proc`` (the process that should listen) has exited."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            with socket.create_connection((LOOP, port), timeout=0.2):
                return
        except OSError:
            if proc is not None and proc.p.poll() is not None:
                raise RuntimeError(f"{Path(proc.args[0]).name} exited ({proc.p.returncode}) "
                                   f"before listening on {LOOP}:{port}") from None
            time.sleep(0.05)
    raise RuntimeError(f"nothing listens on {LOOP}:{port} after {timeout} s")


def caster(feed_port: int, port: int, mount: str, user: str = "", password: str = "",
           relay_back: bool = False) -> Proc:
    """RTKLIB str2str as an NTRIP caster (ntripc://) of the bytes of a TCP server (``-s 0``:
    no inactivity timeout, which would drop a quiet input and lose the first burst after)."""
    cred = f"{user}:{password}@" if user else ""
    args = [need("str2str"), "-in", f"tcpcli://{LOOP}:{feed_port}",
            "-out", f"ntripc://{cred}:{port}/{mount}:coopland test", "-r", "200", "-s", "0"]
    if relay_back:
        args += ["-b", "1"]
    return listening(args, port)


def tcp_server(feed_port: int, port: int) -> Proc:
    """RTKLIB str2str as a TCP server (tcpsvr://) of the bytes of a TCP server."""
    return listening([need("str2str"), "-in", f"tcpcli://{LOOP}:{feed_port}",
                      "-out", f"tcpsvr://:{port}", "-r", "200", "-s", "0"], port)


def listening(args, *ports: int, tries: int = 3) -> Proc:
    """``args`` started until it listens on every one of ``ports``. A port free_port() found
    free can be taken by another socket before the server binds it (str2str then exits at
    once: "stream server start error"); the tests keep their ports (the fault tests restart
    a caster on the same one), so the same ports are tried again after a moment, ``tries``
    times in all."""
    for k in range(tries):
        p = Proc(args)
        try:
            for port in ports:
                wait_port(port, proc=p)
            time.sleep(0.05)   # a server that lost a port exits within ms, another answers
            if p.p.poll() is not None:
                raise RuntimeError(f"{Path(args[0]).name} exited ({p.p.returncode}): one of "
                                   f"ports {ports} on {LOOP} is another's")
            return p
        except RuntimeError:
            p.stop()
            if k == tries - 1:
                raise
            time.sleep(0.5)
    raise AssertionError("unreachable")


def pty_pair(dir_: Path, name: str) -> tuple[Proc, Path, Path]:
    """A socat pty pair: (process, the end we write, the end coopland reads)."""
    w, r = dir_ / f"{name}-w", dir_ / f"{name}-r"
    p = Proc([need("socat"), f"pty,raw,echo=0,link={w}", f"pty,raw,echo=0,link={r}"])
    end = time.monotonic() + 5
    while not (w.exists() and r.exists()) and time.monotonic() < end:
        time.sleep(0.02)
    if not (w.exists() and r.exists()):
        p.stop()
        raise RuntimeError("socat made no pty pair")
    return p, w, r


class PtyWriter:
    """Writes to the writing end of a socat pty pair, reopening it after it vanished (the
    bytes written while it is gone are lost, as on a real serial link)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fd = None
        self.lost = 0

    def __call__(self, data: bytes) -> None:
        try:
            if self.fd is None:
                self.fd = os.open(self.path, os.O_WRONLY | os.O_NOCTTY)
            os.write(self.fd, data)
        except OSError:
            if self.fd is not None:
                os.close(self.fd)
            self.fd = None
            self.lost += len(data)

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


class ChunkedCaster(threading.Thread):
    """A minimal NTRIP 2.0 caster (HTTP/1.1, ``Transfer-Encoding: chunked``), for the one
    protocol feature no caster in Debian speaks: RTKLIB's str2str answers every request in
    NTRIP 1.0 and pygnssutils' caster sends an unchunked body. Follows RTCM 10410.1: 401
    without the right Basic credentials, 404 for an unknown mount, the sourcetable on
    ``GET /``. Data come from :meth:`send` (a Feeder's ``write``); chunks are cut at random
    sizes so frames straddle chunk boundaries."""

    def __init__(self, mount: str, user: str = "", password: str = "", seed: int = 5,
                 need_gga: bool = False) -> None:
        super().__init__(daemon=True)
        self.mount, self.user, self.password = mount, user, password
        self.need_gga = need_gga   # a network (VRS) caster: no data before the client's GGA
        self.ggas: list[str] = []
        self.port = free_port()
        self.srv = socket.socket()
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.srv.bind((LOOP, self.port))
        self.srv.listen(4)
        self.srv.settimeout(0.1)
        self.clients: list[socket.socket] = []
        self.rng = random.Random(seed)
        self.stop = threading.Event()
        self.lock = threading.Lock()

    def _answer(self, c: socket.socket) -> None:
        import base64

        req = b""
        c.settimeout(2.0)
        while b"\r\n\r\n" not in req:
            d = c.recv(4096)
            if not d:
                c.close()
                return
            req += d
        lines = req.decode("latin-1").split("\r\n")
        path = lines[0].split()[1]
        hdr = {k.strip().lower(): v.strip() for k, _, v in (ln.partition(":") for ln in lines[1:])}
        head = "Ntrip-Version: Ntrip/2.0\r\nServer: coopland-test-caster\r\n"
        if path == "/":
            table = f"STR;{self.mount};test;RTCM 3.2;;2;GPS;;;0;0;test;none;B;N;0;\r\nENDSOURCETABLE\r\n"
            c.sendall((f"HTTP/1.1 200 OK\r\n{head}Content-Type: gnss/sourcetable\r\n"
                       f"Content-Length: {len(table)}\r\nConnection: close\r\n\r\n{table}").encode())
            c.close()
            return
        want = "Basic " + base64.b64encode(f"{self.user}:{self.password}".encode()).decode()
        if self.user and hdr.get("authorization") != want:
            c.sendall(f"HTTP/1.1 401 Unauthorized\r\n{head}WWW-Authenticate: Basic "
                      f"realm=\"{path}\"\r\nConnection: close\r\n\r\n".encode())
            c.close()
            return
        if path != "/" + self.mount:
            c.sendall(f"HTTP/1.1 404 Not Found\r\n{head}Connection: close\r\n\r\n".encode())
            c.close()
            return
        c.sendall(f"HTTP/1.1 200 OK\r\n{head}Content-Type: gnss/data\r\nTransfer-Encoding: "
                  "chunked\r\nCache-Control: no-store\r\n\r\n".encode())
        rest = req.split(b"\r\n\r\n", 1)[1]
        if self.need_gga:
            c.settimeout(0.2)
            while b"GGA," not in rest and not self.stop.is_set():
                try:
                    d = c.recv(4096)
                except socket.timeout:
                    continue
                except OSError:
                    d = b""
                if not d:
                    c.close()
                    return
                rest += d
            self.ggas.append(rest[rest.index(b"$"):].split(b"\r\n")[0].decode("ascii", "replace"))
        c.settimeout(2.0)
        with self.lock:
            self.clients.append(c)

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                c, _ = self.srv.accept()
            except (socket.timeout, OSError):
                continue
            threading.Thread(target=self._answer, args=(c,), daemon=True).start()

    def send(self, data: bytes) -> None:
        out = b""
        i = 0
        while i < len(data):
            n = self.rng.randint(1, 700)
            part = data[i:i + n]
            out += f"{len(part):X}\r\n".encode() + part + b"\r\n"
            i += n
        with self.lock:
            for c in list(self.clients):
                try:
                    c.sendall(out)
                except OSError:
                    self.clients.remove(c)
                    c.close()

    def close(self) -> None:
        self.stop.set()
        if self.ident is not None:
            self.join(2)
        with self.lock:
            for c in self.clients:
                try:
                    c.sendall(b"0\r\n\r\n")
                except OSError:
                    pass
                c.close()
        self.srv.close()
