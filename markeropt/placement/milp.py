"""The covering MILP over candidates (paper eqs. 12–13): build, reduce, start, solve exactly, and
assemble the :class:`~markeropt.placement.result.Placement` — shared by :func:`markeropt.solve_placement`, the
objectives beyond eq. 13 (objectives.py) and the continuous refinement (refine.py)."""

from __future__ import annotations

import functools
import time

import numpy as np

from markeropt.candidates.exact import exact_candidates
from markeropt.candidates.candidates import Candidates, slot_candidates
from markeropt.coverage.evaluate import evaluate_coverage
from markeropt.errors import SolverError
from markeropt.formulations.cover import CoverModel, reduce_cover
from markeropt.placement.result import Placement
from markeropt.solvers.benders import branch_and_cut
from markeropt.solvers.greedy import greedy_swap, swap_search
from markeropt.solvers.highs import solve_cover_highs

__all__ = ["solve_milp", "layout_markers", "assemble_placement"]


def assemble_placement(sc, cand: Candidates, model: CoverModel, cols, M, **fields) -> Placement:
    """Assemble a Placement, re-evaluating the layout independently of the model that chose it."""
    markers = layout_markers(sc, cand, model, cols, M)
    ev = evaluate_coverage(sc, markers, detail=True)
    return Placement(
        markers=markers,
        coverage=ev.coverage,
        covered_weight=ev.covered_weight,
        total_weight=ev.total_weight,
        scenario=sc.name,
        M=M,
        **fields,
    )


def layout_markers(sc, cand: Candidates, model: CoverModel, cols, M) -> tuple:
    """The markers at the model columns ``cols``, topped up to M from the candidates the reduced model
    dropped (useless ones), away from conflicts."""
    cols = np.asarray(cols, dtype=np.int64)
    cand_idx = model.columns[cols] if len(model.columns) else cols
    markers = tuple(cand.marker(sc, int(c)) for c in cand_idx)
    if len(markers) < M:
        # the reduced model dropped useless columns: top up from all candidates, away from conflicts
        partners: dict[int, set] = {}
        for a, b in cand.conflicts:
            partners.setdefault(int(a), set()).add(int(b))
            partners.setdefault(int(b), set()).add(int(a))
        used = set(map(int, cand_idx))
        blocked = used.union(*(partners.get(c, set()) for c in used))
        extra = []
        for c in range(len(cand)):
            if len(markers) + len(extra) == M:
                break
            if c not in blocked:
                extra.append(c)
                blocked |= {c} | partners.get(c, set())
        markers += tuple(cand.marker(sc, c) for c in extra)
    return markers


def solve_model(model: CoverModel, M, start, *, solver, time_limit, threads, mip_rel_gap, progress, n_groups,
                 highs_options):
    """Solve a covering model exactly: (columns, objective, bound, status, nodes, message, info)."""
    info = {}
    if solver == "branch-and-cut":
        # node LPs of C + G columns, solved by HiGHS; the tree and the Benders cuts are ours
        bc = branch_and_cut(model, M, start=start, time_limit=time_limit, mip_rel_gap=mip_rel_gap, progress=progress,
                            n_groups=n_groups, heuristic=lambda x: swap_search(model, np.argsort(-x)[:M], max_rounds=20))
        cols, objective, bound, status, nodes = bc.columns, bc.objective, bc.bound, bc.status, bc.nodes
        message = f"branch-and-Benders-cut: {bc.nodes} nodes, {bc.cuts} cuts, {bc.lp_solves} HiGHS LP solves"
        info.update(cuts=bc.cuts, lp_solves=bc.lp_solves, root_bound=bc.root_bound / model.total_weight)
    else:
        # HiGHS's own branch-and-cut on the full (reduced) model, started from greedy + swap
        out = solve_cover_highs(model, M, start=start, time_limit=time_limit, threads=threads, mip_rel_gap=mip_rel_gap,
                                progress=progress, options=highs_options)
        cols, objective, bound, status, nodes = out.columns, out.objective, out.bound, out.status, out.nodes
        message = out.message
        if not len(cols):
            cols, objective = start, model.covered_weight(start)
    return cols, objective, bound, status, nodes, message, info


def solve_milp(sc, M, *, time_limit, threads, progress, mip_rel_gap=1e-6, solver="branch-and-cut", highs_options=None,
                formulation="compact", n_groups=512, candidates="slots", **opts):
    if formulation == "literal":
        from markeropt.solvers.literal import solve_literal  # the paper's eqs. 2–13, linearised (big-M)

        return solve_literal(sc, M, time_limit=time_limit, threads=threads, progress=progress, mip_rel_gap=mip_rel_gap,
                             highs_options=highs_options, **opts)
    if formulation != "compact":
        raise SolverError(f"`formulation` must be 'compact' or 'literal', not {formulation!r}", key="formulation")
    if solver not in ("branch-and-cut", "highs"):
        raise SolverError(f"`solver` must be 'branch-and-cut' or 'highs', not {solver!r}", key="solver")
    if candidates not in ("slots", "exact", "refine"):
        raise SolverError(f"`candidates` must be 'slots', 'exact' or 'refine', not {candidates!r}", key="candidates")
    solve = functools.partial(solve_model, solver=solver, threads=threads, n_groups=n_groups, highs_options=highs_options)
    if candidates == "refine":  # a certified continuous gap by refining fattened slots (docs/exact.md)
        from markeropt.placement.refine import solve_refined

        return solve_refined(sc, M, solve_model=solve, time_limit=time_limit, mip_rel_gap=mip_rel_gap,
                             progress=progress, **opts)
    t0 = time.perf_counter()
    cand = slot_candidates(sc) if candidates == "slots" else exact_candidates(sc)  # exact: docs/exact.md
    model = reduce_cover(cand)
    start = greedy_swap(model, M)
    info = {"model": dict(model.stats), "greedy_start": float(model.covered_weight(start) / model.total_weight),
            "tolerance": mip_rel_gap, "solver": solver,
            "candidates": {"kind": cand.kind, "count": len(cand), "conflicts": len(cand.conflicts),
                           # exact over continuous positions only when no two candidates conflict (docs/exact.md)
                           "continuous_exact": cand.kind == "exact" and (M == 1 or not len(cand.conflicts))}}
    # what `bound` bounds: the continuous problem, or only layouts on these candidates
    info["guarantee"] = "continuous" if info["candidates"]["continuous_exact"] else cand.kind
    if time_limit is not None:  # the time already spent on visibility, reductions and the start counts
        time_limit = max(0.05, time_limit - (time.perf_counter() - t0))
    cols, objective, bound, status, nodes, message, extra = solve(model, M, start, time_limit=time_limit,
                                                                  mip_rel_gap=mip_rel_gap, progress=progress)
    info.update(extra)
    gap = max(0.0, (bound - objective) / max(objective, 1e-12))
    res = assemble_placement(
        sc, cand, model, cols, M,
        bound=min(1.0, bound / model.total_weight), gap=gap, status=status, method="milp",
        runtime_s=time.perf_counter() - t0, message=message, nodes=nodes, info=info,
    )
    # The model and the independent evaluation must agree on the layout the solver returned.
    if abs(res.covered_weight - objective) > 1e-6 * max(1.0, res.total_weight):
        raise RuntimeError(f"internal error: the model counts {objective} covered weight, evaluation {res.covered_weight}")
    return res
