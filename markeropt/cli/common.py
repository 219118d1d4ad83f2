"""Helpers shared by the command modules: exit codes, output paths, JSON files, number ranges, ``--dask``.

Nothing here imports a command module, so every command can import this one (docs/architecture.md).
"""
from __future__ import annotations

import json
from pathlib import Path

from markeropt.errors import MarkeroptError

__all__ = ["EXIT_OK", "EXIT_ERROR", "EXIT_USAGE", "EXIT_NOT_OPTIMAL", "EXIT_INTERRUPTED",
           "out_path", "write_json", "parse_range", "add_dask_option"]

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_NOT_OPTIMAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


def out_path(p: str | None, flag: str) -> Path | None:
    """Check an output path before any work is done: its folder must exist."""
    if p is None:
        return None
    path = Path(p)
    if not path.parent.exists() and str(path.parent) != "":
        raise MarkeroptError(f"folder {str(path.parent)!r} does not exist", key=flag)
    return path


def write_json(path: Path, data) -> None:
    """Write ``data`` (or an already encoded JSON string) to ``path`` atomically, with a final newline."""
    from markeropt.io.atomic import write_atomic

    write_atomic(path, (data if isinstance(data, str) else json.dumps(data, indent=2)) + "\n")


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
    if not out or min(out) < 1:
        raise MarkeroptError(f"must name numbers of markers ≥ 1, not {text!r}", key="--M")
    return out


def add_dask_option(s) -> None:
    """Add ``--dask ADDRESS`` to the subcommand parser ``s``."""
    s.add_argument("--dask", metavar="ADDRESS", default=None,
                   help="run the parts that split cleanly on the Dask scheduler at ADDRESS (tcp://host:8786); same results")
