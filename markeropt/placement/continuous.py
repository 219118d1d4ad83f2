"""The bound over continuous wall positions for the layout the default path prints (docs/exact.md).

The slot MILP certifies the best layout on the slots; the polish then moves its markers off the slots
(:func:`~markeropt.candidates.exact.polish_layout`), so the slot bound no longer covers what is
printed. This module proves a bound over *every* layout of M markers at continuous positions
(paper eq. 3's λ), by the route of docs/exact.md, "The continuous bound":

1. the maximal cells of the seen-interval arrangement (:func:`~markeropt.candidates.exact.maximal_cells`,
   under the scenario's marker model) as columns, **the separation relaxed** — every continuous
   layout moves marker by marker into maximal cells without losing a pose, so the covering MILP over
   the cells without conflicts bounds the continuous problem (the layout printed keeps the
   separation; the relaxation only bounds);
2. the LP relaxation of that MILP by HiGHS's interior point method (prefix form), its duals u as
   multipliers, and the Lagrangian bound D(u) (:mod:`markeropt.solvers.lagrangian`), valid for any u;
3. reduced-cost fixing: the columns that cannot beat the printed layout are dropped (their best
   layout is bounded by D_c(u));
4. the engine (SCIP's tree with the group Benders cuts by default) on the columns left; its proven
   bound, or the largest D_c(u) of a dropped column if that is higher, is a continuous bound, and so
   is D(u): the lesser of the two is kept.

A better layout the engine finds on the cells is realised at robust points (on the millimetre grid,
inside the cell, docs/marker_model.md) and polished; it is kept only when it keeps the separation and
covers more.
"""
from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from markeropt.candidates.candidates import Candidates
from markeropt.candidates.exact import _best_point, cell_candidates, maximal_cells, polish_layout, robust_points
from markeropt.coverage.evaluate import evaluate_coverage
from markeropt.formulations.cover import CoverModel, reduce_cover, restrict_columns
from markeropt.formulations.split import wall_blocks
from markeropt.site.site import site_of
from markeropt.solvers.benders import integral_weights, integrality_margin
from markeropt.solvers.decompose import better_of, solve_decomposed, weighted_parts, whole_first_budget
from markeropt.solvers.greedy import greedy_swap
from markeropt.solvers.lagrangian import column_bounds, lagrangian_bound, lp_duals
from markeropt.solvers.outcome import SolveOutcome

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["ContinuousBound", "continuous_bound", "relaxed_cells", "cell_route", "part_route"]

#: SCIP's window counts on the cells: of 8 cells, and one per wall segment (a face count) branched on
#: first. On room 1 M = 6's 5,474 fixed cells, 60 s of SCIP close 75 % of the gap between the LP
#: and the best layout with face counts and none without (benchmarks/continuous_relaxations.json).
CELL_WINDOWS = (8, 1_000_000)

#: Seconds the engine needs at least to be worth starting; with less left, D(u) is the bound.
ENGINE_MIN_S = 1.0
#: A part of more cells than this is split for its bound (:mod:`markeropt.formulations.split`; a
#: shipped room has 6,000–10,000 cells and is bounded whole).
SPLIT_CELLS = 20_000

#: Half the window (m) in which a degenerate cell (a single point, a knife edge) is realised robustly.
REALISE_WINDOW_M = 0.05


@dataclass(frozen=True)
class ContinuousBound:
    """What :func:`continuous_bound` proves and finds, in covered weight.

    ``bound`` ≥ the covered weight of every continuous layout of M markers; ``markers`` the best
    layout known (the one given, or a better one found on the cells) and ``covered`` its weight;
    ``status`` "optimal" when the bound is within the tolerance of ``covered``, else the engine's
    ("time_limit", "interrupted", "node_limit"); ``info`` the route's figures."""

    bound: float
    covered: float
    markers: tuple
    status: str
    nodes: int = 0
    info: dict = field(default_factory=dict)


def relaxed_cells(sc: "Scenario") -> tuple[Candidates, np.ndarray, np.ndarray]:
    """The maximal cells as covering columns with the separation relaxed (no conflicts), kind
    "cells", and each cell's [start, end]: the MILP over them is an upper bound on the continuous
    problem (module docstring, step 1)."""
    face, start, end = maximal_cells(sc)
    return cell_candidates(sc, face, (start + end) / 2.0, kind="cells", separated=False), start, end


def _proven(bound: float, covered: float, W: float, integral: bool, mip_rel_gap: float) -> bool:
    """Is ``covered`` optimal within the tolerance given ``bound``? (The convention of the engines:
    an integral proof ⌊bound + margin⌋ ≤ covered, or the relative gap.)"""
    if integral and np.floor(bound + integrality_margin(W)) <= np.round(covered):
        return True
    return bound <= covered + max(1e-9 * max(1.0, W), mip_rel_gap * covered)


def _proven_bound(bound: float, covered: float, W: float, integral: bool) -> float:
    """The bound to report once ``covered`` is proven optimal within the tolerance: with integral
    weights and an integral proof, ⌊bound + margin⌋ (= ``covered``: every layout covers a whole
    number); else ``bound`` itself — a relative-gap proof does not lower it."""
    if integral and np.floor(bound + integrality_margin(W)) <= np.round(covered):
        return covered
    return max(bound, covered)


def _realise(sc: "Scenario", face: np.ndarray, start: np.ndarray, end: np.ndarray,
             cols: np.ndarray) -> list[tuple[int, float]] | None:
    """The chosen cells [start, end] of ``face`` as a layout at robust points, or None when their
    points cannot keep the separation: each at its robust point (on the millimetre grid, inside the
    cell), or a cell without one at the best robust point near it."""
    layout: list[tuple[int, float]] = []
    everyone = np.ones(len(site_of(sc).poses), dtype=bool)
    for c in cols:
        f, a, b = int(face[c]), float(start[c]), float(end[c])
        others = np.array([o for g, o in layout if g == f])
        x, ok = robust_points(np.array([a]), np.array([b]))
        x = float(x[0])
        if not ok[0]:  # no robust point inside: the best robust point near the cell
            x, _ = _best_point(sc, f, everyone, others, (a - REALISE_WINDOW_M, b + REALISE_WINDOW_M))
        if not np.isfinite(x) or (len(others) and np.min(np.abs(others - x)) < sc.markers.min_separation_m - 1e-9):
            return None
        layout.append((f, x))
    return layout


def cell_route(model: CoverModel, M: int, covered: float, *, solve_model: Callable, faces, time_limit: float | None,
               mip_rel_gap: float, threads: int | None = None, progress=None) -> SolveOutcome:
    """Steps 2–4 of the module docstring on the cell MILP ``model``, to beat a layout of ``covered``
    weight: a :class:`SolveOutcome` whose ``bound`` is proven over every layout of M columns,
    ``columns`` (model columns) and ``objective`` the best cell layout the engine found (None and
    ``covered`` when it did not run), ``info`` the route's figures in covered weight."""
    t0 = time.perf_counter()
    W = model.total_weight
    integral = integral_weights(model.weight)
    left = lambda: None if time_limit is None else max(0.05, time_limit - (time.perf_counter() - t0))  # noqa: E731
    u = lp_duals(model, M, time_limit=left(), threads=threads)
    D, g = lagrangian_bound(model, M, u)
    Dc = column_bounds(D, g, M)
    info: dict = {"lagrangian_bound": D, "lp_time_s": round(time.perf_counter() - t0, 3)}
    if _proven(D, covered, W, integral, mip_rel_gap):
        info["kept_columns"] = 0
        return SolveOutcome(objective=covered, bound=_proven_bound(D, covered, W, integral), status="optimal", info=info)
    # a column whose forced bound cannot beat the layout by a weight unit (or the gap) goes
    need = covered + 1.0 - integrality_margin(W) if integral else covered * (1.0 + mip_rel_gap)
    keep = Dc >= need
    dropped_bound = float(Dc[~keep].max()) if (~keep).any() else 0.0
    info["kept_columns"] = int(keep.sum())
    if (time_limit is not None and left() < ENGINE_MIN_S) or not keep.any():  # D(u), or no column can do better
        bound = max(min(D, dropped_bound) if not keep.any() else D, covered)
        status = "optimal" if _proven(bound, covered, W, integral, mip_rel_gap) else "time_limit"
        info["engine_status"] = "skipped"
        return SolveOutcome(objective=covered, bound=bound, status=status, info=info)
    sub = restrict_columns(model, keep)
    kept = np.flatnonzero(keep)
    # the start only steers the engine: its bound is what counts
    start = np.arange(sub.n_cols) if sub.n_cols < M else greedy_swap(sub, M)

    def report(p):  # the engine's figures as the layout's: its incumbent is the layout to beat
        ub = max(min(D, max(p["bound"], dropped_bound)), covered)
        progress({**p, "incumbent": covered, "bound": ub, "gap": (ub - covered) / max(covered, 1e-12),
                  "phase": "continuous"})

    out = solve_model(sub, min(M, max(1, sub.n_cols)), start, time_limit=left(), mip_rel_gap=mip_rel_gap,
                      progress=None if progress is None else report, faces=faces[kept], window=CELL_WINDOWS)
    # two valid bounds: the engine's over the kept columns (or a dropped column's D_c), and D(u)
    bound = max(min(D, max(float(out.bound), dropped_bound)), covered)
    info.update({"engine_status": out.status, "engine_bound": float(out.bound)})
    cols = kept[np.asarray(out.columns, dtype=np.int64)] if out.columns is not None else None
    return SolveOutcome(columns=cols, objective=float(out.objective), bound=bound, status=out.status,
                        nodes=out.nodes, info=info)


def part_route(model: CoverModel, M: int, start, *, time_limit, mip_rel_gap, progress=None, faces=None,
               solve_model: Callable, threads: int | None = None) -> SolveOutcome:
    """:func:`cell_route` as the engine of one part of a floor (:mod:`markeropt.solvers.decompose`):
    to beat ``start``, the part's best cell layout known."""
    covered = model.covered_weight(start) if len(start) else 0.0
    out = cell_route(model, M, covered, solve_model=solve_model, faces=faces, time_limit=time_limit,
                     mip_rel_gap=mip_rel_gap, threads=threads)
    if out.columns is None or out.objective < covered:
        return SolveOutcome(columns=np.asarray(start, dtype=np.int64), objective=covered, bound=out.bound,
                            status=out.status, nodes=out.nodes, info=out.info)
    return out


def continuous_bound(sc: "Scenario", M: int, markers, *, solve_model: Callable, time_limit: float | None,
                     mip_rel_gap: float, threads: int | None = None, progress=None, executor=None,
                     decompose: bool | None = None) -> ContinuousBound:
    """A proven bound over every continuous layout of M markers, and the best layout known (module
    docstring). ``markers``: the layout to beat (the polished slot optimum); ``solve_model``: the
    engine, as :func:`markeropt.placement.milp.solve_model` bound to its solver. When the cells
    split into independent parts (a floor), each part is bounded by the same route and M shared
    among them exactly (:mod:`markeropt.solvers.decompose`), the parts as tasks on ``executor``
    (``decompose=False``: the whole model at once; None, the default: the whole model first for a
    short budget, the parts only if it is not proven by then; True: the parts at once)."""
    t0 = time.perf_counter()
    markers = tuple(markers)
    total = float(site_of(sc).poses.weight.sum())
    covered = evaluate_coverage(sc, markers, detail=True).covered_weight
    cand, cell_start, cell_end = relaxed_cells(sc)
    model = reduce_cover(cand, dominance=False)  # no dominance on cells: costly, and finds nothing
    W = model.total_weight
    integral = integral_weights(model.weight)
    left = lambda: None if time_limit is None else max(0.05, time_limit - (time.perf_counter() - t0))  # noqa: E731
    info: dict = {"cells": len(cand)}
    if model.n_cols == 0:  # no pose sees any cell: nothing to cover
        info.update({"lagrangian_bound": covered / total, "lp_time_s": 0.0, "kept_columns": 0, "time_s": 0.0})
        return ContinuousBound(covered, covered, markers, "optimal", 0, info)
    faces = cand.face[model.columns]
    blocks = wall_blocks(faces, cand.offset[model.columns])
    parts = weighted_parts(model, SPLIT_CELLS, blocks) if decompose is not False else []
    split = len(parts) >= 2
    route = functools.partial(cell_route, model, M, covered, solve_model=solve_model, faces=faces, mip_rel_gap=mip_rel_gap,
                              threads=threads, progress=progress)
    out = None
    if split and decompose is None:  # the whole model first, briefly: an easy floor needs no parts
        t_w = time.perf_counter()
        out = route(time_limit=whole_first_budget(left()))
        info["whole_first"] = {"status": out.status, "time_s": round(time.perf_counter() - t_w, 3), "parts": len(parts)}
        split = out.status != "optimal"
    if split:
        engine = functools.partial(part_route, solve_model=solve_model, threads=threads)
        whole, out = out, solve_decomposed(model, M, engine, time_limit=left(), mip_rel_gap=mip_rel_gap, faces=faces,
                                           executor=executor, parts=parts, target=covered,
                                           progress=None if progress is None else functools.partial(_continuous_phase, progress, covered))
        if whole is not None:
            out = better_of(out, whole, covered)
        info["decomposition"] = {k: v for k, v in out.info.items() if k != "parts"}
        info["decomposition"]["parts"] = len(parts)
    else:
        out = out if out is not None else route(time_limit=left())
        info.update({k: (v / total if k in ("lagrangian_bound", "engine_bound") else v) for k, v in out.info.items()})
    bound = max(float(out.bound), covered)
    best = markers
    if out.columns is not None and out.objective > covered + 1e-9 * max(1.0, W):  # a better layout: realise it robustly
        layout = _realise(sc, cand.face, cell_start, cell_end, model.columns[np.asarray(out.columns, dtype=np.int64)])
        if layout is not None and len(layout) == M:
            trial = tuple(polish_layout(sc, layout))
            value = evaluate_coverage(sc, trial, detail=True).covered_weight
            if value > covered:
                best, covered = trial, value
                info["improved"] = True
    bound = max(bound, covered)  # valid for every layout: within the LP tolerance of the one just found
    if _proven(bound, covered, W, integral, mip_rel_gap):
        status, bound = "optimal", _proven_bound(bound, covered, W, integral)
    elif out.status in ("time_limit", "interrupted"):
        status = out.status
    else:  # the engine closed the cells, but their optimum needs a cell no printed layout can use
        status = "node_limit"
        info["unrealised"] = "the cell optimum needs a cell narrower than the printed millimetre" \
            if out.status == "optimal" else out.status
    info["time_s"] = round(time.perf_counter() - t0, 3)
    return ContinuousBound(bound, covered, best, status, int(out.nodes or 0), info)


def _continuous_phase(progress, covered: float, p: dict) -> None:
    """A floor's continuous progress: the bound of the parts' allocation against the printed layout."""
    ub = max(p["bound"], covered)
    progress({**p, "incumbent": covered, "bound": ub, "gap": (ub - covered) / max(covered, 1e-12), "phase": "continuous"})
