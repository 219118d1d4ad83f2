"""markeropt — certified-optimal placement of visual markers on indoor floor plans.

>>> import markeropt as mo
>>> sc = mo.load_scenario("models/room1.toml")          # doctest: +SKIP
>>> res = mo.solve_placement(sc, M=10)                  # doctest: +SKIP
>>> mo.evaluate_coverage(sc, res.markers)               # doctest: +SKIP
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

#: Where each public name lives. The façade loads a module when one of its names is first used, so
#: ``import markeropt`` (and ``python -m markeropt`` before its first command) stays quick.
_WHERE = {
    "coverage_matrix": "markeropt.coverage.evaluate", "evaluate_coverage": "markeropt.coverage.evaluate",
    "LayoutError": "markeropt.errors", "LocalizationError": "markeropt.errors", "MarkeroptError": "markeropt.errors",
    "ScenarioError": "markeropt.errors", "SolverError": "markeropt.errors",
    "fine_coverage": "markeropt.coverage.fine",
    "evaluate_sampled": "markeropt.coverage.sampled", "sees_marker": "markeropt.coverage.sampled",
    "Marker": "markeropt.model.marker",
    "solve_placement": "markeropt.placement.solve",
    "Placement": "markeropt.placement.result",
    "Scenario": "markeropt.model.scenario", "paper_model": "markeropt.model.scenario",
    "load_scenario": "markeropt.io.scenario_file", "save_scenario": "markeropt.io.scenario_file",
    "Site": "markeropt.site.site", "site_of": "markeropt.site.site",
    "seen_intervals": "markeropt.site.visibility", "sees": "markeropt.site.visibility",
}

if TYPE_CHECKING:  # what type checkers and IDEs see: the same names, imported eagerly
    from markeropt.coverage.evaluate import coverage_matrix, evaluate_coverage
    from markeropt.coverage.fine import fine_coverage
    from markeropt.coverage.sampled import evaluate_sampled, sees_marker
    from markeropt.errors import LayoutError, LocalizationError, MarkeroptError, ScenarioError, SolverError
    from markeropt.io.scenario_file import load_scenario, save_scenario
    from markeropt.model.marker import Marker
    from markeropt.model.scenario import Scenario, paper_model
    from markeropt.placement.result import Placement
    from markeropt.placement.solve import solve_placement
    from markeropt.site.site import Site, site_of
    from markeropt.site.visibility import seen_intervals, sees


def __getattr__(name: str):
    """A public name, from its module on first use (PEP 562)."""
    where = _WHERE.get(name)
    if where is None:
        raise AttributeError(f"module 'markeropt' has no attribute {name!r}")
    value = getattr(importlib.import_module(where), name)
    globals()[name] = value  # later uses skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE))


__version__ = "0.1.0"

__all__ = [
    "Scenario",
    "Site",
    "site_of",
    "Marker",
    "load_scenario",
    "save_scenario",
    "solve_placement",
    "Placement",
    "evaluate_coverage",
    "evaluate_sampled",
    "sees_marker",
    "paper_model",
    "fine_coverage",
    "coverage_matrix",
    "seen_intervals",
    "sees",
    "MarkeroptError",
    "ScenarioError",
    "LayoutError",
    "SolverError",
    "LocalizationError",
]
