"""Validation of the limits every solve takes: ``time_limit`` and ``threads``."""

from __future__ import annotations

from markeropt.errors import SolverError


def check_limits(time_limit, threads) -> None:
    """Raise :class:`SolverError` unless ``time_limit`` is None or seconds > 0 and ``threads`` is None
    or a whole number ≥ 1."""
    if time_limit is not None and not (isinstance(time_limit, (int, float)) and not isinstance(time_limit, bool)
                                       and time_limit > 0):
        raise SolverError(f"`time_limit` must be a number of seconds > 0, not {time_limit!r}", key="time_limit")
    if threads is not None and not (isinstance(threads, int) and not isinstance(threads, bool) and threads >= 1):
        raise SolverError(f"`threads` must be a whole number ≥ 1, not {threads!r}", key="threads")
