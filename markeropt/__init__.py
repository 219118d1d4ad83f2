"""markeropt — certified-optimal placement of visual markers on indoor floor plans.

>>> import markeropt as mo
>>> sc = mo.load_scenario("models/room1.toml")          # doctest: +SKIP
>>> res = mo.solve_placement(sc, M=10)                  # doctest: +SKIP
>>> mo.evaluate_coverage(sc, res.markers)               # doctest: +SKIP
"""
from .coverage import coverage_matrix, evaluate_coverage
from .errors import LayoutError, MarkeroptError, ScenarioError, SolverError
from .fine_coverage import fine_coverage
from .layout import Marker
from .placement import solve_placement
from .result import Placement
from .scenario import Scenario
from .scenario_file import load_scenario, save_scenario
from .visibility import seen_intervals, sees

__version__ = "0.1.0"

__all__ = [
    "Scenario",
    "Marker",
    "load_scenario",
    "save_scenario",
    "solve_placement",
    "Placement",
    "evaluate_coverage",
    "fine_coverage",
    "coverage_matrix",
    "seen_intervals",
    "sees",
    "MarkeroptError",
    "ScenarioError",
    "LayoutError",
    "SolverError",
]
