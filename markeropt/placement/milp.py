"""The covering MILP over candidates (paper eqs. 12–13): build, reduce, start, solve exactly, and
assemble the :class:`~markeropt.placement.result.Placement` — shared by :func:`markeropt.solve_placement`, the
objectives beyond eq. 13 (objectives.py) and the continuous refinement (refine.py)."""

from __future__ import annotations

import functools
import time
from dataclasses import replace

import numpy as np

from markeropt.candidates.exact import exact_candidates, polish_layout
from markeropt.candidates.candidates import Candidates, slot_candidates
from markeropt.errors import SolverError
from markeropt.formulations.cover import CoverModel, reduce_cover
from markeropt.placement.assemble import assemble, assemble_columns, layout_markers
from markeropt.placement.options import DEFAULT_SOLVER, MILP_SOLVERS
from markeropt.placement.result import Placement
from markeropt.solvers.benders import branch_and_cut
from markeropt.solvers.greedy import MULTI_STARTS, greedy_swap, multi_start_swap, swap_search
from markeropt.solvers.highs import solve_cover_highs

__all__ = ["solve_milp", "layout_markers", "assemble_placement"]


def assemble_placement(sc, cand: Candidates, model: CoverModel, cols, M, **fields) -> Placement:
    """A Placement of the model columns ``cols``, re-evaluated independently (:mod:`.assemble`)."""
    return assemble_columns(sc, cand, model, cols, M, **fields)


def solve_model(model: CoverModel, M, start, *, solver, time_limit, threads, mip_rel_gap, progress, n_groups,
                 highs_options, faces=None, cut_pool=None):
    """Solve a covering model exactly (``n_groups``: the θ's of the engine's master, None for the
    engine's own default; ``cut_pool``: a :class:`~markeropt.solvers.cut_pool.CutPool`
    whose cuts branch-and-cut starts from and adds to): a :class:`~markeropt.solvers.outcome.SolveOutcome` in covered
    weight whose ``info`` is what the Placement's ``info`` gets (cuts, LP solves, root bound as coverage)."""
    if solver == "scip":
        # SCIP's tree, our group Benders cuts in its constraint handler (solvers/scip_bc.py)
        from markeropt.solvers.scip_bc import scip_branch_and_cut

        out = scip_branch_and_cut(model, M, start=start, time_limit=time_limit, threads=threads, mip_rel_gap=mip_rel_gap,
                                  progress=progress, n_groups=n_groups, faces=faces)
        return replace(out, info={**out.info, "root_bound": out.info["root_bound"] / model.total_weight})
    if solver == "branch-and-cut":
        # node LPs of C + G columns, solved by HiGHS; the tree and the Benders cuts are ours
        bc = branch_and_cut(model, M, start=start, time_limit=time_limit, mip_rel_gap=mip_rel_gap, progress=progress,
                            **({} if n_groups is None else {"n_groups": n_groups}), threads=threads, pool=cut_pool,
                            heuristic=lambda x: swap_search(model, np.argsort(-x)[:M], max_rounds=20))
        return replace(bc, info={"cuts": bc.info["cuts"], "lp_solves": bc.info["lp_solves"],
                                 "root_bound": bc.info["root_bound"] / model.total_weight,
                                 **({"pool_cuts": bc.info["pool_cuts"]} if cut_pool is not None else {})})
    # HiGHS's own branch-and-cut on the full (reduced) model, started from greedy + swap
    out = solve_cover_highs(model, M, start=start, time_limit=time_limit, threads=threads, mip_rel_gap=mip_rel_gap,
                            progress=progress, options=highs_options)
    if not len(out.columns):
        out = replace(out, columns=start, objective=model.covered_weight(start))
    return out


def solve_milp(sc, M, *, time_limit, threads, progress, mip_rel_gap=1e-6, solver=DEFAULT_SOLVER, highs_options=None,
                formulation="compact", n_groups=None, candidates="slots", polish=True, cut_pool=None, **opts):
    """The covering MILP (compact, literal or refined). Over the slots or the exact candidates the
    layout the MILP certifies is then polished along the walls (``polish=True``, default:
    :func:`~markeropt.candidates.exact.polish_layout`, never lowers coverage); ``bound`` stays the
    MILP's, over its candidates (``bound_scope`` "slots", unless they are continuous-exact), and
    ``gap`` and ``status`` are those of that problem (:func:`_polished`, docs/exact.md). ``cut_pool``
    (a :class:`~markeropt.solvers.cut_pool.CutPool`, branch-and-cut only): cuts shared by the solves of
    one model for several M, as the coverage curve does."""
    if formulation == "literal":
        opts.pop("seed", None)  # the literal model is solved deterministically
        from markeropt.placement.literal import solve_literal  # the paper's eqs. 2–13, linearised (big-M)

        return solve_literal(sc, M, time_limit=time_limit, threads=threads, progress=progress, mip_rel_gap=mip_rel_gap,
                             highs_options=highs_options, **opts)
    if formulation != "compact":
        raise SolverError(f"`formulation` must be 'compact' or 'literal', not {formulation!r}", key="formulation")
    if solver not in MILP_SOLVERS:
        raise SolverError(f"`solver` must be one of {', '.join(map(repr, MILP_SOLVERS))}, not {solver!r}", key="solver")
    if candidates not in ("slots", "exact", "refine"):
        raise SolverError(f"`candidates` must be 'slots', 'exact' or 'refine', not {candidates!r}", key="candidates")
    solve = functools.partial(solve_model, solver=solver, threads=threads, n_groups=n_groups, highs_options=highs_options)
    if candidates == "refine":  # a certified continuous gap by refining fattened slots (docs/exact.md)
        from markeropt.placement.refine import solve_refined

        return solve_refined(sc, M, solve_model=solve, time_limit=time_limit, mip_rel_gap=mip_rel_gap,
                             progress=progress, **opts)
    if polish is not True and polish is not False:
        raise SolverError(f"`polish` must be True or False, not {polish!r}", key="polish")
    t0 = time.perf_counter()
    cand = slot_candidates(sc) if candidates == "slots" else exact_candidates(sc)  # exact: docs/exact.md
    model = reduce_cover(cand)
    start = greedy_swap(model, M)
    greedy_cov = float(model.covered_weight(start) / model.total_weight)
    start = multi_start_swap(model, M, starts=MULTI_STARTS, start=start)  # seeded: deterministic
    info = {"model": dict(model.stats), "greedy_start": greedy_cov,
            "multi_start": float(model.covered_weight(start) / model.total_weight),
            "tolerance": mip_rel_gap, "solver": solver,
            "candidates": {"kind": cand.kind, "count": len(cand), "conflicts": len(cand.conflicts),
                           # exact over continuous positions only when no two candidates conflict (docs/exact.md)
                           "continuous_exact": cand.kind == "exact" and (M == 1 or not len(cand.conflicts))}}
    # what `bound` bounds: the continuous problem, or only layouts on these candidates
    info["guarantee"] = "continuous" if info["candidates"]["continuous_exact"] else cand.kind
    if time_limit is not None:  # the time already spent on visibility, reductions and the start counts
        time_limit = max(0.05, time_limit - (time.perf_counter() - t0))
    out = solve(model, M, start, time_limit=time_limit, mip_rel_gap=mip_rel_gap, progress=progress,
                faces=cand.face[model.columns],  # solver="scip": its window counts stay on one face
                cut_pool=cut_pool if solver == "branch-and-cut" else None)
    info.update(out.info)
    gap = max(0.0, (out.bound - out.objective) / max(out.objective, 1e-12))
    # the model and the independent evaluation must agree on the layout the solver returned
    res = assemble_columns(
        sc, cand, model, out.columns, M, claimed=out.objective,
        bound=min(1.0, out.bound / model.total_weight), gap=gap, status=out.status, method="milp",
        runtime_s=time.perf_counter() - t0, message=out.message, nodes=out.nodes, info=info,
    )
    return _polished(sc, res, t0) if polish else res


def _polished(sc, res: Placement, t0: float) -> Placement:
    """``res`` (the MILP's certified layout over its candidates) polished along the walls.

    The polished layout is re-evaluated independently and may only cover more (``agree="at_least"``).
    What is proven does not change: ``bound`` is the MILP's bound over its candidates. Its scope
    (``bound_scope``) says over what: "slots" (the slots or the exact candidates with conflicts) —
    then ``gap`` and ``status`` stay those of the candidate layout, the best proven over that scope,
    ``info["slot_coverage"]`` and ``info["slot_markers"]`` (the polished layout may exceed ``bound``: it
    is not on the slots) —
    or "continuous" (exact candidates that are continuous-exact) — then the bound covers the
    polished layout too and ``gap`` is taken to it.
    """
    t1 = time.perf_counter()
    markers = polish_layout(sc, res.markers)
    moved = sum(a.wall != b.wall or a.face != b.face or abs(a.offset_m - b.offset_m) > 1e-12
                for a, b in zip(res.markers, markers))
    info = dict(res.info)
    info.update({"slot_coverage": res.coverage, "slot_covered_weight": res.covered_weight,
                 "slot_markers": [m.to_dict() for m in res.markers],  # the layout the certificate is about
                 "polish": {"moved": int(moved), "time_s": round(time.perf_counter() - t1, 4)}})
    out = assemble(sc, markers, M=res.M, claimed=res.covered_weight, agree="at_least", bound=res.bound, gap=res.gap,
                   status=res.status, method=res.method, runtime_s=time.perf_counter() - t0, message=res.message,
                   nodes=res.nodes, info=info, guarantee=res.guarantee)
    if out.bound_scope == "continuous":  # the bound holds for every layout, the polished one included
        gap = max(0.0, (out.bound - out.coverage) / max(out.coverage, 1e-12))
        out = replace(out, gap=gap)
    return out
