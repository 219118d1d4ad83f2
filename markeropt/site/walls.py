"""Walls and faces: the scenario's wall segments, numbered, and the mountable faces markers go on.

Wall numbering (docs/reference/scenario.md): the boundary's edges, then every obstacle's edges, then
the thin walls, each in file order. Edge i of a polygon runs from ``points[i]`` to
``points[(i+1) % n]``. These are the paper's sets I and T (eq. 10's W_j).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from markeropt.model.geometry import TOL, signed_area

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["Walls", "Faces", "make_walls", "make_faces"]


@dataclass(frozen=True, eq=False)
class Walls:
    """All L wall segments, numbered as docs/reference/scenario.md (boundary edges, obstacle edges, thin walls) (the paper's I and T, eq. 10's W_j).

    Attributes
    ----------
    start, end : (L, 2) arrays, I_j and T_j.
    mountable : (L,) bool.
    label : tuple of L strings naming where each wall comes from ("boundary edge 3").
    """

    start: np.ndarray
    end: np.ndarray
    mountable: np.ndarray
    label: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.start)

    @property
    def length(self) -> np.ndarray:
        """W_j (eq. 10)."""
        return np.hypot(*(self.end - self.start).T)

    @property
    def direction(self) -> np.ndarray:
        """Unit vectors from I_j to T_j, (L, 2)."""
        return (self.end - self.start) / self.length[:, None]


@dataclass(frozen=True, eq=False)
class Faces:
    """The F mountable wall faces: a marker on face f sits at ``start + o·direction``, facing ``normal``.

    ``side`` is "left" (normal = direction rotated +90°) or "right" of the wall's direction.
    Faces are ordered by wall, left before right. Walls shorter than 2·edge margin have no face.
    """

    wall: np.ndarray  # (F,) wall index j
    side: tuple[str, ...]
    start: np.ndarray  # (F, 2)
    direction: np.ndarray  # (F, 2)
    normal: np.ndarray  # (F, 2)
    length: np.ndarray  # (F,)

    def __len__(self) -> int:
        return len(self.wall)

    def index(self, wall: int, side: str) -> int | None:
        """Face number of (wall, side), or None when that face takes no marker."""
        for f, (w, s) in enumerate(zip(self.wall, self.side)):
            if w == wall and s == side:
                return f
        return None

    def point(self, f, offset) -> np.ndarray:
        """Position of the point at ``offset`` metres from I_j on face(s) ``f``."""
        f = np.asarray(f)
        return self.start[f] + np.asarray(offset, dtype=float)[..., None] * self.direction[f]


def make_walls(sc: "Scenario") -> Walls:
    """All L wall segments of ``sc``, numbered as the module docstring says."""
    starts, ends, mount, labels = [], [], [], []
    for name, polys in (("boundary", (sc.boundary,)), ("obstacle", sc.obstacles)):
        for k, poly in enumerate(polys):
            pts = poly.array
            for i in range(len(pts)):
                starts.append(pts[i])
                ends.append(pts[(i + 1) % len(pts)])
                mount.append(poly.edge_mountable(i))
                labels.append(f"{name} edge {i}" if name == "boundary" else f"{name}[{k}] edge {i}")
    for k, w in enumerate(sc.thin_walls):
        starts.append(w.start)
        ends.append(w.end)
        mount.append(w.mountable)
        labels.append(f"wall[{k}]")
    return Walls(
        start=np.array(starts, dtype=float).reshape(-1, 2),
        end=np.array(ends, dtype=float).reshape(-1, 2),
        mountable=np.array(mount, dtype=bool),
        label=tuple(labels),
    )


def _wall_sides(sc: "Scenario") -> list[tuple[str, ...]]:
    """Which side(s) of each wall a marker faces: into the room, out of obstacles, both for thin walls."""
    inward = "left" if signed_area(sc.boundary.points) > 0 else "right"
    sides = [(inward,)] * len(sc.boundary.points)
    for poly in sc.obstacles:
        outward = "right" if signed_area(poly.points) > 0 else "left"
        sides += [(outward,)] * len(poly.points)
    sides += [("left", "right")] * len(sc.thin_walls)
    return sides


def make_faces(sc: "Scenario", walls: Walls) -> Faces:
    """The mountable faces of ``sc``'s ``walls``: walls shorter than twice the edge margin have none."""
    w = walls
    length, direction = w.length, w.direction
    min_len = 2.0 * sc.markers.edge_margin_m - TOL
    wall_idx, sides = [], []
    for j, wall_sides in enumerate(_wall_sides(sc)):
        if w.mountable[j] and length[j] >= min_len:
            for s in wall_sides:
                wall_idx.append(j)
                sides.append(s)
    wall_idx = np.array(wall_idx, dtype=np.int64)
    d = direction[wall_idx].reshape(-1, 2)
    sign = np.array([1.0 if s == "left" else -1.0 for s in sides])
    normal = sign[:, None] * np.stack([-d[:, 1], d[:, 0]], axis=1) if len(sides) else d
    return Faces(
        wall=wall_idx,
        side=tuple(sides),
        start=w.start[wall_idx].reshape(-1, 2),
        direction=d,
        normal=normal.reshape(-1, 2),
        length=length[wall_idx],
    )
