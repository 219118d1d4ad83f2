"""The covering MILP over candidates (paper eqs. 12–13): build, reduce, start, solve exactly, and
assemble the :class:`~markeropt.placement.result.Placement` — shared by :func:`markeropt.solve_placement`, the
objectives beyond eq. 13 (objectives.py) and the continuous bound (continuous.py)."""

from __future__ import annotations

import functools
import time
from dataclasses import replace

import numpy as np

from markeropt.candidates.exact import exact_candidates, polish_layout
from markeropt.candidates.candidates import Candidates, slot_candidates
from markeropt.errors import SolverError
from markeropt.formulations.cover import CoverModel, reduce_cover
from markeropt.formulations.split import SPLIT_COLS, wall_blocks
from markeropt.placement.assemble import assemble, assemble_columns, layout_markers
from markeropt.placement.continuous import continuous_bound
from markeropt.placement.options import DEFAULT_SOLVER, MILP_SOLVERS, check_decompose
from markeropt.placement.result import Placement
from markeropt.site.site import site_of
from markeropt.solvers.benders import branch_and_cut
from markeropt.solvers.decompose import better_of, solve_decomposed, weighted_parts, whole_first_budget
from markeropt.solvers.greedy import MULTI_STARTS, greedy_swap, multi_start_swap, swap_search
from markeropt.solvers.highs import solve_cover_highs

__all__ = ["solve_milp", "layout_markers", "assemble_placement", "part_rows", "SLOT_SHARE"]

#: Share of a time limit the slot MILP gets when its layout is polished; the continuous bound has the rest.
SLOT_SHARE = 0.5
#: Share of the slot MILP's time the multi-start swap search may take at most (on a room its starts
#: take under a second; on a floor of dozens of rooms they would take longer than the whole limit).
START_SHARE = 0.1


def assemble_placement(sc, cand: Candidates, model: CoverModel, cols, M, **fields) -> Placement:
    """A Placement of the model columns ``cols``, re-evaluated independently (:mod:`.assemble`)."""
    return assemble_columns(sc, cand, model, cols, M, **fields)


def solve_model(model: CoverModel, M, start, *, solver, time_limit, threads, mip_rel_gap, progress, n_groups,
                 highs_options, faces=None, cut_pool=None, window=None):
    """Solve a covering model exactly (``n_groups``: the θ's of the engine's master, None for the
    engine's own default; ``cut_pool``: a :class:`~markeropt.solvers.cut_pool.CutPool`
    whose cuts branch-and-cut starts from and adds to; ``window``: SCIP's window counts, None for its
    default — the other engines have none): a :class:`~markeropt.solvers.outcome.SolveOutcome` in covered
    weight whose ``info`` is what the Placement's ``info`` gets (cuts, LP solves, root bound as coverage)."""
    if solver == "scip":
        # SCIP's tree, our group Benders cuts in its constraint handler (solvers/scip_bc.py)
        from markeropt.solvers.scip_bc import scip_branch_and_cut

        out = scip_branch_and_cut(model, M, start=start, time_limit=time_limit, threads=threads, mip_rel_gap=mip_rel_gap,
                                  progress=progress, n_groups=n_groups, faces=faces,
                                  **({} if window is None else {"window": window}))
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
                formulation="compact", n_groups=None, candidates="slots", polish=True, cut_pool=None, decompose=None,
                executor=None, **opts):
    """The covering MILP (compact or literal). Over the slots or the exact candidates the layout the
    MILP certifies is then polished along the walls (``polish=True``, default:
    :func:`~markeropt.candidates.exact.polish_layout`, never lowers coverage, to robust points) and
    bounded over continuous positions (:mod:`markeropt.placement.continuous`): ``bound``, ``gap`` and
    ``status`` are over every continuous layout, and the slot certificate stays in ``info``
    (:func:`_polished`, docs/exact.md). With a time limit the slot MILP gets ``SLOT_SHARE`` of it.
    ``polish=False``: the MILP's layout on its candidates with its bound over them. ``cut_pool``
    (a :class:`~markeropt.solvers.cut_pool.CutPool`, branch-and-cut only): cuts shared by the solves of
    one model for several M, as the coverage curve does. ``decompose``: True, solve part by part and
    share M among the parts' curves exactly (:mod:`markeropt.solvers.decompose`), the parts' solves as
    tasks on ``executor``; False, the whole model; None (default), when the model splits into two or
    more parts some pose sees, the whole model first for a short budget
    (:func:`~markeropt.solvers.decompose.whole_first_budget`), then part by part if that did not
    certify it (``info["whole_first"]``)."""
    if formulation == "literal":
        opts.pop("seed", None)  # the literal model is solved deterministically
        from markeropt.placement.literal import solve_literal  # the paper's eqs. 2–13, linearised (big-M)

        return solve_literal(sc, M, time_limit=time_limit, threads=threads, progress=progress, mip_rel_gap=mip_rel_gap,
                             highs_options=highs_options, **opts)
    if formulation != "compact":
        raise SolverError(f"`formulation` must be 'compact' or 'literal', not {formulation!r}", key="formulation")
    if solver not in MILP_SOLVERS:
        raise SolverError(f"`solver` must be one of {', '.join(map(repr, MILP_SOLVERS))}, not {solver!r}", key="solver")
    if candidates == "refine":
        raise SolverError("candidates='refine' is gone: the default path (candidates='slots') now bounds the layout "
                          "it prints over continuous positions (docs/exact.md)", key="candidates")
    if candidates not in ("slots", "exact"):
        raise SolverError(f"`candidates` must be 'slots' or 'exact', not {candidates!r}", key="candidates")
    solve = functools.partial(solve_model, solver=solver, threads=threads, n_groups=n_groups, highs_options=highs_options)
    if polish is not True and polish is not False:
        raise SolverError(f"`polish` must be True or False, not {polish!r}", key="polish")
    t0 = time.perf_counter()
    full_limit = time_limit
    if polish and time_limit is not None:  # the rest goes to the continuous bound (_polished)
        time_limit = SLOT_SHARE * time_limit
    # exact: the maximal open cells at robust points, so the layout holds where it is written (docs/exact.md)
    cand = slot_candidates(sc) if candidates == "slots" else exact_candidates(sc, robust=True)
    if not len(cand):  # no open cell holds a robust point (every seen stretch is under a millimetre): the slots
        cand = slot_candidates(sc)
    model = reduce_cover(cand)
    check_decompose(decompose)
    faces = cand.face[model.columns]
    blocks = wall_blocks(faces, cand.offset[model.columns])
    parts = weighted_parts(model, SPLIT_COLS, blocks) if decompose is not False else []
    split = len(parts) >= 2 or (decompose is True and len(parts) >= 1)
    info = {"model": dict(model.stats)}
    if not split:  # one part: the whole model's start (a split model starts each part from its own)
        start = greedy_swap(model, M)
        info["greedy_start"] = float(model.covered_weight(start) / model.total_weight)
        # seeded, so deterministic — unless the time limit's share for the starts stops them first
        deadline = None if time_limit is None else t0 + START_SHARE * time_limit
        start = multi_start_swap(model, M, starts=MULTI_STARTS, start=start, deadline=deadline)
        info["multi_start"] = float(model.covered_weight(start) / model.total_weight)
    info.update({"tolerance": mip_rel_gap, "solver": solver,
            "candidates": {"kind": cand.kind, "count": len(cand), "conflicts": len(cand.conflicts)},
            # what the MILP's `bound` bounds: layouts on these candidates (the continuous bound is _polished's)
            "guarantee": cand.kind})
    if time_limit is not None:  # the time already spent on visibility, reductions and the start counts
        time_limit = max(0.05, time_limit - (time.perf_counter() - t0))
    slot_progress = progress
    if polish and progress is not None:  # the slot phase's figures are over the slots; the continuous phase's follow
        slot_progress = functools.partial(_phase, progress, cand.kind)
    whole = None
    if split and decompose is None:  # the whole model first, briefly: an easy floor needs no parts
        t_w = time.perf_counter()
        whole = solve(model, M, greedy_swap(model, M), time_limit=whole_first_budget(time_limit), mip_rel_gap=mip_rel_gap,
                      progress=slot_progress, faces=faces, cut_pool=cut_pool if solver == "branch-and-cut" else None)
        if whole.status in ("optimal", "interrupted"):
            split = False
        elif time_limit is not None:
            time_limit = max(0.05, time_limit - (time.perf_counter() - t_w))
        info["whole_first"] = {"status": whole.status, "time_s": round(time.perf_counter() - t_w, 3), "parts": len(parts)}
    if split:
        out = solve_decomposed(model, M, solve, time_limit=time_limit, mip_rel_gap=mip_rel_gap, faces=faces,
                               executor=executor, progress=slot_progress, parts=parts)
        if whole is not None:
            out = better_of(out, whole, out.objective)
        info["decomposition"] = {**out.info, "parts": part_rows(sc, cand, parts, out.info["parts"])}
        if "double_counted" in out.info:  # split parts: the weight counted in two of them, as a share
            info["decomposition"]["double_counted"] = out.info["double_counted"] / model.total_weight
    elif whole is not None:  # certified (or stopped) before the split
        out = whole
        info.update(out.info)
    else:
        out = solve(model, M, start, time_limit=time_limit, mip_rel_gap=mip_rel_gap, progress=slot_progress,
                    faces=faces,  # solver="scip": its window counts stay on one face
                    cut_pool=cut_pool if solver == "branch-and-cut" else None)
        info.update(out.info)
    gap = max(0.0, (out.bound - out.objective) / max(out.objective, 1e-12))
    # the model and the independent evaluation must agree on the layout the solver returned
    res = assemble_columns(
        sc, cand, model, out.columns, M, claimed=out.objective,
        bound=min(1.0, out.bound / model.total_weight), gap=gap, status=out.status, method="milp",
        runtime_s=time.perf_counter() - t0, message=out.message, nodes=out.nodes, info=info,
    )
    if not polish:
        return res
    return _polished(sc, res, t0, solve=functools.partial(solve, cut_pool=None), time_limit=full_limit,
                     mip_rel_gap=mip_rel_gap, threads=threads, progress=progress, decompose=decompose, executor=executor)


def part_rows(sc, cand: Candidates, parts, rows) -> list[dict]:
    """Each part's row of ``info["decomposition"]["parts"]`` with the walls its candidates lie on,
    and its values as coverage of the whole scenario."""
    faces = site_of(sc).faces
    total = parts[0].model.total_weight if parts else 1.0
    out = []
    for p, r in zip(parts, rows):
        f = np.unique(cand.face[p.model.columns])
        # the part's middle on the plan (the median of its candidates: a long wall it shares stays out)
        xy = np.median(faces.point(cand.face[p.model.columns], cand.offset[p.model.columns]), axis=0)
        out.append({"walls": sorted({int(w) for w in faces.wall[f]}), "xy": [float(xy[0]), float(xy[1])],
                    "slots": r["columns"], "rows": r["rows"],
                    "weight": r["weight"] / total, "markers": r["markers"], "coverage": r["covered"] / total,
                    "bound": r["bound"] / total, "engine_runs": r["engine_runs"]})
    return out


def _phase(progress, phase: str, d: dict) -> None:
    progress({**d, "phase": phase})


def _polished(sc, res: Placement, t0: float, *, solve, time_limit, mip_rel_gap, threads, progress, decompose=None,
              executor=None) -> Placement:
    """``res`` (the MILP's certified layout over its candidates) polished along the walls, with a
    bound over continuous positions for the layout printed (:mod:`markeropt.placement.continuous`).

    One bound for the layout printed: ``bound`` is proven over every continuous layout, so it is ≥
    the coverage printed; ``gap`` is taken to that coverage, and ``status`` is "optimal" only when
    that gap is within ``mip_rel_gap``. The certificate of the slot phase stays in ``info``:
    ``slot_coverage``, ``slot_bound``, ``slot_status``, ``slot_gap`` and ``slot_markers``.

    A solve interrupted during the slot phase returns the slot layout with its slot bound, unpolished.
    """
    if res.status == "interrupted" or not res.markers:
        return res
    t1 = time.perf_counter()
    # the polish takes at most half of the time left; the continuous bound gets the rest
    deadline = None if time_limit is None else t1 + 0.5 * max(0.0, time_limit - (t1 - t0))
    markers = polish_layout(sc, res.markers, deadline=deadline)
    moved = sum(a.wall != b.wall or a.face != b.face or abs(a.offset_m - b.offset_m) > 1e-12
                for a, b in zip(res.markers, markers))
    polish = {"moved": int(moved), "time_s": round(time.perf_counter() - t1, 4),
              "stopped_by_time": bool(deadline is not None and time.perf_counter() >= deadline)}
    left = None if time_limit is None else max(0.05, time_limit - (time.perf_counter() - t0))
    try:
        cb = continuous_bound(sc, res.M, markers, solve_model=solve, time_limit=left, mip_rel_gap=mip_rel_gap,
                              threads=threads, progress=progress, decompose=decompose, executor=executor)
    except KeyboardInterrupt:  # Ctrl-C outside the engine (the LP, the polish): the slot certificate stands
        return replace(res, status="interrupted", runtime_s=time.perf_counter() - t0,
                       message=f"{res.message}; interrupted while bounding the polished layout: the slot layout "
                               f"and its slot bound ({res.status} over the slots)")
    total = res.total_weight
    info = dict(res.info)
    info.update({"slot_coverage": res.coverage, "slot_covered_weight": res.covered_weight, "slot_bound": res.bound,
                 "slot_gap": res.gap, "slot_status": res.status,
                 "slot_markers": [m.to_dict() for m in res.markers],  # the layout the slot certificate is about
                 "polish": polish, "continuous": {**cb.info, "status": cb.status, "nodes": cb.nodes},
                 "guarantee": "continuous"})
    bound = min(1.0, cb.bound / total)
    gap = max(0.0, (cb.bound - cb.covered) / max(cb.covered, 1e-12))
    slot = ("slots certified" if res.status == "optimal" else f"slots {res.status} at {100 * (res.gap or 0):.4f} %")
    message = f"{res.message}; {slot}; continuous bound over {cb.info['cells']} cells: gap {100 * gap:.4f} %"
    return assemble(sc, cb.markers, M=res.M, claimed=cb.covered, bound=bound, gap=gap, status=cb.status,
                    method=res.method, runtime_s=time.perf_counter() - t0, message=message,
                    nodes=(res.nodes or 0) + cb.nodes, info=info, guarantee="continuous")
