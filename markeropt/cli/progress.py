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

__all__ = ["step", "bar", "emit_json", "stdout_to_stderr", "heartbeat", "Heartbeat", "progress_interval"]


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
    from markeropt.cli.signals import holding

    with holding():  # a signal meanwhile waits until the output is complete
        if target == "-":
            sys.stdout.write(text)
            sys.stdout.flush()
            return
        from markeropt.io.atomic import write_atomic

        write_atomic(Path(target), text)


def progress_interval() -> float:
    """Seconds between heartbeat lines: ``MARKEROPT_PROGRESS_S`` if set, else 5 on a terminal, 30 otherwise."""
    import os

    try:
        v = float(os.environ.get("MARKEROPT_PROGRESS_S", ""))
        if v > 0:
            return v
    except ValueError:
        pass
    try:
        tty = sys.stderr.isatty()
    except (AttributeError, ValueError):
        tty = False
    return 5.0 if tty else 30.0


class Heartbeat:
    """A line on stderr at least every few seconds while a long step runs (a thread; nothing when quiet).

    ``what`` is the step in words, updated with :meth:`say`; :meth:`touch` tells it another progress
    line was just printed (the next heartbeat waits a full interval again).
    """

    def __init__(self, args, what: str):
        import threading

        self.quiet = getattr(args, "quiet", False)
        self.what, self.t0, self.last = what, time.perf_counter(), time.perf_counter()
        self.interval = progress_interval()
        self._stop = threading.Event()
        self._thread = None if self.quiet else threading.Thread(target=self._run, name="markeropt-heartbeat", daemon=True)

    def say(self, what: str) -> None:
        self.what = what

    def touch(self) -> None:
        self.last = time.perf_counter()

    def _run(self) -> None:
        while not self._stop.wait(min(self.interval, 0.25)):
            now = time.perf_counter()
            if now - self.last >= self.interval:
                self.last = now
                try:
                    print(f"  {now - self.t0:7.1f} s  {self.what} ...", file=sys.stderr, flush=True)
                except (OSError, ValueError):  # stderr closed: nothing more to say
                    return

    def __enter__(self):
        if self._thread is not None:
            self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        return False


def heartbeat(args, what: str) -> Heartbeat:
    """``with heartbeat(args, "solving M = 5") as hb: ...`` — see :class:`Heartbeat`."""
    return Heartbeat(args, what)
