"""The data model: a scenario (floor plan, camera, marker rules, pose set) as frozen dataclasses.

A :class:`Scenario` holds what the file says (hashable, comparable: a saved file loads back equal).
Derived arrays — the numbered walls (the paper's sets I and T), the mountable faces, the poses and
the slots — are computed on first access and cached.

Wall numbering (SPEC §2): the boundary's edges, then every obstacle's edges, then the thin walls,
each in file order. Edge i of a polygon runs from ``points[i]`` to ``points[(i+1) % n]``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from .geometry import TOL, signed_area

__all__ = [
    "Camera",
    "MarkerType",
    "MarkerSettings",
    "SightSettings",
    "PoseSettings",
    "Polygon",
    "ThinWall",
    "Interest",
    "Trajectory",
    "Zone",
    "ZONE_KINDS",
    "Scenario",
    "Walls",
    "Faces",
]

Point = tuple[float, float]


@dataclass(frozen=True)
class Camera:
    """The drone's camera and marker detector (paper eqs. 4–5, SPEC §3).

    ``range_m`` is ``math.inf`` for unlimited range (the paper's third case).
    """

    fov_deg: float = 94.0
    range_m: float = 4.4
    range_model: str = "triangle"  # "triangle" (paper) | "disc"
    image_width_px: int = 1920
    max_incidence_deg: float = 90.0

    @property
    def fov(self) -> float:
        """Horizontal field of view in radians."""
        return math.radians(self.fov_deg)

    @property
    def half_fov_tan(self) -> float:
        """tan(FOV/2): the slope of the visibility triangle's sides (eq. 5)."""
        return math.tan(self.fov / 2.0)

    @property
    def focal_px(self) -> float:
        """Focal length in pixels, f = (width/2)/tan(FOV/2) (the paper's K·D, eq. 25)."""
        return (self.image_width_px / 2.0) / self.half_fov_tan


@dataclass(frozen=True)
class MarkerType:
    """A kind of marker with its own detection range and price (``[[marker_type]]``, docs/marker_types.md).

    The camera's range model (triangle or disc) stays; only its range becomes ``range_m`` for markers
    of this type. ``cost`` is what one marker of the type spends of a ``budget``.
    """

    name: str
    range_m: float
    cost: float = 1.0


@dataclass(frozen=True)
class MarkerSettings:
    """Where markers may go along a wall (paper eq. 3: λ ∈ [ε, 1−ε] becomes o ∈ [m, W−m])."""

    edge_margin_m: float = 0.10
    min_separation_m: float = 0.20
    slot_spacing_m: float = 0.25
    height_m: float = 1.5  # mounting height, used by the marker kit's 3-D maps only


@dataclass(frozen=True)
class SightSettings:
    """Line-of-sight settings: ε of eq. 9, a sight line passing within ε of a wall's end is blocked."""

    corner_clearance_m: float = 0.01


@dataclass(frozen=True)
class PoseSettings:
    """How the paper's K candidate poses are generated (SPEC §2, "Poses")."""

    grid_m: float = 0.30
    headings: int = 16
    clearance_m: float = 0.30
    random: int | None = None  # K poses drawn uniformly instead of the grid
    seed: int = 0
    file: str | None = None  # CSV with x,y,yaw_deg[,weight], relative to the scenario file


@dataclass(frozen=True)
class Polygon:
    """A closed polygon: the room's outline or an obstacle."""

    points: tuple[Point, ...]
    unmountable_edges: tuple[int, ...] = ()
    mountable: bool = True

    @property
    def array(self) -> np.ndarray:
        return np.asarray(self.points, dtype=float)

    def edge_mountable(self, i: int) -> bool:
        return self.mountable and i not in self.unmountable_edges


@dataclass(frozen=True)
class ThinWall:
    """A free segment (a partition); markers may go on either face."""

    start: Point
    end: Point
    mountable: bool = True


@dataclass(frozen=True)
class Interest:
    """A region whose poses count ``weight`` times (several regions multiply)."""

    points: tuple[Point, ...]
    weight: float = 1.0


@dataclass(frozen=True)
class Trajectory:
    """A flight path for the localisation study (paper §4.2), defined before any optimisation.

    The drone flies the waypoints in order at ``speed_m_s``. ``yaw`` says where the camera looks:
    ``"tangent"`` along the direction of flight, ``"fixed"`` at ``yaw_deg``, ``"rotate"`` starting at
    ``yaw_deg`` and turning at ``yaw_rate_deg_s``.
    """

    name: str
    waypoints: tuple[Point, ...]
    speed_m_s: float = 0.5
    yaw: str = "tangent"
    yaw_deg: float = 0.0
    yaw_rate_deg_s: float = 0.0


#: What a ``[[zone]]`` does (docs/objectives.md).
ZONE_KINDS = ("never_fly", "must_cover")


@dataclass(frozen=True)
class Zone:
    """A polygon where the drone never flies (its poses are removed) or must be covered.

    A ``"must_cover"`` zone asks that at least ``min_coverage`` of its pose weight see at least
    ``min_views`` markers (a constraint of the MILP, not a weight in the objective).
    """

    points: tuple[Point, ...]
    kind: str = "never_fly"
    min_coverage: float = 1.0
    min_views: int = 1
    name: str = ""


@dataclass(frozen=True, eq=False)
class Walls:
    """All L wall segments, numbered as SPEC §2 (the paper's I and T, eq. 10's W_j).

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


@dataclass(frozen=True)
class Scenario:
    """A floor plan with everything the placement problem needs (SPEC §2).

    Build one with :func:`markeropt.load_scenario`; the derived arrays ``walls``, ``faces``,
    ``poses`` and ``slots`` are computed on first access.
    """

    boundary: Polygon
    name: str = "scenario"
    description: str = ""
    camera: Camera = field(default_factory=Camera)
    markers: MarkerSettings = field(default_factory=MarkerSettings)
    los: SightSettings = field(default_factory=SightSettings)
    pose_settings: PoseSettings = field(default_factory=PoseSettings)
    obstacles: tuple[Polygon, ...] = ()
    thin_walls: tuple[ThinWall, ...] = ()
    interest: tuple[Interest, ...] = ()
    trajectories: tuple[Trajectory, ...] = ()
    zones: tuple[Zone, ...] = ()
    marker_types: tuple[MarkerType, ...] = ()
    #: The file this scenario was loaded from (error messages, relative paths); not part of equality.
    source: Path | None = field(default=None, compare=False, hash=False)

    @property
    def base_dir(self) -> Path:
        """Folder that relative paths in the scenario (the pose file) are resolved against."""
        return Path(self.source).parent if self.source is not None else Path.cwd()

    @cached_property
    def walls(self) -> Walls:
        starts, ends, mount, labels = [], [], [], []
        for name, polys in (("boundary", (self.boundary,)), ("obstacle", self.obstacles)):
            for k, poly in enumerate(polys):
                pts = poly.array
                for i in range(len(pts)):
                    starts.append(pts[i])
                    ends.append(pts[(i + 1) % len(pts)])
                    mount.append(poly.edge_mountable(i))
                    labels.append(f"{name} edge {i}" if name == "boundary" else f"{name}[{k}] edge {i}")
        for k, w in enumerate(self.thin_walls):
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

    def _wall_sides(self) -> list[tuple[str, ...]]:
        """Which side(s) of each wall a marker faces: into the room, out of obstacles, both for thin walls."""
        inward = "left" if signed_area(self.boundary.points) > 0 else "right"
        sides = [(inward,)] * len(self.boundary.points)
        for poly in self.obstacles:
            outward = "right" if signed_area(poly.points) > 0 else "left"
            sides += [(outward,)] * len(poly.points)
        sides += [("left", "right")] * len(self.thin_walls)
        return sides

    @cached_property
    def faces(self) -> Faces:
        w = self.walls
        length, direction = w.length, w.direction
        min_len = 2.0 * self.markers.edge_margin_m - TOL
        wall_idx, sides = [], []
        for j, wall_sides in enumerate(self._wall_sides()):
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

    @cached_property
    def poses(self):
        """The K candidate poses with their weights (:class:`markeropt.poses.Poses`)."""
        from .poses import make_poses  # poses.py builds on this module

        return make_poses(self)

    @cached_property
    def slots(self):
        """The discretised marker positions of the MILP (:class:`markeropt.slots.Slots`)."""
        from .slots import make_slots

        return make_slots(self)

    @cached_property
    def visibility(self):
        """The exact seen intervals of every pose on every face (:func:`markeropt.visibility.seen_intervals`)."""
        from .visibility import seen_intervals

        return seen_intervals(self)

    @cached_property
    def type_scenarios(self) -> dict[str, "Scenario"]:
        """Per marker type name, this scenario seen through the type's range: the camera's ``range_m``
        replaced, the same walls, faces, poses and slots (shared, not recomputed)."""
        from dataclasses import replace

        out = {}
        for t in self.marker_types:
            if t.range_m == self.camera.range_m:
                out[t.name] = self
                continue
            sub = replace(self, camera=replace(self.camera, range_m=t.range_m), marker_types=())
            for k in ("walls", "faces", "poses", "slots"):
                vars(sub)[k] = getattr(self, k)  # what the range does not change is shared
            out[t.name] = sub
        return out
