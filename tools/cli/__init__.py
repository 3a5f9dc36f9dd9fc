"""The ``coopland`` command line."""

from __future__ import annotations

import argparse
import sys

from tools.cli import (convert as cmd_convert, demo as cmd_demo, fly as cmd_fly, info as cmd_info, post as cmd_post,
                       report as cmd_report, sim as cmd_sim)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="coopland",
        description="GNSS relative positioning and cooperative landing on moving platforms.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for mod in (cmd_demo, cmd_sim, cmd_fly, cmd_info, cmd_convert, cmd_post, cmd_report):
        mod.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("coopland: interrupted", file=sys.stderr)
        return 130
    except (OSError, ValueError) as exc:  # user-facing errors carry the file/field in their text
        print(f"coopland {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
