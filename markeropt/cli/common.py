"""Helpers shared by the command modules: exit codes, output paths, JSON files, number ranges, ``--dask``.

Nothing here imports a command module, so every command can import this one (docs/architecture.md).
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from markeropt.errors import MarkeroptError

__all__ = ["EXIT_OK", "EXIT_ERROR", "EXIT_USAGE",
           "out_path", "out_folder", "plot_formats", "write_json", "parse_range", "add_dask_option",
           "DEFAULT_TIME_LIMIT_S", "add_time_limit_option", "time_limit_of", "check_seed"]

#: Exit statuses of the commands (docs/cli.md, "Exit status"): 0 done — also a solve stopped by
#: ``--time-limit`` or a node limit, whose layout is written with status ``time_limit`` and its proven
#: bound (an honest, usable result, not a failure); 1 ``solve`` found no layout meeting the must-cover
#: zones or ``--target``; 2 bad input. A signal gives 128 + its number (:func:`markeropt.cli.signals.exit_code`:
#: 130, 143) and a closed stdout pipe 141 (``markeropt.cli.main``).
EXIT_OK, EXIT_ERROR, EXIT_USAGE = 0, 1, 2


def _writable_folder(folder: Path, flag: str) -> None:
    """Raise unless a file can be created in ``folder`` (tried for real: root passes every permission test)."""
    import tempfile

    if not folder.exists():
        raise MarkeroptError(f"folder {str(folder)!r} does not exist", key=flag)
    if not folder.is_dir():
        raise MarkeroptError(f"{str(folder)!r} is not a folder", key=flag)
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".markeropt-check-")
    except OSError as exc:
        raise MarkeroptError(f"cannot write in folder {str(folder)!r}: {exc.strerror or exc}", key=flag) from None
    os.close(fd)
    os.unlink(tmp)


def plot_formats() -> list[str]:
    """The file formats matplotlib can write (by suffix)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return sorted(FigureCanvasBase.get_supported_filetypes())


def out_path(p: str | None, flag: str, *, plot: bool = False, stdout: bool = False) -> Path | None:
    """Check an output path before any work is done, so that no result is lost at the end.

    The path must not be a folder, its folder must exist and take a new file (tried), and with
    ``plot`` its suffix must be a format matplotlib writes. ``stdout``: ``-`` means standard output
    (returned as ``Path("-")``). Each problem is one :class:`MarkeroptError` naming ``flag``.
    """
    if p is None:
        return None
    if p == "-" and stdout:
        return Path("-")
    path = Path(p)
    if path.is_dir() or p.endswith(("/", os.sep)):
        raise MarkeroptError(f"{p!r} is a folder, not a file", key=flag)
    if plot:
        fmt = path.suffix[1:].lower()
        formats = plot_formats()
        if fmt not in formats:
            what = f"unknown plot format {path.suffix!r}" if fmt else "no format suffix"
            raise MarkeroptError(f"{what} (use one of .{', .'.join(formats)})", key=flag)
    _writable_folder(path.parent if str(path.parent) else Path("."), flag)
    return path


def out_folder(p: str, flag: str) -> Path:
    """Check an output folder (``kit -o``): an existing folder that takes files, or a new one whose parent does."""
    path = Path(p)
    if path.exists() and not path.is_dir():
        raise MarkeroptError(f"{p!r} exists and is not a folder", key=flag)
    _writable_folder(path if path.exists() else (path.parent if str(path.parent) else Path(".")), flag)
    return path


def write_json(path: Path, data) -> None:
    """Write ``data`` (or an already encoded JSON string) to ``path`` atomically, with a final newline;
    ``-`` is standard output. A signal meanwhile waits until the file is complete."""
    from markeropt.cli.signals import holding
    from markeropt.io.atomic import write_atomic

    text = (data if isinstance(data, str) else json.dumps(data, indent=2)) + "\n"
    with holding():
        if str(path) == "-":
            sys.stdout.write(text)
            sys.stdout.flush()
        else:
            write_atomic(path, text)


def parse_range(text: str) -> list[int]:
    """The numbers of markers of ``--M``: ``A:B`` (both included) or a comma list, each ≥ 1."""
    try:
        if ":" in text:
            a, b = text.split(":")
            out = list(range(int(a), int(b) + 1))
        else:
            out = [int(v) for v in text.split(",")]
    except ValueError:
        raise MarkeroptError(f"must be A:B or a comma list of whole numbers, not {text!r}", key="--M") from None
    if not out:
        raise MarkeroptError(f"the range {text!r} is empty: A:B needs A ≤ B", key="--M")
    if min(out) < 1:
        raise MarkeroptError(f"must name numbers of markers ≥ 1, not {text!r}", key="--M")
    return out


def add_dask_option(s) -> None:
    """Add ``--dask ADDRESS`` to the subcommand parser ``s``."""
    s.add_argument("--dask", metavar="ADDRESS", default=None,
                   help="run the parts that split cleanly on the Dask scheduler at ADDRESS (tcp://host:8786); same results")


def add_workers_option(s, what: str) -> None:
    """Add ``--workers N`` (local processes for ``what``) to the subcommand parser ``s``."""
    s.add_argument("--workers", type=int, default=1, metavar="N", help=f"{what} in N local processes at a time (default 1)")


def check_workers(args, what: str) -> None:
    """``--workers`` is a whole number ≥ 1, and not given with ``--dask`` (which runs ``what`` on a scheduler)."""
    if args.workers < 1:
        raise MarkeroptError(f"must be a whole number ≥ 1, not {args.workers}", key="--workers")
    if args.workers > 1 and getattr(args, "dask", None):
        raise MarkeroptError(f"runs {what} in local processes; --dask runs them on a scheduler: give one of the two",
                             key="--workers")


#: The default ``--time-limit`` of ``solve``, ``curve`` and ``front`` (per solve), seconds.
DEFAULT_TIME_LIMIT_S = 300.0


def add_time_limit_option(s, per: str = "") -> None:
    """``--time-limit S`` with the default :data:`DEFAULT_TIME_LIMIT_S`; ``0`` or ``none``: no limit."""
    s.add_argument("--time-limit", default=None, metavar="S",
                   help=f"stop {per}after S seconds with the best layout and its bound (default {DEFAULT_TIME_LIMIT_S:g}; "
                        "0 or none: no limit)")


def time_limit_of(args, quiet_note: bool = False) -> float | None:
    """The ``--time-limit`` in seconds (None: unlimited); the default is said on stderr."""
    text = args.time_limit
    if text is None:
        if not getattr(args, "quiet", False) and not quiet_note:
            print(f"markeropt: time limit {DEFAULT_TIME_LIMIT_S:g} s per solve (the default; --time-limit S or none to change)",
                  file=sys.stderr)
        return DEFAULT_TIME_LIMIT_S
    if isinstance(text, (int, float)):
        value = float(text)
    elif str(text).strip().lower() in ("none", "inf", "unlimited"):
        return None
    else:
        try:
            value = float(text)
        except ValueError:
            raise MarkeroptError(f"must be a number of seconds, 0 or none, not {text!r}", key="--time-limit") from None
    if value != value or value < 0:
        raise MarkeroptError(f"must be ≥ 0 seconds (0 or none: no limit), not {text!r}", key="--time-limit")
    return None if value == 0 or value == float("inf") else value


def check_seed(seed, flag: str = "--seed") -> None:
    """A seed is a whole number ≥ 0 (numpy's SeedSequence refuses negative ones)."""
    if seed is not None and seed < 0:
        raise MarkeroptError(f"must be a whole number ≥ 0, not {seed}", key=flag)
