"""The ``coopland`` command line.

How a sub-command is added (keep ``coopland --help`` and ``coopland X --help`` under 0.3 s):

1. Write one module for it (``tools/cli/NAME.py``, or in its own room, e.g. ``tools/live/cli.py``)
   with ``register(subparsers)``, which adds the parser and ``set_defaults(func=run)``, and
   ``run(args) -> int``. The module's top level imports only the standard library and other
   light modules (``tools.cli.logargs``, ``tools.sim.names``); everything the command needs to
   *run* -- numpy, numba, scipy, matplotlib, pandas, ``gnss.*``, ``estimation.*``, ``control.*``,
   ``tools.sim.*`` -- is imported inside ``run`` (or the helpers it calls). Choices offered by
   ``--help`` come from light name lists (see ``tools.sim.names``), not from the heavy
   registries that build the objects.
2. Add its module path to :data:`COMMANDS` below -- one line. Options shared by several
   commands (e.g. a ``--cluster`` group) go in a small function of a light module that each
   command's ``register`` calls, like :func:`tools.cli.logargs.add_log_args`.

``tests/test_cli_startup.py`` runs ``--help`` of every command in a fresh interpreter and fails
when any of the heavy packages was imported, so a slow import does not creep back in.

Before a command runs, :func:`tools.blas.limit_blas_threads` keeps BLAS to one thread for the
whole process (every solver path works on small matrices; see that module).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# Order = order in `coopland --help`.
COMMANDS = (
    "tools.cli.demo",
    "tools.cli.sim",
    "tools.cli.fly",
    "tools.cli.info",
    "tools.cli.convert",
    "tools.cli.post",
    "tools.live.cli",
    "tools.cli.report",
    "tools.cli.compile",
)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="coopland",
        description="GNSS relative positioning and cooperative landing on moving platforms.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from tools.blas import limit_blas_threads

    limit_blas_threads()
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
