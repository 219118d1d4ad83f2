"""A proven continuous bound by fattened slots, refined adaptively (issue 8, part 2; docs/exact.md).

The continuous problem (eq. 13 over all positions o ∈ [m, W − m] of every mountable face, markers on
one face at least ``min_separation_m`` apart) is bounded from above by a covering MILP over
*stretches*: closed pieces [a, b] of the walls that together cover every placeable point. A pose
counts for a stretch when it sees *any* point of it (one of its seen intervals meets [a, b]), and two
stretches conflict only when *every* pair of their points is closer than the separation. Any
continuous layout maps to a feasible solution of that MILP — each marker to a stretch holding it,
markers sharing a stretch to one column — covering at least as much, so the MILP's proven bound is a
bound on the continuous optimum.

The lower bound is a real layout: in each stretch the UB solution chose, the point seeing the most
still-uncovered weight (the others kept apart), then :func:`~markeropt.candidates.exact.polish_layout`.
The loop splits the chosen stretches that carry the gap — those whose fattened weight exceeds what
their best single point sees — at endpoints of the seen intervals inside them (or at the middle when
there are none), and re-solves, until the gap is within tolerance: the lower/upper-bound loop of
AGSol for the art gallery problem (Tozoni, de Rezende & de Souza, ACM JEA 21 (2016) 1.2).
Splitting only ever lowers the MILP's optimum (each piece's poses are a subset of its stretch's),
and a stretch whose fattened set one point sees is exact.
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING, Callable

import numpy as np

from markeropt.candidates.exact import _best_point, _conflicts, _runs, polish_layout
from markeropt.candidates.candidates import Candidates, slot_candidates
from markeropt.coverage.evaluate import evaluate_coverage, marker_views
from markeropt.errors import SolverError
from markeropt.formulations.cover import reduce_cover
from markeropt.site.markers import marker_on_face
from markeropt.placement.assemble import assemble, evaluate_layout
from markeropt.placement.options import check_whole
from markeropt.placement.result import Placement
from markeropt.solvers.greedy import greedy_swap, multi_start_swap
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["slot_stretches", "fattened_candidates", "split_stretches", "solve_refined"]

#: At most POOL[0]·M + POOL[1] stretches are examined for splitting per round.
POOL = (6, 30)  # measured on room1, M = 2, 3: (2, 8) leaves 4× the gap in 40 s, (20, 100) worse again

#: Share of the time limit given to the slot MILP whose polished layout is the first lower bound.
SLOT_SHARE = 0.25

#: Stretches narrower than this (m) are not split further (well below the 1e-7 m of a T-junction's
#: hidden point, kernel.JUNCTION_M, whose two sides only a split can tell apart).
MIN_WIDTH_M = 1e-8


def slot_stretches(sc: "Scenario") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(face, start, end): each slot's stretch, half-way to its neighbours on the face, clipped to
    the placeable range [m, W − m] (the end slots sit on its ends). Sorted by (face, start)."""
    slots = site_of(sc).slots
    o = slots.offset
    mid = (o[1:] + o[:-1]) / 2.0
    same = slots.face[1:] == slots.face[:-1]
    start = np.r_[o[0:1], np.where(same, mid, o[1:])] if len(o) else o.copy()
    end = np.r_[np.where(same, mid, o[:-1]), o[-1:]] if len(o) else o.copy()
    return slots.face.copy(), start, end


def fattened_candidates(sc: "Scenario", face: np.ndarray, start: np.ndarray, end: np.ndarray) -> Candidates:
    """The stretches as covering candidates: a pose sees a stretch when it sees any point of it, and
    two conflict only when all their points are closer than the minimum separation (sound relaxation).
    ``offset`` holds each stretch's centre (only used to name it)."""
    return Candidates(
        face=face,
        offset=(start + end) / 2.0,
        runs=_runs(sc, face, start, end),
        weight=site_of(sc).poses.weight,
        conflicts=_conflicts(face, start, sc.markers.min_separation_m, until=end),
        kind="fattened",
    )


def split_stretches(sc: "Scenario", face, start, end, which, pieces: int = 2):
    """Split the stretches ``which`` into up to ``pieces`` pieces each, at quantiles of the seen
    intervals' endpoints strictly inside them (at the middle when there are none). Sorted output."""
    iv = site_of(sc).visibility
    key_f = np.r_[iv.face, iv.face]
    key_v = np.r_[iv.lo, iv.hi]
    order = np.lexsort((key_v, key_f))
    key_f, key_v = key_f[order], key_v[order]
    span = float(np.abs(key_v).max() + 1.0) if len(key_v) else 1.0
    key = key_f * 4 * span + key_v  # one sorted key over (face, value)
    which = np.asarray(which, dtype=np.int64)
    new_f, new_a, new_b = [], [], []
    for s in which:
        f, a, b = int(face[s]), float(start[s]), float(end[s])
        i, j = np.searchsorted(key, [f * 4 * span + a + 1e-9, f * 4 * span + b - 1e-9], side="left")
        inner = np.unique(key_v[i:j])
        if len(inner):
            cuts = inner[np.unique(np.round(np.linspace(0, len(inner) - 1, pieces + 1)[1:-1]).astype(np.int64))]
        else:
            cuts = np.array([(a + b) / 2.0])
        pts = np.r_[a, cuts, b]
        new_f.append(np.full(len(pts) - 1, f))
        new_a.append(pts[:-1])
        new_b.append(pts[1:])
    keep = np.ones(len(face), dtype=bool)
    keep[which] = False
    face = np.r_[face[keep], *new_f].astype(np.int64)
    start = np.r_[start[keep], *new_a]
    end = np.r_[end[keep], *new_b]
    order = np.lexsort((end, start, face))
    return face[order], start[order], end[order]


def _realise(sc: "Scenario", face, start, end, chosen, M: int) -> list[tuple[int, float]]:
    """A real layout from chosen stretches: in each (most fattened weight first) the point seeing the
    most uncovered weight, apart from the markers already placed; topped up to M anywhere; polished."""
    covered = np.zeros(len(site_of(sc).poses.weight), dtype=bool)
    layout: list[tuple[int, float]] = []

    def place(f, within):
        return _best_point(sc, f, ~covered, np.array([o for g, o in layout if g == f]), within)

    for s in chosen:
        x, _ = place(int(face[s]), (float(start[s]), float(end[s])))
        if np.isfinite(x):
            layout.append((int(face[s]), x))
            covered |= marker_views(sc, [layout[-1]]) > 0
    return _complete(sc, layout, M)


def _complete(sc: "Scenario", layout: list, M: int) -> list[tuple[int, float]]:
    """``layout`` topped up to M markers (each at the best point anywhere, apart from the others), polished."""
    layout = list(layout)
    covered = marker_views(sc, layout) > 0 if layout else np.zeros(len(site_of(sc).poses.weight), dtype=bool)

    def place(f):
        return _best_point(sc, f, ~covered, np.array([o for g, o in layout if g == f]))

    faces = np.unique(site_of(sc).slots.face)
    while len(layout) < M:  # a chosen stretch left empty (separation), or a reduced model's gap
        best = max(((place(int(f)), int(f)) for f in faces), key=lambda t: t[0][1])
        (x, _), f = best
        if not np.isfinite(x):
            break
        layout.append((f, x))
        covered |= marker_views(sc, [layout[-1]]) > 0
    polished = polish_layout(sc, layout)
    return [(site_of(sc).faces.index(m.wall, m.face), m.offset_m) for m in polished]


def _start(model, M: int, face, start, end, layout) -> np.ndarray:
    """The better of greedy + swap and the stretches holding the best layout so far (feasible: its
    markers are apart, so their stretches do not conflict), as columns of ``model``."""
    cols = greedy_swap(model, M)
    if layout:
        f = np.array([g for g, _ in layout])
        o = np.array([x for _, x in layout])
        span = float(end.max()) + 1.0  # stretches are sorted by (face, start): one sorted key
        pos = np.searchsorted(face * span + start, f * span + o + 1e-12, side="right") - 1
        inside = (pos >= 0) & (face[np.maximum(pos, 0)] == f) & (end[np.maximum(pos, 0)] >= o - 1e-12)
        if not np.all(inside):  # a marker outside every stretch of its face: no start from this layout
            return cols
        remap = np.full(len(face), -1, dtype=np.int64)
        remap[model.columns] = np.arange(model.n_cols)
        mine = np.unique(remap[pos])
        if np.all(mine >= 0) and model.covered_weight(mine) > model.covered_weight(cols):
            cols = mine
    return cols


def _single_point_weight(sc: "Scenario", face, start, end, cols) -> np.ndarray:
    """Weight seen by the best single point of each stretch in ``cols``."""
    everyone = np.ones(len(site_of(sc).poses.weight), dtype=bool)
    empty = np.empty(0)
    return np.array([_best_point(sc, int(face[s]), everyone, empty, (float(start[s]), float(end[s])))[1]
                     for s in cols])


def solve_refined(sc: "Scenario", M: int, *, solve_model: Callable, time_limit=None, mip_rel_gap: float = 1e-6,
                  progress=None, refine_iterations: int = 50, pieces: int = 2, seed=None) -> Placement:
    """The best continuous layout found and a proven bound on the continuous optimum.

    ``solve_model(model, M, start, time_limit=, mip_rel_gap=, progress=, faces=)`` solves one covering
    MILP with the engine of ``solver`` (placement/milp.py: branch-and-cut, SCIP's tree or HiGHS;
    ``faces``, the face of each column, keeps SCIP's window counts on one face). Each round solves
    the fattened MILP over the current stretches (its proven bound is the continuous upper bound,
    the least over rounds is kept), realises its solution as a layout (the lower bound, the best over rounds is kept) and splits the
    chosen stretches that carry the gap. Stops when (bound − coverage)/coverage ≤ ``mip_rel_gap``
    (status "optimal", over the continuous problem), on the time limit ("time_limit") or after
    ``refine_iterations`` rounds or when no stretch can carry the gap ("node_limit").
    """
    check_whole(refine_iterations, "refine_iterations", 1, numpy_ok=False)
    t0 = time.perf_counter()
    total = float(site_of(sc).poses.weight.sum())
    layout, lb, slot_start = _slot_start(sc, M, solve_model, time_limit, mip_rel_gap, t0, total)
    face, start, end = slot_stretches(sc)
    ub = np.inf
    history, status, nodes, tight = [], "node_limit", 0, False
    tol = lambda: max(1e-9 * total, mip_rel_gap * max(lb, 0.0))  # noqa: E731  (the gap convention of Placement)
    for it in range(refine_iterations):
        cand = fattened_candidates(sc, face, start, end)
        model = reduce_cover(cand)
        left = None if time_limit is None else max(0.05, time_limit - (time.perf_counter() - t0))
        # the inner MILP need not be closed further than a fraction of the outer gap: its proven bound
        # is valid whatever its tolerance, and its solution only steers the splits
        inner_gap = mip_rel_gap if not np.isfinite(ub) or tight else max(mip_rel_gap,
                                                                         0.25 * (ub - lb) / max(lb, 1e-12))
        tight = False
        out = solve_model(model, M, _start(model, M, face, start, end, layout), time_limit=left,
                          mip_rel_gap=inner_gap, progress=None, faces=cand.face[model.columns])
        cols, objective, bound, inner, n = out.columns, out.objective, out.bound, out.status, out.nodes
        nodes += int(n or 0)
        ub = min(ub, float(bound))
        fat_all = cand.matrix().T @ site_of(sc).poses.weight  # fattened weight of each stretch
        chosen = model.columns[np.asarray(cols, dtype=np.int64)]
        chosen = chosen[np.argsort(-fat_all[chosen], kind="stable")]
        trial = _realise(sc, face, start, end, chosen, M)
        value = evaluate_coverage(sc, trial, detail=True).covered_weight
        if value > lb:
            lb, layout = value, trial
        carriers = _carriers(sc, M, face, start, end, chosen, fat_all, ub - lb, total)
        history.append({"round": it, "stretches": len(face), "conflicts": len(cand.conflicts),
                        "fattened_objective": objective / total, "bound": ub / total, "coverage": lb / total,
                        "milp_status": inner, "split": len(carriers), "time_s": round(time.perf_counter() - t0, 3)})
        if progress is not None:
            progress({"incumbent": lb, "bound": ub, "gap": (ub - lb) / max(lb, 1e-12), "nodes": nodes,
                      "time": time.perf_counter() - t0})
        if ub - lb <= tol():
            status = "optimal"
            break
        if time_limit is not None and time.perf_counter() - t0 >= time_limit:
            status = "time_limit"
            break
        if not len(carriers):
            # every chosen stretch is exact: what is left is the separation of their points or the
            # inner MILP's own gap; split chosen stretches close to another chosen one, if any
            near = _near_chosen(sc, face, start, end, chosen)
            if not near and inner_gap > mip_rel_gap:
                tight = True  # the inner MILP was left open by its loose tolerance: close it, same stretches
                continue
            if not near:
                status = "time_limit" if inner == "time_limit" else "node_limit"
                break
            carriers = np.asarray(near, dtype=np.int64)
        face, start, end = split_stretches(sc, face, start, end, carriers, pieces)
    return _refined_placement(sc, M, layout, lb, ub, total, status, nodes, history, len(face), slot_start,
                              mip_rel_gap, t0)


def _slot_start(sc, M, solve_model, time_limit, mip_rel_gap, t0, total):
    """The first lower bound: the slot MILP (a share of the time, from the multi-start swap layout of
    ``solve_placement``'s slot path), polished; also the first start.
    Returns (layout, its covered weight, info["slot_start"])."""
    slots = slot_candidates(sc)
    m0 = reduce_cover(slots)
    left = None if time_limit is None else SLOT_SHARE * time_limit
    # the start of the slot MILP (multi-start swap): never below the default path's layout
    first = solve_model(m0, M, multi_start_swap(m0, M), time_limit=left, mip_rel_gap=mip_rel_gap, progress=None,
                        faces=slots.face[m0.columns])
    cols0 = m0.columns[np.asarray(first.columns, dtype=np.int64)]
    layout = _complete(sc, [(int(slots.face[c]), float(slots.offset[c])) for c in cols0], M)
    lb = evaluate_coverage(sc, layout, detail=True).covered_weight
    return layout, lb, {"status": first.status, "coverage_polished": lb / total,
                        "time_s": round(time.perf_counter() - t0, 3)}


def _carriers(sc, M, face, start, end, chosen, fat_all, gap_weight, total) -> np.ndarray:
    """The stretches that carry the gap: among the chosen stretches, and those heavy enough to replace
    the lightest chosen one in a layout above the lower bound (heaviest first, at most POOL), the ones
    whose best point sees less than their fattened set."""
    wide = end - start > MIN_WIDTH_M
    heavy = np.flatnonzero(wide & (fat_all > (fat_all[chosen].min() if len(chosen) else 0.0) - gap_weight))
    pool = np.r_[chosen[wide[chosen]], heavy[np.argsort(-fat_all[heavy], kind="stable")]]
    pool = pool[np.sort(np.unique(pool, return_index=True)[1])][: POOL[0] * M + POOL[1]]
    point = _single_point_weight(sc, face, start, end, pool)
    return pool[fat_all[pool] > point + 1e-9 * total]


def _near_chosen(sc, face, start, end, chosen) -> list:
    """The wide chosen stretches closer than the minimum separation to another chosen one on their face."""
    sep = sc.markers.min_separation_m
    return [s for s in chosen if end[s] - start[s] > MIN_WIDTH_M and any(
        t != s and face[t] == face[s] and start[t] - end[s] < sep and start[s] - end[t] < sep for t in chosen)]


def _refined_placement(sc, M, layout, lb, ub, total, status, nodes, history, n_stretches, slot_start, mip_rel_gap,
                       t0) -> Placement:
    """The best layout and the least continuous bound as a Placement (re-evaluated independently)."""
    markers = tuple(marker_on_face(sc, f, o) for f, o in layout)
    ev = evaluate_layout(sc, markers)
    if ub < ev.covered_weight - 1e-6 * max(1.0, total):
        raise SolverError(f"internal error: the continuous bound {ub} is below a real layout's {ev.covered_weight}")
    ub = max(ub, ev.covered_weight)  # within the tolerance of the inner MILP
    gap = max(0.0, (ub - ev.covered_weight) / max(ev.covered_weight, 1e-12))
    return assemble(
        sc, markers, M=M, evaluation=ev, claimed=lb, bound=min(1.0, ub / total), gap=gap, status=status,
        method="milp", runtime_s=time.perf_counter() - t0,
        message=(f"continuous bound from {len(history)} rounds of fattened slots, {n_stretches} stretches; "
                 f"gap {100 * gap:.4f} %"),
        nodes=nodes,
        info={"guarantee": "continuous", "tolerance": mip_rel_gap, "slot_start": slot_start, "rounds": history,
              "candidates": {"kind": "refine", "count": n_stretches, "slots": len(site_of(sc).slots)}},
    )
