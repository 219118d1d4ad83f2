"""The markers of a layout as a flight sees them: their centres, normals, walls and types, and which of them each pose sees.

A flight sees a marker by the scenario's marker model (docs/marker_model.md) with the marker where it
hangs — ``"whole"``: every point of its printed side, ``"point"``: its centre — so the placement and
the flight judge a marker by the same width. The installation tolerance is the placement's margin
for where the marker will hang, not part of what the flight sees.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from markeropt.site.poses import Poses
from markeropt.site.site import site_of
from markeropt.site.visibility import markers_seen

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["MarkerSet", "marker_set", "visible_markers"]


@dataclass(frozen=True, eq=False)
class MarkerSet:
    """Marker centres X (n, 2), unit normals (n, 2), own walls (n,), faces and offsets (n,), as
    visibility needs them."""

    xy: np.ndarray
    normal: np.ndarray
    wall: np.ndarray
    #: (n,) index into ``sc.marker_types`` of each marker's type, −1 for the camera's own range; None: all −1
    kind: np.ndarray | None = None
    face: np.ndarray | None = None
    offset: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.xy)


def marker_set(sc: "Scenario", markers) -> MarkerSet:
    """Markers given as a :class:`~markeropt.placement.result.Placement`, :class:`~markeropt.site.markers.Marker`
    objects, layout dicts or (face, offset) pairs."""
    from markeropt.site.markers import resolve_markers, resolve_types

    markers = list(getattr(markers, "markers", markers))  # a Placement, or its markers
    face, offset = resolve_markers(sc, markers)
    faces = site_of(sc).faces
    return MarkerSet(faces.point(face, offset).reshape(-1, 2), faces.normal[face].reshape(-1, 2), faces.wall[face],
                     resolve_types(sc, markers), np.asarray(face, dtype=np.int64), np.asarray(offset, dtype=float))


def visible_markers(sc: "Scenario", ms: MarkerSet, xy, yaw) -> np.ndarray:
    """(N, n) bool: which markers each pose (xy[k], yaw[k]) sees, by the rules of
    docs/reference/visibility.md and the marker model with the marker where it hangs (module
    docstring; :func:`~markeropt.site.visibility.markers_seen`)."""
    if len(ms) == 0:
        return np.zeros((len(yaw), 0), dtype=bool)
    if ms.face is None or ms.offset is None:
        raise ValueError("a MarkerSet needs the faces and offsets of its markers to be seen: build it with marker_set()")
    return markers_seen(sc, ms.face, ms.offset, ms.kind, Poses.from_arrays(xy, yaw), hung=True)
