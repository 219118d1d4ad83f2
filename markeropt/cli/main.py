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
import os
import sys

from markeropt.cli import signals

import markeropt.cli.curve as curve
import markeropt.cli.evaluate as evaluate
import markeropt.cli.figure as figure
import markeropt.cli.front as front
import markeropt.cli.importer as importer
import markeropt.cli.info as info
import markeropt.cli.kit as kit
import markeropt.cli.simulate as simulate
import markeropt.cli.solve as solve
from markeropt.cli.common import EXIT_USAGE
from markeropt.errors import MarkeroptError

__all__ = ["build_parser", "main"]

#: The command modules in the order of ``markeropt --help``; each one's ``register(subparsers)`` adds its subcommand.
COMMANDS = (info, solve, curve, evaluate, importer, kit, figure, simulate, front)


EPILOG = """examples:
  markeropt info models/room1.toml --walls
  markeropt solve models/room1.toml -M 10 --json layout.json --plot layout.png
  markeropt evaluate models/room1.toml layout.json --fine 100000
  markeropt kit models/room1.toml layout.json -o kit/

Exit status: 0 done, 1 infeasible, 2 bad input (one line naming the file or flag), 130 Ctrl-C,
143 SIGTERM (the best result so far is still written), 141 output pipe closed.
Every command's --help has its own example; docs/cli.md is the reference."""

#: Exit status when standard output is a pipe closed early (``markeropt solve ... | head``): 128 + SIGPIPE.
EXIT_BROKEN_PIPE = 141


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("markeropt")
    except Exception:  # noqa: BLE001 - not installed (a source checkout): say so rather than fail
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``markeropt`` with every subcommand (each sets ``func`` to its handler)."""
    p = argparse.ArgumentParser(prog="markeropt", description="Certified-optimal placement of visual markers on floor plans.",
                                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    p.add_argument("--version", action="version", version=f"markeropt {_version()}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.register(sub)
    return p


def _silence_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null, so that the flush at exit cannot fail again."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)


def main(argv=None) -> int:
    """Run ``markeropt`` with ``argv`` (default: the process's arguments) and return the exit status.

    Ctrl-C and SIGTERM stop the command at the first signal; what it has is written with status
    ``interrupted`` and the exit status is 130 (SIGINT) or 143 (SIGTERM), never a traceback.
    """
    old = signals.install()  # first thing: a Ctrl-C while the parser is built is handled too
    try:
        return _run(argv)
    except KeyboardInterrupt:
        print(f"markeropt: {signals.name()}", file=sys.stderr)
        return signals.exit_code()
    finally:
        signals.restore(old)


def _run(argv) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, format="markeropt: %(message)s")
    try:
        return args.func(args)
    except MarkeroptError as exc:
        print(f"markeropt: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (KeyboardInterrupt, signals.Interrupted):
        print(f"markeropt: {signals.name()}", file=sys.stderr)
        return signals.exit_code()
    except BrokenPipeError:  # the reader of stdout went away (| head): stop quietly, like other tools
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    except RecursionError:
        print("markeropt: error: input nested too deeply", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
