"""The result of one placement solve, in the manner of ``scipy.optimize.OptimizeResult``."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

from markeropt.site.markers import Marker

__all__ = ["Placement", "STATUSES", "BOUND_SCOPES", "scope_of"]

#: Every status a solve can end with, and what it promises.
STATUSES = {
    "optimal": "the layout is optimal over its `bound_scope`: the solver proved that no layout of that scope covers "
               "more (the bound is within the gap tolerance of the best layout of the scope)",
    "time_limit": "the time limit stopped the solver: the layout is the best found, `bound` is proven",
    "interrupted": ("the user interrupted the solver (Ctrl-C, SIGTERM): the layout is the best found; `bound`, when the "
                    "method has one, is proven"),
    "node_limit": ("a node, iteration or gap limit of the solver stopped it short of a proof: the layout is the best "
                   "found, `bound` is proven"),
    "heuristic": "a heuristic found the layout: no bound is known",
    "infeasible": "no layout satisfies the constraints",
    "error": "the solver failed; see `message`",
}


#: What a proven ``bound`` (and a status "optimal") covers, :attr:`Placement.bound_scope`.
BOUND_SCOPES = {
    "slots": "layouts on a finite set of candidate positions: the slots, the exact candidates with conflicts, "
             "the typed slots (`guarantee` names which)",
    "continuous": "every layout over continuous positions on the mountable faces (the paper's λ)",
}


def scope_of(guarantee: str | None, bound) -> str | None:
    """The ``bound_scope`` of a ``guarantee``: "continuous" when the bound is proven over continuous
    positions (``guarantee == "continuous"``), None without a bound or a guarantee, else "slots"."""
    if bound is None or guarantee is None:
        return None
    return "continuous" if guarantee == "continuous" else "slots"


#: How the result line names each guarantee ("optimal over the slots", …).
_OVER = {"slots": "the slots", "exact": "the exact candidates", "robust cells": "the robust cells",
         "typed slots": "the typed slots",
         "continuous": "continuous positions"}


@dataclass(frozen=True)
class Placement:
    """A layout of M markers and what is known of its quality.

    Attributes
    ----------
    markers : tuple of :class:`~markeropt.site.markers.Marker`.
    coverage : weight share of the poses that see at least one marker (paper eq. 13, normalised).
    covered_weight, total_weight : the numerator and denominator of ``coverage``.
    bound : a proven upper bound on the coverage of any layout of the same problem, or None — the
        problem being that of ``bound_scope``, which always contains the layout printed: so
        ``bound ≥ coverage``. The default MILP layout (polished along the walls) has a bound over
        continuous positions; the slot certificate stays in ``info`` (``slot_coverage``,
        ``slot_bound``, ``slot_status``, ``slot_gap``, ``slot_markers``).
    gap : (bound − coverage) / coverage, or None; never negative.
    status : one of :data:`STATUSES`; "optimal" only when ``gap`` over ``bound_scope`` is within the
        tolerance: a slot-certified, polished layout whose continuous gap is open is not "optimal"
        (its status line says "slots certified; continuous gap X %").
    method : "milp", "sa", "greedy", ...
    runtime_s : wall time of the solve, seconds.
    scenario, M : the scenario's name and the number of markers.
    message : the solver's own words.
    nodes : branch-and-bound nodes, when the solver reports them.
    info : anything else the method reports (model size, reductions, restarts, ...).
    objective : what was optimised (docs/objectives.md): "coverage" (eq. 13), "coverage>=q",
        "weighted", "lexicographic" — ``coverage`` and ``bound`` are then that objective's value and
        proven bound, normalised; ``info["coverage_by_views"]`` has the plain coverages — or
        "min_markers" (the fewest markers reaching a target): ``M`` markers, ``coverage`` reached,
        ``bound`` a proven lower bound on the number of markers.
    guarantee : what ``bound`` proves, the same as ``info["guarantee"]`` where a path reports that:
        "slots" (a bound over layouts on the slots), "exact" (over the exact candidates, the maximal
        cells of the seen-interval arrangement), "continuous" (over every continuous layout on the
        mountable faces, docs/exact.md), "typed slots" (layouts of typed markers on the slots, under
        the budget), or None when nothing is proven (heuristics).
    bound_scope : (property) what ``bound`` and a status "optimal" cover, derived from ``guarantee``
        (:func:`scope_of`): "continuous" when ``guarantee`` is "continuous" (the bound is proven over
        every continuous layout), "slots" for any other guarantee (a finite candidate set: slots,
        exact candidates, typed slots), None when there is no bound (heuristics).
    """

    markers: tuple[Marker, ...]
    coverage: float
    covered_weight: float
    total_weight: float
    bound: float | None
    gap: float | None
    status: str
    method: str
    runtime_s: float
    scenario: str = ""
    M: int = 0
    message: str = ""
    nodes: int | None = None
    info: dict = field(default_factory=dict, compare=False)
    objective: str = "coverage"
    guarantee: str | None = None

    @property
    def bound_scope(self) -> str | None:
        """"slots", "continuous" or None: what ``bound`` covers (:func:`scope_of` of ``guarantee``)."""
        return scope_of(self.guarantee, self.bound)

    @property
    def success(self) -> bool:
        """True when the layout is proven optimal."""
        return self.status == "optimal"

    def to_dict(self) -> dict:
        def clean(v):
            return None if isinstance(v, float) and not math.isfinite(v) else v

        return {
            "scenario": self.scenario,
            "M": self.M,
            "method": self.method,
            "status": self.status,
            "coverage": self.coverage,
            "covered_weight": self.covered_weight,
            "total_weight": self.total_weight,
            "bound": clean(self.bound),
            "gap": clean(self.gap),
            "runtime_s": self.runtime_s,
            "nodes": self.nodes,
            "message": self.message,
            "markers": [m.to_dict() for m in self.markers],
            "info": self.info,
            "objective": self.objective,
            "guarantee": self.guarantee,
            "bound_scope": self.bound_scope,
        }

    def to_json(self, indent: int | None = 2) -> str:
        """The layout file of docs/reference/layout_file.md: the fields above, ``markers`` as a list of objects."""
        return json.dumps(self.to_dict(), indent=indent, default=_jsonable)

    def __repr__(self) -> str:
        """One line, as scipy's results print in a list: the fields a reader checks first."""
        b = "None" if self.bound is None else f"{self.bound:.6g}"
        return (f"Placement(method={self.method!r}, status={self.status!r}, M={self.M}, coverage={self.coverage:.6g}, "
                f"bound={b}, bound_scope={self.bound_scope!r}, runtime_s={self.runtime_s:.3g}, "
                f"markers=<{len(self.markers)} markers>)")

    def __str__(self) -> str:
        if self.objective == "min_markers":
            b = "—" if self.bound is None else f"{self.bound:g}"
            return (f"{self.method} on {self.scenario or 'scenario'}: {self.info.get('objective', 'fewest markers')}: "
                    f"{self.status}\n  M = {self.M} markers (proven ≥ {b}), coverage {100 * self.coverage:.3f} %"
                    f"  ({self.runtime_s:.2f} s)")
        b = "—" if self.bound is None else f"{100 * self.bound:.3f} %"
        g = "—" if self.gap is None else f"{100 * self.gap:.4f} %"
        slot = self.info.get("slot_coverage")
        sb = self.info.get("slot_bound")
        moved = self.info.get("polish", {}).get("moved")
        polished = (f"\n  slot layout {100 * slot:.3f} %, slot bound {100 * sb:.3f} % ({self.info.get('slot_status')}); "
                    f"polished along the walls ({moved} moved); bound and gap are over continuous positions"
                    if slot is not None and sb is not None and self.bound_scope == "continuous" else "")
        return (
            f"{self.method} on {self.scenario or 'scenario'}, M = {self.M}: {self.status_line()}\n"
            f"  {'coverage' if self.objective == 'coverage' else self.objective} {100 * self.coverage:.3f} %"
            f"  bound {b}  gap {g}  ({self.runtime_s:.2f} s)" + polished
            + (f"\n  objective: {self.info['objective']}" if self.objective != "coverage" and "objective" in self.info else "")
        )

    def status_line(self) -> str:
        """The status and what it is over: "optimal over the slots", "optimal over continuous
        positions", "time_limit (bound over the slots)", "heuristic (no bound)"."""
        if self.status == "heuristic":
            return "heuristic (no bound)"
        if self.bound_scope is None or self.status not in ("optimal", "time_limit", "interrupted", "node_limit"):
            return self.status
        over = _OVER.get(self.guarantee, self.guarantee)
        if self.status == "optimal":
            return f"optimal over {over}"
        if self.bound_scope == "continuous" and self.info.get("slot_status") == "optimal" and self.gap is not None:
            return f"slots certified; continuous gap {100 * self.gap:.4f} % ({self.status})"
        return f"{self.status} (bound over {over})"


def _jsonable(v):
    try:
        import numpy as np

        if isinstance(v, np.generic):
            return v.item()
        if isinstance(v, np.ndarray):
            return v.tolist()
    except ImportError:  # pragma: no cover
        pass
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")
