"""Exact candidates over continuous wall positions: the maximal cells of the interval arrangement.

On a face, each pose sees a union of closed intervals of offsets (the exact kernel of
:mod:`markeropt.site.visibility`). Clipped to the placeable range [m, W − m], their endpoints cut the
face into cells — each endpoint (a degenerate cell) and each open stretch between consecutive
endpoints — and every point of a cell is seen by the same pose set S. Only the *maximal* sets
matter for eq. 13: a marker whose set is contained in another cell's set can move there without
losing coverage. The argument (docs/exact.md):

* an open cell's set is contained in both its endpoints' sets (closed intervals contain their ends),
  so only endpoints are needed;
* intervals are convex, so S(e_i) ⊆ S(e_j) for some j > i implies S(e_i) ⊆ S(e_{i+1}); domination
  is a local check. Moving right from e_{i-1} to e_i removes the intervals ending at e_{i-1} and adds
  those starting at e_i; so S(e_i) ⊆ S(e_{i+1}) iff no interval ends at e_i, and S(e_i) ⊆ S(e_{i-1})
  iff none starts at e_i;
* the maximal sets are therefore the constant stretches [e_l, e_i] that begin where an interval
  starts (with no interval ending in between) and end where one ends: kept once each, represented
  by the centre of the stretch.

:func:`polish_layout` moves the markers of any layout one at a time to their best point of any face,
computed exactly from the same intervals, never lowering coverage. A moved marker goes to a robust
point: on the millimetre grid the kit prints, inside an open cell, never on the end of a seen interval.
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING, Iterable

import numpy as np

from markeropt.candidates.candidates import Candidates
from markeropt.coverage.evaluate import SlotRuns, evaluate_coverage, marker_views
from markeropt.model.geometry import TOL
from markeropt.site.markers import Marker, marker_on_face, resolve_markers
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["maximal_cells", "robust_cells", "exact_candidates", "cell_candidates", "polish_layout", "robust_layout", "robust_points", "PRINT_STEP_M", "INSIDE_M"]

#: A moved marker goes to a point of this grid along its face (m): the millimetre the kit prints, so
#: the position written is the position printed, exactly.
PRINT_STEP_M = 0.001

#: ... at least this far (m) inside its open cell: never on the end of a seen interval (a knife edge).
INSIDE_M = 1e-4


def robust_points(c0: np.ndarray, c1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For open cells (c0, c1): the point of the :data:`PRINT_STEP_M` grid nearest each cell's middle
    that lies at least :data:`INSIDE_M` inside it, and whether the cell has one (docs/marker_model.md)."""
    step = PRINT_STEP_M
    first = np.ceil((c0 + INSIDE_M) / step - 1e-9) * step
    last = np.floor((c1 - INSIDE_M) / step + 1e-9) * step
    x = np.clip(np.round((c0 + c1) / 2.0 / step) * step, first, last)
    return np.round(x, 6), first <= last + 1e-12


def _clipped(sc: "Scenario"):
    """Seen intervals clipped to the placeable range [m, W − m] of their face (empty ones dropped)."""
    iv = site_of(sc).visibility
    m = sc.markers.edge_margin_m
    W = site_of(sc).faces.length[iv.face]
    lo = np.maximum(iv.lo, np.minimum(m, W / 2.0))  # W = 2m: the one placeable point W/2
    hi = np.minimum(iv.hi, np.maximum(W - m, W / 2.0))
    keep = lo <= hi
    return iv.pose[keep], iv.face[keep], lo[keep], hi[keep]


def _endpoints(sc: "Scenario") -> tuple[np.ndarray, ...]:
    """The distinct interval endpoints of every face, sorted by (face, value): (face, value, an
    interval starts there, an interval ends there) — clipped to the placeable range."""
    _, face, lo, hi = _clipped(sc)
    pf = np.concatenate([face, face])
    pv = np.concatenate([lo, hi])
    kind = np.concatenate([np.zeros(len(lo), bool), np.ones(len(hi), bool)])  # False: start, True: end
    order = np.lexsort((pv, pf))
    pf, pv, kind = pf[order], pv[order], kind[order]
    new = np.ones(len(pf), dtype=bool)
    new[1:] = (pf[1:] != pf[:-1]) | (pv[1:] != pv[:-1])
    pid = np.cumsum(new) - 1  # index of the distinct endpoint (face, value)
    has_start = np.zeros(int(new.sum()), dtype=bool)
    has_end = np.zeros(int(new.sum()), dtype=bool)
    has_start[pid[~kind]] = True
    has_end[pid[kind]] = True
    return pf[new], pv[new], has_start, has_end


def maximal_cells(sc: "Scenario") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The maximal constant stretches of every face: (face, start, end), sorted by (face, start).

    Every point of [start, end] is seen by the same pose set, and no point of the same face is seen
    by a strict superset of it (module docstring). Vectorised over all faces at once.
    """
    ef, ev, has_start, has_end = _endpoints(sc)
    if not len(ef):
        return np.empty(0, dtype=np.int64), np.empty(0), np.empty(0)
    idx = np.arange(len(ef))
    last_start = np.maximum.accumulate(np.where(has_start, idx, -1))  # latest start at or before i
    ends = np.maximum.accumulate(np.where(has_end, idx, -1))
    prev_end = np.concatenate([[-1], ends[:-1]])  # latest end strictly before i
    ok = has_end & (last_start >= 0) & (last_start > prev_end)
    ok &= ef[np.maximum(last_start, 0)] == ef  # the start lies on the same face
    i = np.flatnonzero(ok)
    return ef[i].astype(np.int64), ev[last_start[i]], ev[i]


def robust_cells(sc: "Scenario") -> tuple[np.ndarray, np.ndarray]:
    """The maximal *open* cells of every face that hold a robust point, as (face, point), sorted.

    An open cell (e_j, e_{j+1}) between consecutive distinct endpoints of one face is seen by the
    intervals with lo ≤ e_j and hi ≥ e_{j+1}; by the argument of the module docstring it is maximal
    among open cells iff an interval starts at e_j and one ends at e_{j+1}. Each is represented by
    its :func:`robust_points` point (the millimetre grid, inside the cell); a cell without one is
    left out — and with it the wider cells it dominates, so a robust point of such a neighbour can
    be missed here (the polish, which searches every cell, still finds it). Layouts on these points
    hold their coverage at the coordinates written.
    """
    ef, ev, has_start, has_end = _endpoints(sc)
    j = np.flatnonzero((ef[:-1] == ef[1:]) & has_start[:-1] & has_end[1:])
    x, ok = robust_points(ev[j], ev[j + 1])
    return ef[j][ok].astype(np.int64), x[ok]


def _runs(sc: "Scenario", face: np.ndarray, offset: np.ndarray, until: np.ndarray | None = None) -> SlotRuns:
    """Each seen interval as the run of candidates (sorted by face, offset) inside it, docs/reference/visibility.md tolerance.

    With ``until``: candidates are stretches [offset, until] (sorted, disjoint but for shared ends),
    and the run is of the stretches the interval meets (lo ≤ until and hi ≥ offset).
    """
    until = offset if until is None else until
    iv = site_of(sc).visibility
    ptr = np.searchsorted(face, np.arange(iv.n_faces + 1))
    first = np.zeros(len(iv), dtype=np.int64)
    stop = np.zeros(len(iv), dtype=np.int64)
    order = np.argsort(iv.face, kind="stable")
    bounds = np.searchsorted(iv.face[order], np.arange(iv.n_faces + 1))
    for f in range(iv.n_faces):  # one vectorised searchsorted per face, as coverage.slot_runs
        j = order[bounds[f] : bounds[f + 1]]
        first[j] = ptr[f] + np.searchsorted(until[ptr[f] : ptr[f + 1]], iv.lo[j] - TOL, side="left")
        stop[j] = ptr[f] + np.searchsorted(offset[ptr[f] : ptr[f + 1]], iv.hi[j] + TOL, side="right")
    keep = stop > first
    return SlotRuns(iv.pose[keep], first[keep], stop[keep], iv.n_poses, len(face))


def _conflicts(face: np.ndarray, offset: np.ndarray, sep: float, until: np.ndarray | None = None) -> np.ndarray:
    """Pairs (a, b), a < b, on one face closer than ``sep`` (inputs sorted by face, offset).

    With ``until`` (the ends of stretches [offset, until], sorted the same way): pairs whose points
    are *all* closer than ``sep``, i.e. until[b] − offset[a] < sep.
    """
    until = offset if until is None else until
    span = (float(until.max()) if len(until) else 0.0) + sep + 1.0
    key = face * span + offset  # one sorted key: a face's block never reaches the next face's
    end = np.searchsorted(face * span + until, key + sep - TOL, side="left")
    count = np.maximum(end - np.arange(len(face)) - 1, 0)
    a = np.repeat(np.arange(len(face)), count)
    b = a + 1 + (np.arange(len(a)) - np.repeat(np.cumsum(count) - count, count))
    return np.stack([a, b], axis=1).astype(np.int64).reshape(-1, 2)


def exact_candidates(sc: "Scenario", *, robust: bool = False) -> Candidates:
    """One candidate per maximal cell (its centre): the exact candidate set of the continuous problem.

    With no conflicts among the candidates (or ``min_separation_m = 0``), the covering MILP over
    them has the optimum of eq. 13 over all continuous positions: every continuous layout moves,
    marker by marker, into maximal cells without losing coverage, and distinct cells' centres are
    then never too close. With conflicts the MILP is still a valid lower bound (its layouts are
    feasible), see docs/exact.md. A maximal cell can be a single point (a knife edge), so these
    candidates bound; ``robust=True`` gives the candidates layouts are printed on instead — the
    maximal open cells at their robust points (:func:`robust_cells`), kind "robust cells", whose
    MILP is a lower bound on the continuous problem, never an upper one.
    """
    if robust:
        face, offset = robust_cells(sc)
        return cell_candidates(sc, face, offset, kind="robust cells")
    face, start, end = maximal_cells(sc)
    return cell_candidates(sc, face, (start + end) / 2.0)


def cell_candidates(sc: "Scenario", face: np.ndarray, offset: np.ndarray, *, kind: str = "exact",
                    separated: bool = True) -> Candidates:
    """Points of the arrangement (sorted by face, offset) as covering candidates: their runs and, when
    ``separated``, the pairs closer than ``min_separation_m`` (``separated=False``: none — the
    relaxation the continuous bound solves, docs/exact.md)."""
    none = np.empty((0, 2), dtype=np.int64)
    return Candidates(
        face=face,
        offset=offset,
        runs=_runs(sc, face, offset),
        weight=site_of(sc).poses.weight,
        conflicts=_conflicts(face, offset, sc.markers.min_separation_m) if separated else none,
        kind=kind,
    )


def _best_point(sc: "Scenario", f: int, free: np.ndarray, others: np.ndarray,
                within: tuple[float, float] | None = None) -> tuple[float, float]:
    """(offset, gain) of the point of face f (of the stretch ``within`` of it, if given) maximising
    the weight of ``free`` poses seen, at least ``sep`` from every offset in ``others``; (nan, -1)
    when no point is allowed."""
    iv = site_of(sc).visibility
    sel = (iv.face == f) & free[iv.pose]
    return _best_point_on(sc, f, iv.lo[sel], iv.hi[sel], site_of(sc).poses.weight[iv.pose[sel]], others, within)


def _best_point_on(sc: "Scenario", f: int, lo: np.ndarray, hi: np.ndarray, w: np.ndarray, others: np.ndarray,
                   within: tuple[float, float] | None = None) -> tuple[float, float]:
    """:func:`_best_point` given the seen intervals [lo, hi] of face f that count, with their weights.

    The point is a robust point (:func:`robust_points`) of the best open cell that has one — never
    the end of a seen interval, where a marker hung a hair away loses the poses that end counts."""
    m, sep = sc.markers.edge_margin_m, sc.markers.min_separation_m
    W = float(site_of(sc).faces.length[f])
    a, b = min(m, W / 2.0), max(W - m, W / 2.0)
    if within is not None:
        a, b = max(a, within[0]), min(b, within[1])
    if a > b + TOL:
        return float("nan"), -1.0
    if b - a < 2 * INSIDE_M:  # one placeable point (W = 2m): that point
        pts = np.array([(a + b) / 2.0])
    else:
        # the gain is constant on each open cell between consecutive interval ends, range ends and
        # separation limits: one robust point of each cell that has one is a candidate
        cuts = np.unique(np.clip(np.concatenate([lo, hi, [a, b], others - sep, others + sep]), a, b))
        pts, ok = robust_points(cuts[:-1], cuts[1:])
        pts = pts[ok]
    if len(others) and len(pts):
        pts = pts[np.all(np.abs(pts[:, None] - others[None, :]) >= sep - TOL, axis=1)]
    if not len(pts):
        return float("nan"), -1.0
    ol, oh = np.argsort(lo), np.argsort(hi)
    cl = np.concatenate([[0.0], np.cumsum(w[ol])])
    ch = np.concatenate([[0.0], np.cumsum(w[oh])])
    # Σ w over intervals with lo − TOL ≤ x minus those with hi + TOL < x (the docs/reference/visibility.md tolerance)
    gain = cl[np.searchsorted(lo[ol], pts + TOL, side="right")] - ch[np.searchsorted(hi[oh], pts - TOL, side="left")]
    k = int(np.argmax(gain))
    return float(pts[k]), float(gain[k])


def _relocation(sc: "Scenario", free: np.ndarray, face: np.ndarray, offset: np.ndarray, i: int,
                any_face: bool) -> tuple[int, float, float]:
    """(face, offset, gain) of the best point for marker i, the others fixed: on any face or on its own.

    The free poses' intervals are selected once and split by face; a face none of them reaches gains
    nothing, so besides the marker's own face only the faces they reach are searched.
    """
    iv, weight = site_of(sc).visibility, site_of(sc).poses.weight
    rest = np.arange(len(face)) != i
    own = int(face[i])
    sel = free[iv.pose] & ((iv.face == own) | any_face)
    fs, lo, hi, w = iv.face[sel], iv.lo[sel], iv.hi[sel], weight[iv.pose[sel]]
    order = np.argsort(fs, kind="stable")
    fs, lo, hi, w = fs[order], lo[order], hi[order], w[order]
    faces = np.unique(np.append(fs, own))
    starts, stops = np.searchsorted(fs, faces, side="left"), np.searchsorted(fs, faces, side="right")
    best = (own, float("nan"), -1.0)
    for f, a, b in zip(faces.tolist(), starts, stops):
        x, gain = _best_point_on(sc, f, lo[a:b], hi[a:b], w[a:b], offset[rest & (face == f)])
        if np.isfinite(x) and (gain > best[2] or (gain == best[2] and f == own)):
            best = (f, x, gain)
    return best


#: How far (m) :func:`robust_layout` looks for a robust point around a marker.
ROBUST_REACH_M = 0.002


def robust_layout(sc: "Scenario", markers: Iterable) -> list[Marker]:
    """``markers`` each moved to the best robust point within :data:`ROBUST_REACH_M` of it (the
    others fixed, the separation kept): the layout of a method that places markers anywhere
    (simulated annealing) written where it holds — on the millimetre grid, never on the end of a
    seen interval. A marker with no robust point that near stays where it is."""
    face, offset = resolve_markers(sc, markers)
    face, offset = face.copy(), offset.copy()
    for i in range(len(face)):
        rest = np.arange(len(face)) != i
        free = marker_views(sc, list(zip(face[rest], offset[rest]))) == 0
        o = float(offset[i])
        x, gain = _best_point(sc, int(face[i]), free, offset[rest & (face == face[i])],
                              (o - ROBUST_REACH_M, o + ROBUST_REACH_M))
        if np.isfinite(x):
            offset[i] = x
    return [marker_on_face(sc, int(f), float(o)) for f, o in zip(face, offset)]


def polish_layout(sc: "Scenario", markers: Iterable, *, rounds: int = 20, any_face: bool = True,
                  deadline: float | None = None) -> list[Marker]:
    """Move each marker, the others fixed, to the best point of any face (``any_face=False``: of its
    own face); never lowers coverage.

    The best point is exact over the robust positions: among the points of the open cells of a face
    on the millimetre grid and inside the cell (:func:`robust_points`), at least ``min_separation_m`` from the other markers on that
    face, the one seeing the most weight of poses no other marker covers; over every face, the best
    single-marker relocation (a continuous 1-swap). It is never the end of a seen interval, so the
    coverage it claims holds at the position written, rounded to the millimetre. A move is kept
    only when the re-evaluated coverage (eq. 13) strictly rises, so ties keep the old position. Up to
    ``rounds`` passes over the markers, stopping early when nothing moves, or at ``deadline`` (a
    ``time.perf_counter()`` value; every move kept improves the layout, so it may stop anywhere).
    """
    face, offset = resolve_markers(sc, markers)
    face, offset = face.copy(), offset.copy()
    current = evaluate_coverage(sc, list(zip(face, offset)), detail=True).covered_weight
    for _ in range(rounds):
        moved = False
        for i in range(len(face)):
            if deadline is not None and time.perf_counter() >= deadline:
                return [marker_on_face(sc, int(f), float(o)) for f, o in zip(face, offset)]
            rest = np.arange(len(face)) != i
            free = marker_views(sc, list(zip(face[rest], offset[rest]))) == 0
            best_f, best_x, _ = _relocation(sc, free, face, offset, i, any_face)
            if not np.isfinite(best_x) or (best_f == face[i] and abs(best_x - offset[i]) <= TOL):
                continue
            trial_f, trial = face.copy(), offset.copy()
            trial_f[i], trial[i] = best_f, best_x
            cw = evaluate_coverage(sc, list(zip(trial_f, trial)), detail=True).covered_weight
            if cw > current + 1e-9 * max(1.0, current):
                face, offset, current, moved = trial_f, trial, cw, True
        if not moved:
            break
    return [marker_on_face(sc, int(f), float(o)) for f, o in zip(face, offset)]
