"""The paper's literal models as Placements: the slot-linearised MILP (HiGHS) and the continuous MINLP (SCIP).

The back ends are :func:`markeropt.solvers.literal.run_literal` and
:func:`~markeropt.solvers.literal.run_literal_continuous`; here their layouts are re-evaluated with
:func:`~markeropt.coverage.evaluate.evaluate_coverage`, independently of the model that chose them.
Both models are solved to a feasibility tolerance, so a disagreement between the model and the
evaluation does not raise: ``status`` "optimal" becomes "error" and ``message`` says so.

Both model a marker as a point (the paper's eqs. 4–12 at its centre): a scenario not under the paper's
point model raises :class:`~markeropt.errors.SolverError` before anything is built — use
``mo.paper_model(sc)``, or ``[markers] visibility = "point"`` and ``install_tolerance_m = 0`` in the
file (docs/marker_model.md).
"""
from __future__ import annotations

import time
from typing import Callable

from markeropt.coverage.evaluate import marker_views
from markeropt.formulations.literal_data import require_point_model
from markeropt.placement.assemble import assemble, assemble_empty, evaluate_layout, outcome_markers
from markeropt.placement.result import Placement
from markeropt.site.site import site_of
from markeropt.solvers.literal import run_literal, run_literal_continuous

__all__ = ["solve_literal", "solve_literal_continuous"]


def solve_literal(sc, M: int, *, time_limit: float | None = None, threads: int | None = None,
                  progress: Callable[[dict], None] | None = None, mip_rel_gap: float = 1e-6,
                  highs_options: dict | None = None, start: bool = True, symmetry: bool = True,
                  strength: str = "flags") -> Placement:
    """Solve the paper's eqs. 2–13, slot-linearised, with HiGHS (:func:`~markeropt.solvers.literal.run_literal`).

    Returns
    -------
    Placement
        ``method`` "milp"; ``bound`` HiGHS's dual bound as coverage (``guarantee`` "slots"); ``info``
        the formulation, the model's size and the covered weight the model claims.

    Raises
    ------
    SolverError
        ``sc`` is not under the paper's point model (key "formulation"; ``mo.paper_model(sc)`` is).
    """
    require_point_model(sc)
    t0 = time.perf_counter()
    out = run_literal(sc, M, time_limit=time_limit, threads=threads, progress=progress, mip_rel_gap=mip_rel_gap,
                      highs_options=highs_options, start=start, symmetry=symmetry, strength=strength)
    if not out.has_layout:
        return assemble_empty(sc, M, status=out.status, method="milp", runtime_s=time.perf_counter() - t0,
                              message=out.message, info=out.info, guarantee="slots")
    markers = outcome_markers(sc, out)
    ev = evaluate_layout(sc, markers)
    return assemble(
        sc, markers, M=M, evaluation=ev, claimed=out.objective,
        mismatch="; the model claims covered weight {claimed:g}, the evaluation finds {found:g} (solver tolerance)",
        bound=min(1.0, out.bound / ev.total_weight), gap=out.gap, status=out.status, method="milp",
        runtime_s=time.perf_counter() - t0, message=out.message, nodes=out.nodes, info=out.info, guarantee="slots",
    )


def solve_literal_continuous(sc, M: int, *, time_limit: float | None = None, gamma_bound: float | None = None,
                             scip_options: dict | None = None) -> Placement:
    """Solve the paper's MINLP with continuous λ with SCIP, globally
    (:func:`~markeropt.solvers.literal.run_literal_continuous`). For tiny instances only (M ≤ 2, a few
    walls, tens of poses). ``bound`` is SCIP's dual bound as coverage; ``method`` is "minlp".
    ``sc`` must be under the paper's point model, as for :func:`solve_literal`.
    """
    require_point_model(sc)
    t0 = time.perf_counter()
    out = run_literal_continuous(sc, M, time_limit=time_limit, gamma_bound=gamma_bound, scip_options=scip_options)
    total = float(site_of(sc).poses.weight.sum())
    bound = None if out.bound is None else min(1.0, out.bound / total)
    if not out.has_layout:
        return assemble_empty(sc, M, status=out.status, method="minlp", runtime_s=time.perf_counter() - t0,
                              message=out.message, bound=bound, info=out.info, guarantee="continuous")
    markers = outcome_markers(sc, out)
    ev = evaluate_layout(sc, markers)
    gap = None if bound is None else (bound - ev.coverage) / max(ev.coverage, 1e-12)
    info = {**out.info, "views": marker_views(sc, markers).tolist()}
    return assemble(
        sc, markers, M=M, evaluation=ev, claimed=out.objective, agree="at_least",
        mismatch="; SCIP claims covered weight {claimed:g}, the evaluation finds {found:g}",
        bound=bound, gap=gap, status=out.status, method="minlp", runtime_s=time.perf_counter() - t0,
        message=out.message, nodes=out.nodes, info=info, guarantee="continuous",
    )
