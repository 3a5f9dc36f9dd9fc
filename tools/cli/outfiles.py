"""Output files of a command, all or none: each is written under a temporary name in its own
folder and renamed into place only when the whole command succeeded, so a failure (an
unwritable second output, a solver error, Ctrl-C) never leaves a complete-looking file behind,
and an output that names one of the inputs (or another output) is refused before anything is
read or written."""

from __future__ import annotations

import errno
import os
from pathlib import Path

_FULL = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)   # no room: disk full, file too large, quota


def _same(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


class Outputs:
    """``with Outputs({"-o": out, "--csv": csv}, inputs=[log, base]) as o:`` then write to
    ``o.tmp("-o")`` (a path); on leaving the block without an exception every output is
    renamed into place, otherwise every temporary file is removed. Keys are the option names,
    used in the messages. None values (an option not given) are ignored."""

    def __init__(self, outputs: dict, inputs=()):
        self.final = {k: Path(v) for k, v in outputs.items() if v is not None}
        ins = [Path(p) for p in inputs if p is not None]
        for k, p in self.final.items():
            for q in ins:
                if _same(p, q):
                    raise ValueError(f"{k} {p}: is an input of this command (it would be overwritten); "
                                     "choose another output name")
            for k2, p2 in self.final.items():
                if k2 < k and _same(p, p2):
                    raise ValueError(f"{k} {p}: also given as {k2}; choose different output names")
            if p.is_dir():
                raise ValueError(f"{k} {p}: is a folder, expected a file name")
        self._tmp: dict[str, Path] = {}

    def __enter__(self) -> "Outputs":
        try:
            for k, p in self.final.items():
                p.parent.mkdir(parents=True, exist_ok=True)
                t = p.with_name(f".{p.name}.part-{os.getpid()}")
                # created now: an unwritable place fails before the work, not after it
                t.open("w").close()
                self._tmp[k] = t
        except OSError as e:
            self.discard()
            raise OSError(f"{k} {p}: cannot write there: {e.strerror or e}") from None
        return self

    def tmp(self, key: str) -> str:
        """Where to write the output given as option ``key``."""
        return str(self._tmp[key])

    def __contains__(self, key: str) -> bool:
        return key in self._tmp

    def commit(self) -> None:
        for k, t in self._tmp.items():
            os.replace(t, self.final[k])
        self._tmp.clear()

    def discard(self) -> None:
        for t in self._tmp.values():
            try:
                t.unlink()
            except OSError:
                pass
        self._tmp.clear()

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
            return
        tmp = dict(self._tmp)
        self.discard()
        if isinstance(exc, OSError) and exc.errno in _FULL:
            # a write that failed for want of room names no file ("[Errno 28] No space left
            # on device"): name the outputs it can have been, and that none was left behind
            hit = [k for k, t in tmp.items() if exc.filename and Path(exc.filename) == t]
            which = hit or list(self.final)
            names = " / ".join(f"{k} {self.final[k]}" for k in which)
            raise OSError(f"{names}: cannot write: {exc.strerror or exc} (no output was left "
                          "behind)") from None
