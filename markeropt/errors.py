"""Exception types: every bad input is reported as one line naming the file, the key and the problem."""
from __future__ import annotations

__all__ = ["MarkeroptError", "ScenarioError", "LayoutError", "SolverError", "LocalizationError"]


class MarkeroptError(ValueError):
    """Base class of the errors markeropt raises for bad input; the CLI prints ``str(err)`` only."""

    def __init__(self, problem: str, *, path=None, key: str | None = None):
        self.path = None if path is None else str(path)
        self.key = key
        self.problem = problem
        where = ": ".join(part for part in (self.path, self.key) if part)
        super().__init__(f"{where}: {problem}" if where else problem)


class ScenarioError(MarkeroptError):
    """A scenario file (or Scenario object) is invalid: ``path``, ``key`` and ``problem`` say how."""


class LayoutError(MarkeroptError):
    """A layout (list of markers, or a layout JSON file) does not fit the scenario."""


class SolverError(MarkeroptError):
    """A solve was asked something it cannot do (e.g. more markers than placeable slots)."""


class LocalizationError(MarkeroptError):
    """A filter or a flight was asked something it cannot do (e.g. an iterated second-order update)."""
