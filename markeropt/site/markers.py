"""Markers on the walls of a site: a marker from a face and an offset, and markers given in a layout
file's forms (docs/reference/layout_file.md) resolved to faces and offsets, with one clear error each."""
from __future__ import annotations

from typing import TYPE_CHECKING, Iterable

import numpy as np

from markeropt.errors import LayoutError
from markeropt.model.marker import Marker
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["Marker", "marker_on_face", "resolve_markers", "resolve_types"]

#: How far (metres) a marker given by x, y may sit from its wall, and how parallel its normal must be.
SNAP_M = 1e-6


def marker_on_face(sc: "Scenario", f: int, offset: float, type: str | None = None) -> Marker:
    """The marker at ``offset`` metres along face ``f`` of the scenario (of marker type ``type``)."""
    faces = site_of(sc).faces
    x, y = faces.point(f, offset)
    nx, ny = faces.normal[f]
    return Marker(int(faces.wall[f]), faces.side[f], float(offset), float(x), float(y), float(nx), float(ny), type)


def _face_of(sc: "Scenario", m, i: int, where: str) -> tuple[int, float]:
    faces = site_of(sc).faces
    margin = sc.markers.edge_margin_m
    get = (lambda k: getattr(m, k, None)) if not isinstance(m, dict) else m.get
    if get("wall") is not None and get("face") is not None and get("offset_m") is not None:
        try:
            wall, side, off = int(get("wall")), str(get("face")), float(get("offset_m"))
        except (TypeError, ValueError):
            raise LayoutError("wall, face and offset_m must be an integer, a string and a number", path=where, key=f"markers[{i}]") from None
        if not 0 <= wall < len(site_of(sc).walls):
            raise LayoutError(f"wall {wall} does not exist (the scenario has walls 0..{len(site_of(sc).walls) - 1})", path=where, key=f"markers[{i}].wall")
        f = faces.index(wall, side)
        if f is None:
            raise LayoutError(f"wall {wall} ({site_of(sc).walls.label[wall]}) has no mountable face {side!r}", path=where, key=f"markers[{i}].face")
    elif all(get(k) is not None for k in ("x", "y", "nx", "ny")):
        try:
            X = np.array([float(get("x")), float(get("y"))])
            n = np.array([float(get("nx")), float(get("ny"))])
        except (TypeError, ValueError):
            raise LayoutError("x, y, nx, ny must be numbers", path=where, key=f"markers[{i}]") from None
        n = n / (np.hypot(*n) or 1.0)
        rel = X - faces.start
        along = np.einsum("fk,fk->f", rel, faces.direction)
        across = np.abs(np.einsum("fk,fk->f", rel, faces.normal))
        ok = (across <= SNAP_M) & (along >= -SNAP_M) & (along <= faces.length + SNAP_M) & (faces.normal @ n > 1 - 1e-6)
        if not ok.any():
            raise LayoutError(f"no mountable wall face at ({X[0]}, {X[1]}) facing ({n[0]:.3f}, {n[1]:.3f})", path=where, key=f"markers[{i}]")
        f = int(np.flatnonzero(ok)[0])
        off = float(along[f])
    else:
        raise LayoutError("a marker needs wall, face and offset_m, or x, y, nx and ny", path=where, key=f"markers[{i}]")
    if not margin - SNAP_M <= off <= faces.length[f] - margin + SNAP_M:
        raise LayoutError(
            f"offset {off:g} m is outside [{margin:g}, {faces.length[f] - margin:g}] on wall {faces.wall[f]} (the edge margin)",
            path=where,
            key=f"markers[{i}].offset_m",
        )
    return f, off


def resolve_markers(sc: "Scenario", markers: Iterable, where: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Face indices and offsets of markers given as :class:`Marker`, dicts (``wall, face, offset_m``
    or ``x, y, nx, ny``), or (face index, offset) pairs of this scenario."""
    face, offset = [], []
    for i, m in enumerate(markers):
        if isinstance(m, (tuple, list)) and len(m) == 2:
            f, off = int(m[0]), float(m[1])
        else:
            f, off = _face_of(sc, m, i, where)
        face.append(f)
        offset.append(off)
    return np.array(face, dtype=np.int64), np.array(offset, dtype=float)


def resolve_types(sc: "Scenario", markers: Iterable, where: str | None = None) -> np.ndarray:
    """(n,) index into ``sc.marker_types`` of each marker's ``type``; −1 for a marker without one
    (seen with the camera's own range). An unknown type name raises :class:`LayoutError`."""
    names = [t.name for t in sc.marker_types]
    out = np.full(len(markers := list(markers)), -1, dtype=np.int64)
    for i, m in enumerate(markers):
        name = m.get("type") if isinstance(m, dict) else getattr(m, "type", None)
        if name is None:
            continue
        if name not in names:
            known = f"the scenario declares {', '.join(map(repr, names))}" if names else "the scenario declares no [[marker_type]]"
            raise LayoutError(f"unknown marker type {name!r} ({known})", path=where, key=f"markers[{i}].type")
        out[i] = names.index(name)
    return out
