"""Objectives beyond the paper's eq. 13, each certified: redundancy, weighted, lexicographic, fewest markers.

Reached through :func:`markeropt.solve_placement` (docs/objectives.md):

- ``min_views=q``: maximise the weight of the poses that see at least q markers;
- ``objective="weighted"``: maximise  coverage + λ·coverage_q  (λ = ``redundancy_weight``);
- ``objective="lexicographic"``: 1-coverage at its certified optimum C* first (certified within
  ``mip_rel_gap``), then coverage_q subject to 1-coverage ≥ stage 1's incumbent (minus 1e-9 of the
  total weight): with a gap tolerance > 0 that incumbent may lie below C* by up to the tolerance;
- ``target_coverage=t`` and no M: the fewest markers whose coverage (≥ q views) reaches t;
- must-cover ``[[zone]]``s: constraints of any of these, and of plain 1-coverage.

``min_views=q`` alone on a model that splits into independent parts (a floor) is solved part by part,
M shared exactly among the parts' q-coverage curves (:mod:`markeropt.solvers.decompose`; the parts'
solves as tasks on ``executor``): by default (``decompose=None``) after the one model had a quarter
of the time limit and did not certify it, at once with ``decompose=True``; ``decompose=False``
keeps one model.

Every result is a :class:`~markeropt.placement.result.Placement` whose ``coverage`` and ``bound`` are in the
units of the objective optimised (``objective`` says which) and whose layout was re-evaluated by
:func:`~markeropt.coverage.evaluate.evaluate_coverage`, independently of the model.
"""
from __future__ import annotations

import functools
import time

import numpy as np

from markeropt.candidates.exact import exact_candidates
from markeropt.candidates.candidates import slot_candidates
from markeropt.coverage.evaluate import evaluate_coverage
from markeropt.errors import SolverError
from markeropt.formulations.multicover import Floor, floor_weights, multicover_model, views_per_row
from markeropt.site.markers import resolve_markers
from markeropt.placement.assemble import assemble, assemble_empty, layout_markers
from markeropt.placement.milp import part_rows, solve_milp
from markeropt.placement.options import check_decompose, check_number, check_whole
from markeropt.placement.result import Placement
from markeropt.solvers.greedy import greedy, greedy_swap
from markeropt.solvers.decompose import better_of, solve_decomposed, weighted_parts, whole_first_budget
from markeropt.solvers.multicover import solve_multicover_highs
from markeropt.coverage.zones import must_cover_requirements, zone_report
from markeropt.site.site import site_of

__all__ = ["solve_objective", "OBJECTIVES", "LEXICOGRAPHIC_TOL"]

#: What ``solve_placement(objective=...)`` accepts.
OBJECTIVES = ("coverage", "weighted", "lexicographic")
#: Stage 2 of the lexicographic solve keeps 1-coverage ≥ C* − LEXICOGRAPHIC_TOL × total weight.
LEXICOGRAPHIC_TOL = 1e-9


def _check(min_views, objective, redundancy_weight, target_coverage, M):
    check_whole(min_views, "min_views", 1)
    if objective not in OBJECTIVES:
        raise SolverError(f"`objective` must be one of {', '.join(map(repr, OBJECTIVES))}, not {objective!r}", key="objective")
    if objective != "coverage" and min_views < 2:
        raise SolverError(f"objective={objective!r} combines 1-coverage with coverage by ≥ q markers: give min_views ≥ 2",
                          key="min_views")
    check_number(redundancy_weight, "redundancy_weight", numpy_ok=False)
    if target_coverage is not None:
        if isinstance(target_coverage, bool) or not isinstance(target_coverage, (int, float)) or not 0 < target_coverage <= 1:
            raise SolverError(f"`target_coverage` must be a share in (0, 1], not {target_coverage!r}", key="target_coverage")
        if M is not None:
            raise SolverError("give either M (maximise coverage) or target_coverage (fewest markers), not both", key="M")
        if objective != "coverage":
            raise SolverError(f"target_coverage finds the fewest markers; objective={objective!r} does not apply", key="objective")


def _infeasible(sc, M, message, t0, objective, info, status="infeasible", bound=None) -> Placement:
    """A result without a layout: none exists (``infeasible``), or a limit came before the first one."""
    return assemble_empty(sc, M or 0, status=status, method="milp", runtime_s=time.perf_counter() - t0,
                          message=message, bound=bound, info=info, objective=objective)


def _floors(sc, model, target=None, q=1):
    """Must-cover zones (and the target of the set-cover form) as floors over the model's rows."""
    floors = [Floor(r.min_views, floor_weights(model, r.weight), r.required - LEXICOGRAPHIC_TOL * float(r.weight.sum()),
                    f"{r.key} ({r.zone.name}): {100 * r.zone.min_coverage:g} % of its weight seeing ≥ {r.min_views}")
              for r in must_cover_requirements(sc)]
    if target is not None:
        total = model.total_weight
        floors.append(Floor(q, model.weight, target * total - LEXICOGRAPHIC_TOL * total,
                            f"target: {100 * target:g} % of the weight seeing ≥ {q}"))
    return tuple(floors)


def _unreachable(model, floors, M=None) -> str | None:
    """A floor that no layout can meet even with every candidate (rows seeing < q columns never count,
    and none does with M < q markers)."""
    size = np.diff(model.matrix().tocsr().indptr)
    for f in floors:
        best = float(f.weight[size >= f.q].sum()) if M is None or f.q <= M else 0.0
        if best < f.required:
            return f"{f.label} is out of reach: with a marker at every candidate it would be {best:g} < {f.required:g}"
    return None


def _meets(model, cols, floors) -> bool:
    views = views_per_row(model, cols)
    return all(float(f.weight[views >= f.q].sum()) >= f.required for f in floors)


def _columns_of(sc, cand, model, markers) -> np.ndarray:
    """Model columns of markers that sit on candidates (a stage-1 layout handed on as a start)."""
    face, offset = resolve_markers(sc, markers)
    index = {(int(f), round(float(o), 9)): i for i, (f, o) in enumerate(zip(cand.face, cand.offset))}
    col_of = {int(c): i for i, c in enumerate(model.columns)}
    cols = [col_of.get(index.get((int(f), round(float(o), 9)), -1)) for f, o in zip(face, offset)]
    return np.array([c for c in cols if c is not None], dtype=np.int64)


def _evaluate(sc, markers, q, objective, lam):
    """Coverage by views, and the objective's value (weight) of ``markers``, by the independent evaluation."""
    ev = evaluate_coverage(sc, markers, detail=True)
    w = site_of(sc).poses.weight
    total = ev.total_weight
    W = {k: float(w[ev.views >= k].sum()) for k in range(1, max(3, q) + 1)}
    value = W[1] + lam * W[q] if objective == "weighted" else W[q]
    return ev, W, value, total


def solve_objective(sc, M, *, min_views=1, objective="coverage", redundancy_weight=1.0, target_coverage=None,
                    time_limit=None, threads=None, progress=None, mip_rel_gap=1e-6, highs_options=None,
                    candidates="slots", solver="branch-and-cut", decompose=None, executor=None) -> Placement:
    """Solve one of the objectives of this module; see :func:`markeropt.solve_placement`."""
    _check(min_views, objective, redundancy_weight, target_coverage, M)
    check_decompose(decompose)
    if candidates not in ("slots", "exact"):
        raise SolverError(f"`candidates` must be 'slots' or 'exact' here, not {candidates!r} ('refine' certifies plain "
                          "1-coverage only: no min_views, objective, target_coverage or must-cover zones)",
                          key="candidates")
    if solver not in ("branch-and-cut", "highs"):
        raise SolverError(f"`solver` must be 'branch-and-cut' or 'highs', not {solver!r}", key="solver")
    t0 = time.perf_counter()
    deadline = None if time_limit is None else t0 + time_limit
    q, lam = int(min_views), float(redundancy_weight)

    def remaining(share=1.0):
        return None if deadline is None else max(0.05, share * (deadline - time.perf_counter()))

    levels = {q} | ({1} if objective != "coverage" else set()) | {r.min_views for r in must_cover_requirements(sc)}
    if candidates == "exact" and max(levels) > 1:
        # the arrangement keeps one point per maximal cell, by domination (docs/exact.md): a pose that
        # needs two markers may need two in one cell, or a dominated one beside a maximal one
        raise SolverError("candidates='exact' is exact for coverage by one marker only; with min_views ≥ 2 "
                          "(or a must-cover zone's min_views ≥ 2) use the slots", key="candidates")
    # exact: the maximal open cells at robust points, so every layout holds where it is written
    cand = slot_candidates(sc) if candidates == "slots" else exact_candidates(sc, robust=True)
    model = multicover_model(cand, levels)
    if target_coverage is not None:
        return _min_markers(sc, cand, model, q, float(target_coverage), t0, remaining, threads, progress, highs_options)
    name = {"coverage": "coverage" if q == 1 else f"coverage>={q}", "weighted": "weighted",
            "lexicographic": "lexicographic"}[objective]
    describe = {"coverage": f"weight share of the poses seeing ≥ {q} marker{'s' * (q > 1)}",
                "weighted": f"(coverage + {lam:g}·coverage≥{q}) / (1 + {lam:g})",
                "lexicographic": f"coverage≥{q} among the layouts of optimal 1-coverage"}[objective]
    info = {"objective": describe, "min_views": q, "model": dict(model.stats), "tolerance": mip_rel_gap,
            "candidates": {"kind": cand.kind, "count": len(cand), "conflicts": len(cand.conflicts)},
            "guarantee": cand.kind}  # layouts on these candidates (docs/objectives.md)
    floors = _floors(sc, model)
    why = _unreachable(model, floors, M)
    if why:
        return _infeasible(sc, M, why + _fewest_note(model, floors, q, remaining, threads, highs_options, info), t0, name, info)
    start = _start(model, M, q, {q: 1.0} if objective != "weighted" else {1: 1.0, q: lam}, floors)
    message, status_cap = "", None
    if objective == "lexicographic":
        stage1, s1_cols = _stage_one(sc, cand, model, M, floors, start, remaining, threads, progress, mip_rel_gap,
                                     highs_options, candidates, solver)
        if stage1["status"] == "infeasible":
            return _infeasible(sc, M, stage1["message"], t0, name, info | {"stage1": stage1})
        info["stage1"] = stage1
        floors += (Floor(1, model.weight, stage1["covered_weight"] - LEXICOGRAPHIC_TOL * model.total_weight,
                         "lexicographic stage 1: 1-coverage at its optimum"),)
        start = s1_cols
        if stage1["status"] != "optimal":
            status_cap = stage1["status"]
            message = (f"stage 1 NOT certified ({stage1['status']}): 1-coverage ≥ its best layout found "
                       f"({100 * stage1['coverage']:.3f} %, bound {100 * stage1['bound']:.3f} %) was imposed instead of C*; ")
        obj = {q: 1.0}
    else:
        obj = {q: 1.0} if objective == "coverage" else {1: 1.0, q: lam}
    parts = weighted_parts(model) if objective == "coverage" and not floors and decompose is not False else []
    split = len(parts) >= 2 or (decompose is True and len(parts) >= 1)
    whole = None
    if not split or decompose is None:  # one model; by default first, for a while, on a floor
        limit = remaining() if not split else whole_first_budget(remaining())
        whole = solve_multicover_highs(model, objective=obj, M=M, floors=floors, start=start, time_limit=limit,
                                       threads=threads, mip_rel_gap=mip_rel_gap, progress=progress, options=highs_options)
        if split:
            info["whole_first"] = {"status": whole.status, "parts": len(parts)}
            split = whole.status not in ("optimal", "interrupted", "infeasible")
    if split:  # independent parts: M shared exactly among their curves
        engine = functools.partial(_multicover_part, q, threads, highs_options)
        out = solve_decomposed(model, M, engine, time_limit=remaining(), mip_rel_gap=mip_rel_gap, executor=executor,
                               progress=progress, parts=parts, q=q)
        info["decomposition"] = {**out.info, "parts": part_rows(sc, cand, parts, out.info["parts"])}
        if whole is not None:
            out = better_of(out, whole, out.objective)
    else:
        out = whole
    if out.status == "infeasible":
        return _infeasible(sc, M, f"no layout of {M} markers meets the constraints ({'; '.join(f.label for f in floors)}): "
                                  f"{out.message}" + _fewest_note(model, floors, q, remaining, threads, highs_options, info),
                           t0, name, info)
    norm = model.total_weight * (1.0 + lam if objective == "weighted" else 1.0)
    cols = out.columns if len(out.columns) else (start if start is not None else np.zeros(0, dtype=np.int64))
    if not len(cols):
        return _no_layout(sc, M, out, t0, name, info, min(1.0, out.bound / norm))
    markers = layout_markers(sc, cand, model, cols, M)
    ev, W, value, total = _evaluate(sc, markers, q, objective, lam)
    coverage = value / norm
    bound = min(1.0, max(out.bound / norm, coverage))
    status = status_cap or out.status
    _check_zones(sc, ev, status)
    info.update(coverage_by_views={k: v / total for k, v in W.items()}, zones=zone_report(sc, ev.views))
    # the model's value must not exceed the independent evaluation's
    return assemble(sc, markers, M=M, evaluation=ev, value=value, norm=norm,
                    claimed=out.objective if len(out.columns) else 0.0, agree="at_least", bound=bound,
                    gap=max(0.0, (bound - coverage) / max(coverage, 1e-12)), status=status, method="milp",
                    runtime_s=time.perf_counter() - t0, message=message + out.message, nodes=out.nodes, info=info,
                    objective=name)


def _multicover_part(q, threads, highs_options, model, m, start, *, time_limit, mip_rel_gap, progress, faces):
    """One part of a floor at m markers, maximising its weight seeing ≥ q (the engine of
    :func:`~markeropt.solvers.decompose.solve_decomposed`; module level, so that it pickles)."""
    return solve_multicover_highs(model, objective={q: 1.0}, M=m, start=start, time_limit=time_limit, threads=threads,
                                  mip_rel_gap=mip_rel_gap, progress=progress, options=highs_options)


def _fewest_note(model, floors, q, remaining, threads, highs_options, info) -> str:
    """When no layout of M markers meets the must-cover zones: the fewest markers that do (the
    set-cover form of :func:`_min_markers` on the zones' floors alone), for the message and
    ``info["fewest_markers"]`` (with ``info["fewest_markers_proven"]``)."""
    zones = tuple(floors)  # the callers' floors are the zones' (no target, no lexicographic stage)
    if not zones or _unreachable(model, zones):
        return ""
    out = solve_multicover_highs(model, objective=None, M=None, floors=zones, start=_greedy_prefix(model, zones, q),
                                 time_limit=remaining(), threads=threads, progress=None, options=highs_options)
    if not len(out.columns):
        return ""
    n, proven = len(out.columns), out.status == "optimal"
    info.update(fewest_markers=n, fewest_markers_proven=proven)
    lower = max(1, int(np.ceil(out.bound - 1e-6))) if np.isfinite(out.bound) else 1
    return (f"; the fewest markers that meet the zones: {n} (proven)" if proven else
            f"; {n} markers meet the zones (at least {lower} are needed; not proven fewest before the limit)")


def _no_layout(sc, M, out, t0, name, info, bound) -> Placement:
    """A limit stopped HiGHS before any layout meeting the constraints was found: its bound only."""
    return _infeasible(sc, M, f"no layout meeting the constraints found before the limit ({out.message})", t0, name,
                       info, status=out.status, bound=bound)


def _check_zones(sc, ev, status):
    if status != "infeasible":
        bad = [z for z in zone_report(sc, ev.views) if not z["satisfied"]]
        if bad:
            raise SolverError(f"internal error: the layout misses the must-cover zone(s) {bad}")


def _stage_one(sc, cand, model, M, floors, start, remaining, threads, progress, mip_rel_gap, highs_options, candidates,
               solver):
    """Lexicographic stage 1: maximise 1-coverage (with the zones' floors). Without floors the fast
    branch-and-Benders-cut of the base problem does it; with floors, HiGHS on this model."""
    total = model.total_weight
    if not floors and solver == "branch-and-cut":
        r = solve_milp(sc, M, time_limit=remaining(0.5), threads=threads, progress=progress, mip_rel_gap=mip_rel_gap,
                        candidates=candidates, polish=False)  # stage 2 needs the layout's columns
        return ({"coverage": r.coverage, "covered_weight": r.covered_weight, "bound": r.bound, "status": r.status,
                 "message": r.message}, _columns_of(sc, cand, model, r.markers))
    out = solve_multicover_highs(model, objective={1: 1.0}, M=M, floors=floors, start=start, time_limit=remaining(0.5),
                                 threads=threads, mip_rel_gap=mip_rel_gap, progress=progress, options=highs_options)
    if out.status == "infeasible" or not len(out.columns):
        status = "infeasible" if out.status == "infeasible" else out.status
        return {"status": status, "message": f"stage 1 (1-coverage): {out.message}", "coverage": 0.0,
                "covered_weight": 0.0, "bound": out.bound / total}, np.zeros(0, dtype=np.int64)
    cw = model.covered_weight(out.columns)
    return ({"coverage": cw / total, "covered_weight": cw, "bound": min(1.0, out.bound / total), "status": out.status,
             "message": out.message}, out.columns)


def _start(model, M, q, weights, floors):
    """The better of greedy + swap on 1-coverage and on q-coverage, for the objective Σ α_q W_q,
    if it meets the floors (else None: HiGHS starts from scratch)."""
    best, value = None, -1.0
    for level in sorted({1, q}):
        cols = greedy_swap(model, M, q=level)
        views = views_per_row(model, cols)
        v = sum(a * float(model.weight[views >= k].sum()) for k, a in weights.items())
        if v > value and _meets(model, cols, floors):
            best, value = cols, v
    return best


def _greedy_prefix(model, floors, q=1):
    """The shortest prefix of the greedy order that meets every floor (a start), or None."""
    order = greedy(model, model.n_cols, q=q)
    if not _meets(model, order, floors):
        return None
    lo, hi = 0, len(order)  # floors are monotone in the prefix length: bisect
    while lo < hi:
        mid = (lo + hi) // 2
        if _meets(model, order[:mid], floors):
            hi = mid
        else:
            lo = mid + 1
    return order[:lo]


def _min_markers(sc, cand, model, q, target, t0, remaining, threads, progress, highs_options) -> Placement:
    """Set-cover form: min Σ x  s.t.  weight seeing ≥ q markers ≥ target × total (and the zones)."""
    name = "min_markers"
    info = {"objective": f"fewest markers so that ≥ {100 * target:g} % of the weight sees ≥ {q} marker{'s' * (q > 1)}",
            "target_coverage": target, "min_views": q, "model": dict(model.stats),
            "candidates": {"kind": cand.kind, "count": len(cand), "conflicts": len(cand.conflicts)},
            "guarantee": cand.kind}
    floors = _floors(sc, model, target, q)
    why = _unreachable(model, floors)
    if why:
        return _infeasible(sc, None, why, t0, name, info)
    start = _greedy_prefix(model, floors, q)
    info["greedy_start"] = None if start is None else len(start)
    out = solve_multicover_highs(model, objective=None, M=None, floors=floors, start=start, time_limit=remaining(),
                                 threads=threads, progress=progress, options=highs_options)
    if out.status == "infeasible":
        return _infeasible(sc, None, f"no layout reaches {100 * target:g} % (≥ {q} views) with the constraints, even with "
                                     f"every candidate allowed by the min separation: {out.message}", t0, name, info)
    cols = out.columns if len(out.columns) else start
    lower = float(out.bound) if len(out.columns) else float(max(1, np.ceil(out.bound - 1e-6)) if np.isfinite(out.bound) else 1)
    if cols is None or not len(cols):
        return _no_layout(sc, None, out, t0, name, info, lower)
    n = len(cols)
    status = out.status if len(out.columns) else ("time_limit" if out.status == "optimal" else out.status)
    markers = layout_markers(sc, cand, model, cols, n)
    ev, W, value, total = _evaluate(sc, markers, q, "coverage", 0.0)
    if value < target * total - 2 * LEXICOGRAPHIC_TOL * total:
        raise SolverError(f"internal error: the layout of {n} markers covers {value / total} < target {target}")
    _check_zones(sc, ev, status)
    if status == "optimal":
        info["minimal"] = f"proven: no layout of {n - 1} markers reaches the target (MILP bound ⌈{out.bound:g}⌉ = {n})"
    info.update(markers_lower_bound=lower, coverage_by_views={k: v / total for k, v in W.items()},
                zones=zone_report(sc, ev.views))
    return assemble(sc, markers, M=n, evaluation=ev, value=value, norm=total, bound=lower, gap=(n - lower) / n,
                    status=status, method="milp", runtime_s=time.perf_counter() - t0, message=out.message,
                    nodes=out.nodes, info=info, objective=name)
