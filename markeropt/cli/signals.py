"""Ctrl-C (SIGINT) and SIGTERM for the command line: the first one stops the work, what was found is kept.

:func:`install` (first thing in :func:`markeropt.cli.main.main`) makes both signals raise
``KeyboardInterrupt`` in the main thread — the solvers already catch it and return their best layout
with status ``interrupted`` — and records which signal came, so the command exits with 128 + its
number (130 for SIGINT, 143 for SIGTERM). While results are written (:func:`holding`) a further
signal is only recorded, so a second Ctrl-C cannot leave the layout file half-done. A signal the
parent process ignores (``nohup``, a background job's SIGINT) stays ignored.
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

__all__ = ["Interrupted", "install", "restore", "received", "exit_code", "holding", "check", "name"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_state = {"signum": None, "hold": 0}


class Interrupted(Exception):
    """Raised by :func:`check` (from a sweep's per-result callback) once a signal has come: the sweep
    stops after the result in hand, which the command still writes."""


def _handler(signum, frame):
    if _state["signum"] is None:
        _state["signum"] = signum
    if _state["hold"]:
        return  # writing results: finish them first, the exit status still says interrupted
    raise KeyboardInterrupt


def install() -> dict:
    """Install the handlers (main thread only); returns the previous ones for :func:`restore`."""
    _state["signum"], _state["hold"] = None, 0
    old = {}
    if threading.current_thread() is not threading.main_thread():
        return old
    for s in _SIGNALS:
        prev = signal.getsignal(s)
        if prev is signal.SIG_IGN:
            continue
        old[s] = prev
        signal.signal(s, _handler)
    return old


def restore(old: dict) -> None:
    """Put back the handlers :func:`install` replaced (tests call ``main`` in their own process)."""
    for s, h in old.items():
        signal.signal(s, h if h is not None else signal.SIG_DFL)


def received() -> int | None:
    """The number of the first signal received, or None."""
    return _state["signum"]


def name() -> str:
    s = _state["signum"]
    return "interrupted" if s in (None, signal.SIGINT) else f"terminated ({signal.Signals(s).name})"


def exit_code() -> int:
    """128 + the signal's number: 130 for Ctrl-C (also when none was recorded), 143 for SIGTERM."""
    return 128 + (_state["signum"] or signal.SIGINT)


def check() -> None:
    """Raise :class:`Interrupted` when a signal has come (between two results of a sweep)."""
    if _state["signum"] is not None:
        raise Interrupted(name())


@contextmanager
def holding():
    """Signals are recorded but do not interrupt the block (writing the results)."""
    _state["hold"] += 1
    try:
        yield
    finally:
        _state["hold"] -= 1
