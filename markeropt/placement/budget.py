"""Marker types under a budget: choose each marker's type and position together (docs/marker_types.md).

    maximise  coverage = Σ_k w_k z_k / Σ_k w_k           (paper eq. 13)
    over      markers on (slot, type) pairs, at most one per slot, the minimum separation apart on a
              face whatever their types, Σ cost ≤ budget (and optionally at most M markers),
              z_k = 1 when pose k sees a marker within that marker's type range (eqs. 4–12).

Solved exactly on the reduced model of :mod:`markeropt.formulations.budget`, started from the
cost-effective greedy, by the Benders cuts in SCIP's tree with the budget rows in its master
(default, as for a fixed M: :mod:`markeropt.solvers.scip_bc`), by the branch-and-Benders-cut of
:mod:`markeropt.solvers.benders` on HiGHS LPs (``solver="branch-and-cut"``) or by HiGHS's MIP
(``solver="highs"``); the result carries the proven bound like every other MILP solve.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from markeropt.errors import SolverError
from markeropt.formulations.budget import budget_rows, reduce_budget
from markeropt.placement.options import check_limits, check_number, check_whole
from markeropt.candidates.typed import typed_candidates
from markeropt.placement.assemble import assemble
from markeropt.placement.result import Placement
from markeropt.model.scenario import Scenario
from markeropt.solvers.benders import branch_and_cut
from markeropt.solvers.greedy import budget_greedy, budget_rounding, heuristic_outcome
from markeropt.solvers.highs import solve_cover_highs
from markeropt.solvers.scip_bc import scip_branch_and_cut
from markeropt.solvers.outcome import SolveOutcome

__all__ = ["solve_budget"]


def _validate(sc, budget, M, method, time_limit=None, threads=None):
    if not isinstance(sc, Scenario):
        raise SolverError(f"`scenario` must be a Scenario (from load_scenario), not {type(sc).__name__}")
    check_number(budget, "budget", what="a finite number", finite=True)
    if not sc.marker_types:
        raise SolverError("a budget needs marker types with costs: the scenario declares no [[marker_type]]",
                          path=sc.source, key="budget")
    check_whole(M, "M", 1, label="`M` (the cap on the number of markers)", none_ok=True)
    cheapest = min(sc.marker_types, key=lambda t: t.cost)
    if budget < cheapest.cost:
        raise SolverError(f"budget {budget:g} buys no marker: the cheapest type, {cheapest.name!r}, costs {cheapest.cost:g}",
                          path=sc.source, key="budget")
    check_limits(time_limit, threads)
    if method not in ("milp", "greedy"):
        raise SolverError(f"with a budget, `method` must be 'milp' or 'greedy', not {method!r}", key="method")
    if any(getattr(z, "kind", None) == "must_cover" for z in getattr(sc, "zones", ())):
        # must-cover floors are constraints of the fixed-M objectives; this model does not carry them
        raise SolverError("a budget cannot be combined with must-cover zones yet (the budget model carries no "
                          "coverage floors): drop the must-cover [[zone]]s, or solve a fixed M with them",
                          path=sc.source, key="budget")


def solve_budget(sc: Scenario, budget: float, *, M: int | None = None, method: str = "milp", time_limit=None,
                 threads=None, progress=None, mip_rel_gap: float = 1e-6, solver: str = "scip",
                 highs_options: dict | None = None, n_groups: int = 512, hull: bool = True, seed=None) -> Placement:
    """Best layout of typed markers costing at most ``budget`` (and at most ``M`` markers, if given).

    Called by :func:`markeropt.solve_placement` with ``budget=...``. ``method="milp"`` proves its
    bound (status "optimal" within ``mip_rel_gap``, or "time_limit"/"interrupted" with the bound);
    ``"greedy"`` is the cost-effective greedy, status "heuristic". ``solver``: "scip" (default),
    "branch-and-cut" or "highs", as for a fixed M. ``hull=False`` keeps only the plain row Σ cost·x ≤ B
    (no integer-hull facets; for benchmarks). Each marker records its ``type``;
    ``info`` holds ``budget``, ``cost`` (spent), ``max_markers`` and the count of each ``types``.
    """
    _validate(sc, budget, M, method, time_limit, threads)
    if solver not in ("scip", "branch-and-cut", "highs"):
        raise SolverError(f"`solver` must be 'scip', 'branch-and-cut' or 'highs', not {solver!r}", key="solver")
    t0 = time.perf_counter()
    budget = float(budget)
    cand = typed_candidates(sc)
    model, cost = reduce_budget(cand, cand.cost, budget)
    start = budget_greedy(model, cost, budget, M)
    info = {"budget": budget, "max_markers": M, "model": dict(model.stats), "tolerance": mip_rel_gap, "solver": solver,
            "candidates": {"kind": cand.kind, "count": len(cand), "conflicts": len(cand.conflicts)},
            "greedy_start": float(model.covered_weight(start) / model.total_weight) if len(start) else 0.0}
    if method == "greedy":
        out = heuristic_outcome(model, start, "cost-effective greedy under the budget")
    elif model.n_cols == 0:  # no affordable marker is seen by any pose: nothing to decide
        out = SolveOutcome(columns=start, objective=0.0, bound=0.0, status="optimal", nodes=0,
                           message="no affordable candidate is seen by any pose")
    else:
        if time_limit is not None:  # the time spent on visibility and reductions counts
            time_limit = max(0.05, time_limit - (time.perf_counter() - t0))
        cap = model.n_cols if M is None else int(M)
        if hull:  # the budget's integer-hull facets and the count cap it implies (formulations/budget.py)
            cap = min(cap, int(math.floor(budget / min(t.cost for t in sc.marker_types) + 1e-9)))
            rows = budget_rows(cand.type_index[model.columns], np.array([t.cost for t in sc.marker_types]), budget, M)
        else:  # the plain budget row only (for comparison)
            rows = (cost[None, :], np.array([budget]))
        info["budget_rows"] = len(rows[1])
        if solver == "scip":
            out = scip_branch_and_cut(model, cap, start=start, time_limit=time_limit, threads=threads,
                                      mip_rel_gap=mip_rel_gap, progress=progress, side_rows=rows,
                                      faces=cand.face[model.columns])
            info.update(cuts=out.info["cuts"], lp_solves=out.info["lp_solves"],
                        root_bound=out.info["root_bound"] / model.total_weight)
        elif solver == "branch-and-cut":
            out = branch_and_cut(model, cap, start=start, time_limit=time_limit, mip_rel_gap=mip_rel_gap,
                                 progress=progress, n_groups=n_groups, side_rows=rows,
                                 heuristic=lambda x: budget_rounding(model, cost, budget, M, x))
            info.update(cuts=out.info["cuts"], lp_solves=out.info["lp_solves"],
                        root_bound=out.info["root_bound"] / model.total_weight)
        else:
            out = solve_cover_highs(model, cap, start=start, time_limit=time_limit, threads=threads,
                                    mip_rel_gap=mip_rel_gap, progress=progress, options=highs_options, side_rows=rows)
            if not len(out.columns):
                out = replace(out, columns=start, objective=model.covered_weight(start))
    cols, objective, bound = out.columns, out.objective, out.bound
    cols = np.asarray(cols, dtype=np.int64)
    spent = float(cost[cols].sum())
    if spent > budget * (1 + 1e-9) or (M is not None and len(cols) > M):
        raise SolverError(f"internal error: the layout costs {spent} of {budget} with {len(cols)} markers (cap {M})")
    markers = tuple(cand.marker(sc, int(c)) for c in model.columns[cols])
    info.update(cost=spent, types={t.name: sum(m.type == t.name for m in markers) for t in sc.marker_types})
    # the model and the independent, per-type evaluation must agree on the layout
    return assemble(
        sc, markers, M=len(markers), claimed=objective,
        bound=None if bound is None else min(1.0, bound / model.total_weight),
        gap=None if bound is None else max(0.0, (bound - objective) / max(objective, 1e-12)),
        status=out.status, method=method, runtime_s=time.perf_counter() - t0, message=out.message, nodes=out.nodes,
        info=info,
        guarantee=None if bound is None else cand.kind,
    )
