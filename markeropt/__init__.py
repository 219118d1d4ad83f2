"""markeropt — certified-optimal placement of visual markers on indoor floor plans.

>>> import markeropt as mo
>>> sc = mo.load_scenario("models/room1.toml")          # doctest: +SKIP
>>> res = mo.solve_placement(sc, M=10)                  # doctest: +SKIP
>>> mo.evaluate_coverage(sc, res.markers)               # doctest: +SKIP
"""
from markeropt.coverage.evaluate import coverage_matrix, evaluate_coverage
from markeropt.errors import LayoutError, LocalizationError, MarkeroptError, ScenarioError, SolverError
from markeropt.coverage.fine import fine_coverage
from markeropt.coverage.sampled import evaluate_sampled, sees_marker
from markeropt.model.marker import Marker
from markeropt.placement.solve import solve_placement
from markeropt.placement.result import Placement
from markeropt.model.scenario import Scenario, paper_model
from markeropt.io.scenario_file import load_scenario, save_scenario
from markeropt.site.site import Site, site_of
from markeropt.site.visibility import seen_intervals, sees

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
