"""Compressed logs, as archives serve them: RINEX from IGS/CORS data centres comes as ``.gz``,
``.Z``, ``.bz2`` or ``.zip`` and, inside those, often Hatanaka-compressed (``.crx``, ``.YYd``).

gzip, bzip2 and one-member zip are unpacked with the standard library into a temporary folder,
under the member's own name (a date in the file name still dates RTCM MSM). Unix compress
(``.Z``, LZW) and Hatanaka (CRINEX) have no decoder in the standard library: with the optional
``rinex`` extra they are unpacked by ``ncompress`` and ``hatanaka`` (RNXCMP's crx2rnx, the
reference decoder, rather than a CRINEX reader of our own), also inside one another and inside
a gzip (``.crx.gz``, ``.YYd.Z``); without it they are refused with the command that unpacks
them. Without this a compressed file was framed as binary and reported as nothing but "bytes
outside any frame".
"""

from __future__ import annotations

import bz2
import contextlib
import gzip
import tempfile
import zipfile
from pathlib import Path
from typing import Iterator

_MAGIC = ((b"\x1f\x8b", "gzip"), (b"BZh", "bzip2"), (b"PK\x03\x04", "zip"),
          (b"\x1f\x9d", "compress"))
# Unpacked size beyond which a member is refused (a corrupt or hostile archive must not fill
# the disk): far above any day of 1 Hz multi-GNSS RINEX (~150 MB).
MAX_UNPACKED = 4 << 30


def compression(path: str | Path) -> str | None:
    """``'gzip'``, ``'bzip2'``, ``'zip'``, ``'compress'`` (.Z) or ``'crinex'`` (Hatanaka) from
    the first bytes of ``path``, None for anything else."""
    with open(path, "rb") as f:
        head = f.read(80)
    for magic, kind in _MAGIC:
        if head.startswith(magic):
            return kind
    if b"CRINEX VERS" in head[60:80]:
        return "crinex"
    return None


_NAMES = {"compress": "Unix compress (.Z)", "crinex": "Hatanaka-compressed RINEX (CRINEX)"}
_EXTRA = "or install the optional readers: pip install -e '.[rinex]' (hatanaka, ncompress)"


def decoder(kind: str):
    """The optional module that unpacks ``kind`` (``'compress'``: ncompress, ``'crinex'``:
    hatanaka), or None when it is not installed (the ``rinex`` extra)."""
    try:
        if kind == "compress":
            import ncompress
            return ncompress
        if kind == "crinex":
            import hatanaka
            return hatanaka
    except ImportError:
        return None
    return None


def _refuse(path: Path, kind: str, inner: str = "") -> ValueError:
    what = f"{path}{f' (member {inner})' if inner else ''}"
    if kind == "crinex":
        return ValueError(f"{what}: Hatanaka-compressed RINEX (CRINEX): decompress it with "
                          "crx2rnx first (RNXCMP; the PyPI package 'hatanaka' installs it as "
                          f"'rinex-decompress'), {_EXTRA}")
    return ValueError(f"{what}: Unix compress (.Z) file: decompress it first "
                      f"('gzip -d' reads it), {_EXTRA}")


def _copy(src, dst: Path, path: Path) -> None:
    n = 0
    with open(dst, "wb") as out:
        while chunk := src.read(1 << 20):
            n += len(chunk)
            if n > MAX_UNPACKED:
                raise ValueError(f"{path}: unpacks to more than {MAX_UNPACKED >> 30} GiB: refused")
            out.write(chunk)


def _inner_name(path: Path, kind: str) -> str:
    name = path.name
    if kind == "crinex":   # .crx -> .rnx; RINEX 2's .YYd -> .YYo
        low = name.lower()
        if low.endswith(".crx"):
            return name[:-4] + ".rnx"
        if len(low) > 4 and low[-4] == "." and low[-3:-1].isdigit() and low[-1] == "d":
            return name[:-1] + ("o" if name[-1] == "d" else "O")
        return name + ".rnx"
    suffix = {"gzip": (".gz", ".gzip"), "bzip2": (".bz2",), "compress": (".z",)}[kind]
    for s in suffix:
        if name.lower().endswith(s) and len(name) > len(s):
            return name[:-len(s)]
    return name + ".unpacked"


def _unpack_optional(p: Path, kind: str, dst: Path) -> None:
    """``p`` (compress or CRINEX) unpacked to ``dst`` by the optional decoder."""
    lib = decoder(kind)
    if lib is None:
        raise _refuse(p, kind)
    try:
        if kind == "compress":
            with open(p, "rb") as src, open(dst, "wb") as out:
                lib.decompress(src, _Capped(out, p))
        else:   # in memory: CRINEX packs RINEX only ~3-4x, far from MAX_UNPACKED
            dst.write_bytes(lib.crx2rnx(p.read_bytes()))
    except _TooBig as e:
        raise ValueError(str(e)) from None
    except (ValueError, RuntimeError, OSError, EOFError) as e:   # HatanakaException: RuntimeError
        raise ValueError(f"{p}: damaged {_NAMES[kind]} file: {e}") from e


class _TooBig(Exception):
    pass


class _Capped:
    """A binary output that refuses to grow beyond MAX_UNPACKED (LZW can expand a small
    hostile file without bound, and ncompress streams into it before any size is known)."""

    def __init__(self, out, path: Path):
        self.out, self.path, self.n = out, path, 0

    def write(self, b) -> int:
        self.n += len(b)
        if self.n > MAX_UNPACKED:
            raise _TooBig(f"{self.path}: unpacks to more than {MAX_UNPACKED >> 30} GiB: refused")
        return self.out.write(b)


@contextlib.contextmanager
def unpacked(path: str | Path, kind: str) -> Iterator[Path]:
    """The uncompressed content of ``path`` (of ``compression()`` ``kind``) as a temporary file
    removed on exit (one layer: a CRINEX or .Z inside comes out as such, and the reader unpacks
    it in turn); ValueError naming the file for damaged archives, a zip with other than one
    file, and compress/CRINEX without the optional decoders (:func:`decoder`)."""
    p = Path(path)
    with tempfile.TemporaryDirectory(prefix="coopland-unpack-") as tmp:
        try:
            if kind in ("compress", "crinex"):
                inner = _inner_name(p, kind)
                dst = Path(tmp) / inner
                _unpack_optional(p, kind, dst)
            elif kind == "zip":
                with zipfile.ZipFile(p) as z:
                    members = [m for m in z.infolist() if not m.is_dir()]
                    if len(members) != 1:
                        names = ", ".join(m.filename for m in members[:5]) or "none"
                        raise ValueError(f"{p}: a zip archive with {len(members)} files ({names}"
                                         f"{', ...' if len(members) > 5 else ''}): unpack it and "
                                         "give one log")
                    inner = Path(members[0].filename).name
                    dst = Path(tmp) / inner
                    with z.open(members[0]) as src:
                        _copy(src, dst, p)
            else:
                inner = _inner_name(p, kind)
                dst = Path(tmp) / inner
                with (gzip.open if kind == "gzip" else bz2.open)(p, "rb") as src:
                    _copy(src, dst, p)
        except (OSError, EOFError, zipfile.BadZipFile, gzip.BadGzipFile) as e:
            raise ValueError(f"{p}: damaged {kind} file: {e}") from e
        again = compression(dst)
        if again in ("compress", "crinex") and kind != "crinex":
            if decoder(again) is None:
                raise _refuse(p, again, inner)
            yield dst    # the reader unpacks this layer in turn
            return
        if again is not None:
            raise ValueError(f"{p}: {kind} file holding another {again} file ({inner}): "
                             "unpack it first")
        yield dst


__all__ = ["compression", "decoder", "unpacked", "MAX_UNPACKED"]
