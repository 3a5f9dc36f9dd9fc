"""``--log-raw DIR``: every input's bytes, as received and before decoding, in its own file.

Files are ``DIR/<stream>_<YYYYMMDD>T<HHMMSS>Z.raw`` (UTC at the file's start), a new one at
each UTC hour; every chunk is flushed as written, so a crash loses nothing that was read.
The concatenation of one stream's files (in name order) is the byte stream the session
decoded: ``cat DIR/rover_*.raw > rover.raw; coopland post rover.raw base.raw`` re-runs it.
"""

from __future__ import annotations

import datetime as _dt
import logging
import os
from pathlib import Path
from typing import Callable

log = logging.getLogger("coopland.live")


class RawLog:
    """Hourly-rotated raw byte log of one stream. ``now()`` gives the UTC datetime (tests
    pass a fake clock to see the rotation)."""

    def __init__(self, directory: str | os.PathLike, stream: str,
                 now: Callable[[], _dt.datetime] | None = None) -> None:
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.stream = stream
        self._now = now or (lambda: _dt.datetime.now(_dt.timezone.utc))
        self._f = None
        self._hour = None
        self.paths: list[Path] = []
        self.bytes = 0
        self.lost = 0          # bytes that could not be written
        self.failing = False

    def _open(self, t: _dt.datetime) -> None:
        if self._f is not None:
            self._f.close()
        p = self.dir / f"{self.stream}_{t:%Y%m%dT%H%M%S}Z.raw"
        n = 1
        while p.exists():  # a restart within the same second: never overwrite a log
            p = self.dir / f"{self.stream}_{t:%Y%m%dT%H%M%S}Z-{n}.raw"
            n += 1
        self._f = open(p, "ab")
        self._hour = (t.year, t.month, t.day, t.hour)
        self.paths.append(p)

    def write(self, data: bytes) -> None:
        """Log ``data``. A failed write (disk full, file too large) is said once and counted
        in ``lost``, and the stream goes on: before, the error reached the stream's reader as
        if the receiver had gone, which dropped and reopened the stream at every chunk."""
        try:
            t = self._now()
            if self._f is None or (t.year, t.month, t.day, t.hour) != self._hour:
                self._open(t)
            self._f.write(data)
            self._f.flush()
        except OSError as e:
            self.lost += len(data)
            if not self.failing:
                log.error("raw log %s: %s: the stream goes on, its bytes are not logged until "
                          "this clears", self._where(), e.strerror or e)
            self.failing = True
            return
        if self.failing:
            log.warning("raw log %s: writing again (%d bytes could not be logged)", self._where(),
                        self.lost)
            self.failing = False
        self.bytes += len(data)

    def _where(self) -> str:
        return str(self.paths[-1]) if self.paths else f"{self.dir}/{self.stream}_*.raw"

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
