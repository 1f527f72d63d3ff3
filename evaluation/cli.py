"""The ``graspling`` command line.

Each sub-command lives in a module of :mod:`graspling.evaluation.commands` that defines
``register(subparsers)``; the parser picks every such module up, so adding a
command is adding a file. A command's handler takes the parsed arguments and
returns an exit code.

Exit status: 0 success; 2 a usage error (an unknown option, a missing argument,
no command: argparse's convention); 3 the command refused its input or failed
in a way Graspling names (a :class:`~graspling.errors.GrasplingError`: an empty
cloud, no table, a corrupt record, an unreachable scheduler...), reported as one
line on stderr instead of a traceback. Any other status is a bug.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys

from . import commands
from graspling import GrasplingError, __version__


#: argparse's status for a usage error, and the status of a named (GrasplingError) failure.
EXIT_USAGE = 2
EXIT_ERROR = 3


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="graspling",
        description="Open-ended perception, concept learning and grasping on point clouds.")
    parser.add_argument("--version", action="version", version=f"graspling {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more logging (-v info, -vv debug)")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = [logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "handler", None):
        parser.print_usage(sys.stderr)
        print("graspling: error: a command is needed (graspling --help lists them)",
              file=sys.stderr)
        return EXIT_USAGE
    try:
        return int(args.handler(args) or 0)
    except GrasplingError as exc:
        print(f"graspling {args.command}: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
