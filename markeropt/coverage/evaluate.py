"""Coverage: the sparse pose × slot matrix and the coverage of any layout (docs/reference/visibility.md, paper eq. 13).

Both are derived from the exact interval kernel (:mod:`markeropt.site.visibility`): a pose sees slot s
when s's offset lies in one of the pose's seen intervals on s's face.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterable

import numpy as np
import scipy.sparse as sp

from markeropt.model.geometry import TOL
from markeropt.site.markers import resolve_markers, resolve_types
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario
    from markeropt.site.visibility import SeenIntervals

__all__ = ["SlotRuns", "slot_runs", "coverage_matrix", "evaluate_coverage", "CoverageResult"]


@dataclass(frozen=True, eq=False)
class SlotRuns:
    """Each seen interval as a run of consecutive slots ``first ≤ s < stop`` seen by ``pose``."""

    pose: np.ndarray
    first: np.ndarray
    stop: np.ndarray
    n_poses: int
    n_slots: int


def slot_runs(sc: "Scenario", intervals: "SeenIntervals | None" = None) -> SlotRuns:
    """Map the seen intervals onto the slots: one run of consecutive slot indices per interval."""
    iv = site_of(sc).visibility if intervals is None else intervals
    slots = site_of(sc).slots
    first = np.zeros(len(iv), dtype=np.int64)
    stop = np.zeros(len(iv), dtype=np.int64)
    # one vectorised searchsorted per face (faces are few, poses many)
    order = np.argsort(iv.face, kind="stable")
    bounds = np.searchsorted(iv.face[order], np.arange(iv.n_faces + 1))
    for f in range(iv.n_faces):
        idx = order[bounds[f] : bounds[f + 1]]
        base = slots.face_ptr[f]
        offs = slots.offset[base : slots.face_ptr[f + 1]]
        first[idx] = base + np.searchsorted(offs, iv.lo[idx] - TOL, side="left")
        stop[idx] = base + np.searchsorted(offs, iv.hi[idx] + TOL, side="right")
    keep = stop > first
    return SlotRuns(iv.pose[keep], first[keep], stop[keep], iv.n_poses, len(slots))


def coverage_matrix(sc: "Scenario", runs: SlotRuns | None = None) -> sp.csr_matrix:
    """The K × S 0/1 matrix A with A[k, s] = 1 when pose k sees slot s (CSR, int8)."""
    runs = slot_runs(sc) if runs is None else runs
    length = runs.stop - runs.first
    start = np.repeat(runs.first - (np.cumsum(length) - length), length)
    cols = start + np.arange(len(start))
    shape = (runs.n_poses, runs.n_slots)
    if np.all(runs.pose[1:] >= runs.pose[:-1]):
        # runs sorted by pose (the kernel's order): the CSR arrays directly, without a row per entry
        indptr = np.concatenate([[0], np.cumsum(np.bincount(runs.pose, weights=length, minlength=runs.n_poses))]).astype(np.int64)
        A = sp.csr_matrix((np.ones(len(cols), dtype=np.int8), cols, indptr), shape=shape)
    else:
        A = sp.csr_matrix((np.ones(len(cols), dtype=np.int8), (np.repeat(runs.pose, length), cols)), shape=shape)
    A.sum_duplicates()
    A.data[:] = 1  # touching intervals of one pose can share a slot at their common end
    return A


@dataclass(frozen=True)
class CoverageResult:
    """Coverage of a layout: ``covered_weight / total_weight``, and how many markers each pose sees."""

    coverage: float
    covered_weight: float
    total_weight: float
    views: np.ndarray  # (K,) number of markers each pose sees


def marker_views(sc: "Scenario", markers: Iterable) -> np.ndarray:
    """(K,) number of markers in ``markers`` that each pose sees; a marker with a ``type`` is seen
    with its type's range (:attr:`Site.type_scenarios <markeropt.site.Site.type_scenarios>`)."""
    markers = list(markers)
    face, offset = resolve_markers(sc, markers)
    kind = resolve_types(sc, markers)
    views = np.zeros(len(site_of(sc).poses), dtype=np.int64)
    for t in np.unique(kind):
        site = site_of(sc) if t < 0 else site_of(site_of(sc).type_scenarios[sc.marker_types[t].name])
        iv = site.visibility
        order = np.argsort(iv.face, kind="stable")
        bounds = np.searchsorted(iv.face[order], np.arange(iv.n_faces + 1))
        for f, o in zip(face[kind == t], offset[kind == t]):
            idx = order[bounds[f] : bounds[f + 1]]
            hit = (iv.lo[idx] <= o + TOL) & (iv.hi[idx] >= o - TOL)
            views[np.unique(iv.pose[idx[hit]])] += 1
    return views


def evaluate_coverage(sc: "Scenario", markers: Iterable, *, min_views: int = 1, detail: bool = False):
    """Coverage of a layout: Σ weights of poses that see at least ``min_views`` markers / Σ weights.

    ``markers`` may be :class:`~markeropt.site.markers.Marker` objects, dicts with ``wall, face, offset_m``
    or ``x, y, nx, ny`` (docs/reference/layout_file.md), or (face index, offset) pairs; a marker with a ``type`` (one of the
    scenario's ``[[marker_type]]``) is seen with that type's range. Independent of how they were found:
    markers may sit anywhere on a mountable face within the edge margin. With ``detail=True`` returns
    a :class:`CoverageResult` instead of the float.
    """
    views = marker_views(sc, markers)
    w = site_of(sc).poses.weight
    covered = float(w[views >= min_views].sum())
    total = float(w.sum())
    res = CoverageResult(covered / total, covered, total, views)
    return res if detail else res.coverage
