"""The ``markeropt`` parser and entry point: every command module registers its subcommand here.

``main(argv) -> int`` is callable from tests. Results go to stdout, progress and messages to stderr;
a bad input prints one line ``markeropt: error: FILE: KEY: problem`` and exits with status 2.
Output files are written atomically (temporary file, then rename). The commands live in one module
each (info, solve, curve, evaluate, import, kit, figure, simulate, front); shared helpers in
``markeropt.cli.common``.
"""
from __future__ import annotations

import argparse
import logging
import sys

import markeropt.cli.curve as curve
import markeropt.cli.evaluate as evaluate
import markeropt.cli.figure as figure
import markeropt.cli.front as front
import markeropt.cli.importer as importer
import markeropt.cli.info as info
import markeropt.cli.kit as kit
import markeropt.cli.simulate as simulate
import markeropt.cli.solve as solve
from markeropt.cli.common import EXIT_INTERRUPTED, EXIT_USAGE
from markeropt.errors import MarkeroptError

__all__ = ["build_parser", "main"]

#: The command modules in the order of ``markeropt --help``; each one's ``register(subparsers)`` adds its subcommand.
COMMANDS = (info, solve, curve, evaluate, importer, kit, figure, simulate, front)


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``markeropt`` with every subcommand (each sets ``func`` to its handler)."""
    p = argparse.ArgumentParser(prog="markeropt", description="Certified-optimal placement of visual markers on floor plans.")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.register(sub)
    return p


def main(argv=None) -> int:
    """Run ``markeropt`` with ``argv`` (default: the process's arguments) and return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, format="markeropt: %(message)s")
    try:
        return args.func(args)
    except MarkeroptError as exc:
        print(f"markeropt: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("markeropt: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
