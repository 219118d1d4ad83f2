"""A second evaluation of a layout, written apart from the interval kernel: sampled points along each
marker, each tested by the literal point rules (:func:`markeropt.site.visibility.sees`).

The kernel (:mod:`markeropt.site.kernel`) computes, per pose and face, the exact set of centres λ whose
span [λ − h, λ + h] is seen (docs/marker_model.md) and every placement method counts coverage from
it. This module asks the same question the slow way — at ``samples`` points spread over the span,
each with its own line of sight, field of view and range test, none of them sharing code with the
kernel — so that a coverage a solver prints can be checked at the coordinates it writes out.

Sampling can miss a shadow narrower than the spacing of the samples (a thin column that hides the
middle of a marker between two samples): there it counts a pose the exact kernel rightly does not. So
it checks a claim from one side — a pose the kernel counts and the samples do not is an error of the
kernel (or of a knife-edge position); a pose only the samples count needs a denser look.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Iterable

import numpy as np

from markeropt.coverage.evaluate import CoverageResult
from markeropt.site.markers import resolve_markers, resolve_types
from markeropt.site.site import site_of
from markeropt.site.visibility import sees

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["sees_marker", "sampled_views", "evaluate_sampled", "SAMPLES"]

#: Points tested along each marker's span (its two ends included).
SAMPLES = 41


def _span_views(sc: "Scenario", f: int, offset: float, samples: int, half: float, poses=None) -> np.ndarray:
    """(K,) bool: does each pose see every one of ``samples`` points of [offset − half, offset + half]
    on face f? False for every pose when the span leaves the face."""
    faces = site_of(sc).faces
    K = len(site_of(sc).poses if poses is None else poses)
    if offset - half < -1e-9 or offset + half > faces.length[f] + 1e-9:
        return np.zeros(K, dtype=bool)
    o = np.linspace(offset - half, offset + half, samples) if half > 0 else np.array([offset])
    xy = faces.start[f] + o[:, None] * faces.direction[f]
    seen = sees(sc, xy, np.repeat(faces.normal[f][None, :], len(o), axis=0), np.full(len(o), faces.wall[f]), poses=poses)
    return seen.all(axis=1)


def sees_marker(sc: "Scenario", face, offset, *, samples: int = SAMPLES, half_width: float | None = None,
                poses=None) -> np.ndarray:
    """Boolean (K, n): does pose k see the whole marker i at ``offset[i]`` on ``face[i]`` (by the
    scenario's marker model, or the span ``half_width`` either side), sampled at ``samples`` points
    by the literal point rules, from the scenario's poses or ``poses``? The marker-model analogue of :func:`~markeropt.site.visibility.sees`,
    for brute force and checks. Markers of a ``[[marker_type]]``: pass its typed scenario,
    ``site_of(sc).type_scenarios[name]`` (its range and size)."""
    face, offset = np.atleast_1d(face), np.atleast_1d(np.asarray(offset, dtype=float))
    h = sc.markers.half_width() if half_width is None else half_width
    out = np.zeros((len(site_of(sc).poses if poses is None else poses), len(face)), dtype=bool)
    for i, (f, o) in enumerate(zip(face, offset)):
        out[:, i] = _span_views(sc, int(f), float(o), samples, h, poses)
    return out


def sampled_views(sc: "Scenario", markers: Iterable, *, samples: int = SAMPLES, half_width: float | None = None) -> np.ndarray:
    """(K,) number of markers each pose sees, by sampling: a pose sees a marker at λ when it sees all
    ``samples`` points of [λ − h, λ + h] by the point rules. ``half_width`` is h; by default the
    scenario's marker model (:meth:`~markeropt.model.scenario.MarkerSettings.half_width`, each
    marker's type with its own size)."""
    markers = list(markers)
    face, offset = resolve_markers(sc, markers)
    kind = resolve_types(sc, markers)
    site = site_of(sc)
    views = np.zeros(len(site.poses), dtype=np.int64)
    for t in np.unique(kind):
        view = sc if t < 0 else site.type_scenarios[sc.marker_types[t].name]
        k = kind == t
        views += sees_marker(view, face[k], offset[k], samples=samples, half_width=half_width).sum(axis=1)
    return views

def evaluate_sampled(sc: "Scenario", markers: Iterable, *, samples: int = SAMPLES, half_width: float | None = None,
                     min_views: int = 1) -> CoverageResult:
    """The coverage of ``markers`` by :func:`sampled_views`: the check of a claimed coverage by an
    evaluation that shares no code with the kernel (``evaluate_coverage`` is the kernel's)."""
    views = sampled_views(sc, markers, samples=samples, half_width=half_width)
    w = site_of(sc).poses.weight
    covered, total = float(w[views >= min_views].sum()), float(w.sum())
    return CoverageResult(covered / total, covered, total, views)
