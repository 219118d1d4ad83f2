"""Progress output for long command-line steps (rich on stderr), silenced by ``--quiet``.

>>> with step(args, "computing visibility"):      # doctest: +SKIP
...     site_of(sc).visibility
>>> with bar(args, "rendering markers", total=10) as advance:   # doctest: +SKIP
...     for m in markers: render(m); advance()
"""
from __future__ import annotations

import json
import sys
import time
from contextlib import contextmanager
from pathlib import Path

__all__ = ["step", "bar", "emit_json", "stdout_to_stderr"]


def _console(args):
    if getattr(args, "quiet", False):
        return None
    from rich.console import Console

    return Console(stderr=True, highlight=False)


@contextmanager
def step(args, description: str):
    """A spinner while the block runs, then one line with its duration (nothing when quiet)."""
    console = _console(args)
    if console is None:
        yield
        return
    t0 = time.perf_counter()
    with console.status(description + " ..."):
        yield
    console.print(f"  {description}: {time.perf_counter() - t0:.2f} s")


@contextmanager
def bar(args, description: str, total: int):
    """A progress bar over ``total`` items; yields ``advance()``."""
    console = _console(args)
    if console is None:
        yield lambda n=1: None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("  {task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=console, transient=False) as progress:
        task = progress.add_task(description, total=total)
        yield lambda n=1: progress.advance(task, n)


@contextmanager
def stdout_to_stderr():
    """Send what native libraries print on file descriptor 1 (HiGHS's banner) to stderr meanwhile.

    Results are the only thing on stdout, so ``--json -`` output stays parseable.
    """
    import os

    sys.stdout.flush()
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # captured stdout (tests): nothing native to redirect
        yield
        return
    saved = os.dup(fd)
    try:
        os.dup2(sys.stderr.fileno(), fd)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, fd)
        os.close(saved)


def emit_json(target: str | None, data) -> None:
    """Write ``data`` as JSON to the file ``target`` (atomically), or to stdout when ``target`` is ``-``."""
    if target is None:
        return
    text = json.dumps(data, indent=2) + "\n"
    if target == "-":
        sys.stdout.write(text)
        return
    from markeropt.io.atomic import write_atomic

    write_atomic(Path(target), text)
