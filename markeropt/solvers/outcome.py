"""What every solver back end returns: one :class:`SolveOutcome`, in the model's own units.

The back ends (HiGHS on the covering model, the branch-and-Benders-cut, HiGHS's MIP on the
multi-cover models, the paper's literal models through Pyomo, simulated annealing, greedy + swap)
know nothing of :class:`~markeropt.placement.result.Placement`; ``markeropt.placement.assemble``
turns an outcome into one, after re-evaluating the layout independently.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["SolveOutcome", "STATUSES"]

#: The library's statuses (the meaning of each: :data:`markeropt.placement.result.STATUSES`).
STATUSES = ("optimal", "time_limit", "interrupted", "node_limit", "heuristic", "infeasible", "error")


@dataclass(frozen=True)
class SolveOutcome:
    """What one solve established.

    Attributes
    ----------
    columns : chosen model columns (int array), or None when the back end places markers directly.
    objective : the incumbent's value in the model's units (covered weight; for the fewest-markers
        model, the number of markers), as the back end computed it.
    bound : a proven upper bound in the same units (a lower bound on the count for the fewest-markers
        model), or None when nothing is proven (heuristics).
    status : one of :data:`STATUSES`.
    nodes : branch-and-bound nodes, when the back end reports them.
    message : the back end's own words.
    info : anything else the back end reports (cuts, LP solves, model size, runs, ...).
    faces, offsets : the markers as (face index, offset along the face) arrays, when the back end
        places markers directly (annealing, the literal models), else None.
    gap : the relative gap as the back end reports it, or None.
    runtime_s : wall time of the back end, seconds.
    """

    columns: np.ndarray | None = None
    objective: float = 0.0
    bound: float | None = None
    status: str = "error"
    nodes: int | None = None
    message: str = ""
    info: dict = field(default_factory=dict, compare=False)
    faces: np.ndarray | None = None
    offsets: np.ndarray | None = None
    gap: float | None = None
    runtime_s: float = 0.0

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f"SolveOutcome: unknown status {self.status!r}")

    @property
    def has_layout(self) -> bool:
        """True when the outcome holds a layout (columns or placed markers)."""
        if self.faces is not None:
            return len(self.faces) > 0
        return self.columns is not None and len(self.columns) > 0
