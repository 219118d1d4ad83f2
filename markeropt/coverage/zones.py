"""Must-cover zones as coverage requirements: the weight each zone asks to be covered, and the check
of any layout against them (docs/objectives.md).

A pose belongs to a zone when its position is inside the zone's polygon, by the same even-odd test as
the ``[[interest]]`` regions. Must-cover zones become coverage constraints of the MILP
(:mod:`markeropt.formulations.multicover`) and are checked on any layout by :func:`zone_report`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from markeropt.model.geometry import points_in_polygon
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario, Zone

__all__ = ["Requirement", "must_cover_requirements", "zone_report"]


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
    p = site_of(sc).poses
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
