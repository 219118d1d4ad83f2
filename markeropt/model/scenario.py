"""The data model: a scenario (floor plan, camera, marker rules, pose set) as frozen dataclasses.

A :class:`Scenario` holds what the file says (hashable, comparable: a saved file loads back equal).
Everything derived from it — the numbered walls (the paper's sets I and T), the mountable faces,
the poses, the slots and what each pose sees — belongs to its :class:`markeropt.site.Site`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np


__all__ = [
    "Camera",
    "MarkerType",
    "MarkerSettings",
    "VISIBILITY_MODELS",
    "paper_model",
    "SightSettings",
    "PoseSettings",
    "Polygon",
    "ThinWall",
    "Interest",
    "Trajectory",
    "Zone",
    "ZONE_KINDS",
    "Scenario",
]

Point = tuple[float, float]


@dataclass(frozen=True)
class Camera:
    """The drone's camera and marker detector (paper eqs. 4–5, docs/reference/visibility.md).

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
    size_m: float | None = None  # printed side of this type's markers; None: ``[markers] size_m``


@dataclass(frozen=True)
class MarkerSettings:
    """Where markers may go along a wall (paper eq. 3: λ ∈ [ε, 1−ε] becomes o ∈ [m, W−m])."""

    edge_margin_m: float = 0.10
    min_separation_m: float = 0.20
    slot_spacing_m: float = 0.25
    height_m: float = 1.5  # mounting height, used by the marker kit's 3-D maps only
    size_m: float = 0.15  # printed side of a marker (black edge to black edge): the corner measurement's scale
    #: "whole" (default): a pose counts a marker only when it sees all of it; "point": the paper's
    #: point at the marker's centre (docs/marker_model.md)
    visibility: str = "whole"
    #: how far (m) along the wall a marker may be hung from its printed position and still count
    install_tolerance_m: float = 0.01

    def half_width(self, size_m: float | None = None) -> float:
        """h (m): a marker at offset λ counts only if the pose sees every point of [λ − h, λ + h] —
        half the side plus the installation tolerance ("whole"), the tolerance alone ("point")."""
        size = self.size_m if size_m is None else size_m
        return (0.5 * size if self.visibility == "whole" else 0.0) + self.install_tolerance_m


@dataclass(frozen=True)
class SightSettings:
    """Line-of-sight settings: ε of eq. 9, a sight line passing within ε of a wall's end is blocked."""

    corner_clearance_m: float = 0.01


@dataclass(frozen=True)
class PoseSettings:
    """How the paper's K candidate poses are generated (docs/reference/scenario.md, "Poses")."""

    grid_m: float = 0.30
    headings: int = 16
    clearance_m: float = 0.30
    random: int | None = None  # K poses drawn uniformly instead of the grid
    seed: int = 0
    file: str | None = None  # CSV with x,y,yaw_deg[,weight], relative to the scenario file
    #: poses within ``path_radius_m`` of a ``[[trajectory]]`` count ``path_weight`` times (1: off) — the
    #: coverage objective for flights (docs/localization.md, "Which objective")
    path_weight: float = 1.0
    path_radius_m: float = 0.5
    path_heading_deg: float = 30.0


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


#: When a pose counts a marker (docs/marker_model.md): "whole" — every point of the printed marker,
#: wherever it is hung within the installation tolerance; "point" — the paper's eqs. 4–12 at its centre.
VISIBILITY_MODELS = ("whole", "point")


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


@dataclass(frozen=True)
class Scenario:
    """A floor plan with everything the placement problem needs (docs/reference/scenario.md).

    Build one with :func:`markeropt.load_scenario`. It holds what the file says only; the derived
    arrays (walls, faces, poses, slots, visibility) are its :func:`markeropt.site.site_of`.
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


def paper_model(sc: Scenario) -> Scenario:
    """``sc`` under the paper's marker model: a point at the marker's centre (eqs. 4–12), hung exactly
    (``visibility = "point"``, ``install_tolerance_m = 0``) — what the literal formulation and the
    paper-reproduction notebooks solve (docs/marker_model.md)."""
    return replace(sc, markers=replace(sc.markers, visibility="point", install_tolerance_m=0.0))
