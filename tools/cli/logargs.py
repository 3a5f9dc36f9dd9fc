"""Arguments and helpers shared by the sub-commands that read a receiver log."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # gnss.io (and numba with it) is imported when a command reads a log
    from gnss.io.logdata import LogData


def add_log_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="LOG", help="UBX, RTCM3 (optionally mixed with NMEA) or RINEX file")
    p.add_argument("--time-hint", metavar="YYYY-MM-DD", default=None,
                   help="date of the log (GPST); RTCM MSM carries no week number. Default: a date "
                        "in the file name, else the week of decoded ephemerides")


def load(args, progress: bool = False) -> LogData:
    """Read ``args.log`` with ``args.time_hint``; ValueError/OSError carry the file name."""
    from gnss.io.reader import read_log
    from gnss.time import parse_time_hint
    from tools.heap import collection_paused

    hint = parse_time_hint(args.time_hint) if args.time_hint else None
    path = Path(args.log)
    bar = None
    if progress and path.is_file() and path.stat().st_size > 4 << 20 and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=path.stat().st_size, unit="B", unit_scale=True, desc=path.name,
                   file=sys.stderr)
    try:
        with collection_paused():
            return read_log(path, hint, progress=bar.update if bar else None)
    finally:
        if bar:
            bar.close()


def make_output_dir(path) -> Path:
    """Create an output folder; a clear error if the path exists as something else."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    return out
