"""Zones of the floor: where the drone never flies (poses removed) and where it must be covered.

``[[zone]]`` tables of the scenario file (docs/objectives.md). A pose belongs to a zone when its
position is inside the zone's polygon, by the same even-odd test as the ``[[interest]]`` regions.
Never-fly zones act when the poses are made (:func:`markeropt.poses.make_poses`); must-cover zones
become coverage constraints of the MILP (:mod:`markeropt.formulations.multicover`) and are checked on
any layout by :func:`zone_report`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .geometry import TOL, point_segment_distance, points_in_polygon, polygon_edges

if TYPE_CHECKING:
    from .scenario import Scenario, Zone

__all__ = ["never_fly_mask", "path_enters_polygon", "Requirement", "must_cover_requirements", "zone_report"]


def never_fly_mask(sc: "Scenario", xy) -> np.ndarray:
    """True for the points inside some never-fly zone."""
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    out = np.zeros(len(xy), dtype=bool)
    for z in sc.zones:
        if z.kind == "never_fly":
            out |= points_in_polygon(xy, z.points)
    return out


def path_enters_polygon(waypoints, polygon) -> tuple[int, str] | None:
    """Where the polyline through ``waypoints`` enters the interior of ``polygon``: ``(i, "waypoint")``
    when waypoint i is inside, ``(i, "leg")`` when the straight leg from waypoint i to i + 1 passes
    through it; None when it stays outside (touching the polygon's edge is allowed).

    Exact: each leg is cut where it crosses the polygon's edge lines, and the midpoint of every piece
    is tested, so a leg that crosses a corner of the zone between two outside waypoints is found.
    """
    a, b = polygon_edges(polygon)

    def strictly_inside(xy):  # on the zone's edge is outside (the even-odd test leaves it unspecified)
        on_edge = np.any([point_segment_distance(xy, p, q) <= TOL for p, q in zip(a, b)], axis=0)
        return points_in_polygon(xy, polygon) & ~on_edge

    wp = np.asarray(waypoints, dtype=float)
    inside = strictly_inside(wp)
    if inside.any():
        return int(np.flatnonzero(inside)[0]), "waypoint"
    e = b - a
    for i, (p, q) in enumerate(zip(wp[:-1], wp[1:])):
        d = q - p
        den = d[0] * e[:, 1] - d[1] * e[:, 0]  # cross(d, e) per edge
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((a[:, 0] - p[0]) * e[:, 1] - (a[:, 1] - p[1]) * e[:, 0]) / den
        t = np.unique(np.concatenate([[0.0, 1.0], t[np.isfinite(t) & (t > 0) & (t < 1)]]))
        mid = p + ((t[:-1] + t[1:]) / 2)[:, None] * d
        if len(mid) and strictly_inside(mid).any():
            return i, "leg"
    return None


@dataclass(frozen=True, eq=False)
class Requirement:
    """One must-cover zone over the poses: the weight of its poses seeing ≥ ``min_views`` markers
    must reach ``required``."""

    index: int  # position of the zone in ``sc.zones``
    zone: "Zone"
    weight: np.ndarray  # (K,) pose weight inside the zone, 0 outside
    required: float  # min_coverage × the zone's pose weight

    @property
    def min_views(self) -> int:
        return self.zone.min_views

    @property
    def key(self) -> str:
        return f"zone[{self.index}]"


def must_cover_requirements(sc: "Scenario") -> tuple[Requirement, ...]:
    """The must-cover zones of ``sc`` as weight vectors over its poses."""
    out = []
    p = sc.poses
    for i, z in enumerate(sc.zones):
        if z.kind == "must_cover":
            w = np.where(points_in_polygon(p.xy, z.points), p.weight, 0.0)
            out.append(Requirement(i, z, w, z.min_coverage * float(w.sum())))
    return tuple(out)


def zone_report(sc: "Scenario", views: np.ndarray, *, tol: float = 1e-9) -> list[dict]:
    """For each must-cover zone: required and achieved covered weight, and whether the layout whose
    per-pose marker counts are ``views`` satisfies it."""
    rows = []
    for r in must_cover_requirements(sc):
        got = float(r.weight[views >= r.min_views].sum())
        total = float(r.weight.sum())
        rows.append({"zone": r.key, "name": r.zone.name, "min_views": r.min_views, "min_coverage": r.zone.min_coverage,
                     "coverage": got / total, "satisfied": got >= r.required - tol * max(1.0, total)})
    return rows
