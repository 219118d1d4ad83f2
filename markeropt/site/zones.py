"""Never-fly zones: where the drone never flies, so no pose exists there.

``[[zone]]`` tables of the scenario file (docs/objectives.md). A pose belongs to a zone when its
position is inside the zone's polygon, by the same even-odd test as the ``[[interest]]`` regions.
Never-fly zones act when the poses are made (:func:`markeropt.site.poses.make_poses`); must-cover
zones are coverage requirements (:mod:`markeropt.coverage.zones`).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from markeropt.model.geometry import points_in_polygon

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["never_fly_mask"]


def never_fly_mask(sc: "Scenario", xy) -> np.ndarray:
    """True for the points inside some never-fly zone."""
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    out = np.zeros(len(xy), dtype=bool)
    for z in sc.zones:
        if z.kind == "never_fly":
            out |= points_in_polygon(xy, z.points)
    return out
