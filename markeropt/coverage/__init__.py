"""Coverage of a layout: the pose × candidate matrix, the exact evaluation, and fine coverage."""
from markeropt.coverage.evaluate import CoverageResult, SlotRuns, coverage_matrix, evaluate_coverage, marker_views, slot_runs
from markeropt.coverage.fine import FineCoverage, fine_coverage

__all__ = ["SlotRuns", "slot_runs", "coverage_matrix", "CoverageResult", "marker_views", "evaluate_coverage",
           "FineCoverage", "fine_coverage"]
