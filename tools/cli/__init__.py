"""The ``coopland`` command line."""

from __future__ import annotations

import argparse
import os
import sys

from tools.cli import (convert as cmd_convert, demo as cmd_demo, info as cmd_info, post as cmd_post,
                       report as cmd_report, sim as cmd_sim)
from tools.live import cli as cmd_live  # registration only: the session loads when it runs


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="coopland",
        description="GNSS relative positioning and cooperative landing on moving platforms.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for mod in (cmd_demo, cmd_sim, cmd_info, cmd_convert, cmd_post, cmd_live, cmd_report):
        mod.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        rc = int(args.func(args) or 0)
        sys.stdout.flush()  # here, so that a closed pipe is seen below and not at interpreter exit
        return rc
    except BrokenPipeError:
        # whoever read our output has stopped (`coopland info LOG | head`): not an error of ours.
        # Point stdout at /dev/null so the interpreter's final flush does not complain either.
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):  # no real file descriptor behind stdout
            pass
        return 141  # 128 + SIGPIPE, what a killed writer of a pipe reports
    except KeyboardInterrupt:
        print("coopland: interrupted", file=sys.stderr)
        return 130
    except (OSError, ValueError) as exc:  # user-facing errors carry the file/field in their text
        print(f"coopland {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
