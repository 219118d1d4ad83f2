"""The paper's K candidate vehicle poses (P_k, ψ_k) and their weights (docs/reference/scenario.md, "Poses").

Three sources: a grid of positions times evenly spaced headings, a seeded uniform sample of the
free space, or a CSV file. Poses inside ``[[interest]]`` regions are weighted by the product of the
regions' weights. Poses inside never-fly ``[[zone]]``s are removed (random poses are drawn
outside them, so K is kept).
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from markeropt.errors import ScenarioError
from markeropt.model.geometry import TOL, point_segment_distance, points_in_polygon
from markeropt.site.walls import Walls, make_walls
from markeropt.site.zones import never_fly_mask

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["Poses", "make_poses", "free_space_mask", "interest_weight", "max_poses", "estimate_poses", "DEFAULT_MAX_POSES"]

#: The most poses a scenario may ask for unless ``MARKEROPT_MAX_POSES`` says otherwise (the paper's
#: rooms have 12 000–26 000; a million already takes minutes of visibility and gigabytes).
DEFAULT_MAX_POSES = 1_000_000


def max_poses() -> int:
    """The pose limit: ``MARKEROPT_MAX_POSES`` (a whole number, e.g. ``2e7``) or :data:`DEFAULT_MAX_POSES`."""
    import os

    text = os.environ.get("MARKEROPT_MAX_POSES", "").strip()
    if not text:
        return DEFAULT_MAX_POSES
    try:
        value = float(text)
    except ValueError:
        raise ScenarioError(f"must be a number of poses, not {text!r}", key="MARKEROPT_MAX_POSES") from None
    if not value >= 1:
        raise ScenarioError(f"must be ≥ 1, not {text!r}", key="MARKEROPT_MAX_POSES")
    return int(min(value, 2**62))


def estimate_poses(sc: "Scenario") -> tuple:
    """The key that sets the number of poses and how many it asks for, before anything is allocated:
    ``poses.random``; ``poses.headings`` alone; else ``poses.grid_m``: grid cells of the bounding box
    × the outline's share of it × headings (then also the number of grid cells)."""
    ps = sc.pose_settings
    if ps.file is not None:
        return "poses.file", 0.0
    if ps.random is not None:
        return "poses.random", float(ps.random)
    pts = sc.boundary.array
    (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
    cells = np.ceil((x1 - x0) / ps.grid_m) * np.ceil((y1 - y0) / ps.grid_m)
    if float(ps.headings) > max_poses():
        return "poses.headings", float(ps.headings)
    share = abs(_area(pts)) / max((x1 - x0) * (y1 - y0), 1e-300)
    return "poses.grid_m", float(max(cells * share, min(cells, 1.0))) * float(ps.headings), float(cells)


def _area(pts) -> float:
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


#: An outline wider than this (m) is reported as a probable unit mistake when it is too large to load.
UNITS_SUSPECT_M = 1000.0


def _check_size(sc: "Scenario") -> None:
    """Refuse a pose set too large to allocate, with one line naming the key, the size and the override."""
    key, n, *cells = estimate_poses(sc)
    limit = max_poses()
    what = {"poses.random": "random poses", "poses.headings": "headings", "poses.grid_m": "poses (grid cells × headings)"}.get(key)
    if what is None:
        return
    # the grid's candidate points are allocated before the free-space test: bound them too
    if n > limit or (cells and cells[0] > 20 * limit):
        n_say = f"{n:.3g}" if n >= 1e6 else f"{int(n)}"
        pts = np.asarray(sc.boundary.points, dtype=float)
        w, h = pts.max(axis=0) - pts.min(axis=0)
        units = ""
        if max(w, h) > UNITS_SUSPECT_M:  # no building floor is this large: a plan in millimetres or inches?
            units = (f"; the outline spans {w:.4g} × {h:.4g} m — scenario files are in metres: a plan drawn in "
                     f"millimetres needs its coordinates ÷ 1000 (for a DXF, markeropt import --units names its unit)")
        raise ScenarioError(f"asks for about {n_say} {what}, more than the limit {limit} (set MARKEROPT_MAX_POSES to raise it)"
                            + units, path=sc.source, key=key)


@dataclass(frozen=True, eq=False)
class Poses:
    """K poses. ``position[k]`` indexes ``positions``: poses sharing a position share line of sight.

    Attributes
    ----------
    xy : (K, 2) positions P_k.
    yaw : (K,) headings ψ_k in radians, counter-clockwise from +x.
    weight : (K,) positive weights.
    positions : (N, 2) the distinct positions.
    position : (K,) index of each pose's position in ``positions``.
    """

    xy: np.ndarray
    yaw: np.ndarray
    weight: np.ndarray
    positions: np.ndarray
    position: np.ndarray

    def __len__(self) -> int:
        return len(self.yaw)

    @property
    def total_weight(self) -> float:
        return float(self.weight.sum())

    @classmethod
    def from_arrays(cls, xy, yaw, weight=None) -> "Poses":
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        yaw = np.asarray(yaw, dtype=float).reshape(-1)
        weight = np.ones(len(yaw)) if weight is None else np.asarray(weight, dtype=float).reshape(-1)
        positions, position = np.unique(xy, axis=0, return_inverse=True)
        return cls(xy, yaw, weight, positions, position.reshape(-1))


def free_space_mask(sc: "Scenario", xy, clearance: float, walls: Walls | None = None) -> np.ndarray:
    """True for points strictly inside the boundary, outside every obstacle, ≥ clearance from every wall
    (``walls``: the scenario's, when known)."""
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    keep = points_in_polygon(xy, sc.boundary.points)
    for obs in sc.obstacles:
        keep &= ~points_in_polygon(xy, obs.points)
    walls = make_walls(sc) if walls is None else walls
    idx = np.flatnonzero(keep)
    if len(idx) == 0 or len(walls) == 0:
        return keep
    # Bucket the points in a uniform grid: each wall tests only the points in the cells its box, grown
    # by the clearance, meets — a point farther from the box passes the test anyway (large sites).
    pts = xy[idx]
    size = max(2.0 * clearance, 1.0)
    origin = pts.min(axis=0)
    cell = np.floor((pts - origin) / size).astype(np.int64)
    n_cells = cell.max(axis=0) + 1
    key = cell[:, 0] * n_cells[1] + cell[:, 1]
    order = np.argsort(key, kind="stable")
    skey = key[order]
    grow = clearance + 1e-6
    for a, b in zip(walls.start, walls.end):
        lo = np.maximum(np.floor((np.minimum(a, b) - grow - origin) / size).astype(np.int64), 0)
        hi = np.minimum(np.floor((np.maximum(a, b) + grow - origin) / size).astype(np.int64), n_cells - 1)
        if np.any(hi < lo):
            continue
        cx = np.arange(lo[0], hi[0] + 1)
        start = np.searchsorted(skey, cx * n_cells[1] + lo[1], side="left")
        count = np.searchsorted(skey, cx * n_cells[1] + hi[1], side="right") - start
        near = order[np.repeat(start - np.cumsum(count) + count, count) + np.arange(count.sum())]
        near = near[keep[idx[near]]]
        d = point_segment_distance(pts[near], a, b)
        # "strictly inside" also excludes points on a wall when the clearance is zero.
        keep[idx[near]] = (d >= clearance - TOL) & (d > TOL)
    return keep


def _grid_positions(sc: "Scenario", g: float, clearance: float, walls: Walls) -> np.ndarray:
    pts = sc.boundary.array
    (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
    xs = x0 + g / 2 + g * np.arange(int(np.ceil((x1 - x0) / g)) + 1)
    ys = y0 + g / 2 + g * np.arange(int(np.ceil((y1 - y0) / g)) + 1)
    xs, ys = xs[xs < x1], ys[ys < y1]
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    xy = np.column_stack([X.ravel(), Y.ravel()])
    return xy[free_space_mask(sc, xy, clearance, walls)]


def _random_poses(sc: "Scenario", k: int, seed: int, clearance: float, walls: Walls):
    rng = np.random.default_rng(seed)
    pts = sc.boundary.array
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    out = np.empty((0, 2))
    for _ in range(1000):  # rejection sampling; each round draws enough for the remaining need
        need = k - len(out)
        if need <= 0:
            break
        cand = rng.uniform(lo, hi, size=(max(2 * need, 64), 2))
        ok = free_space_mask(sc, cand, clearance, walls) & ~never_fly_mask(sc, cand)
        out = np.vstack([out, cand[ok][:need]])
    if len(out) < k:
        raise ScenarioError("could not draw the random poses: the free space is too small", path=sc.source, key="poses.random")
    return out, rng.uniform(0.0, 2 * np.pi, size=k)


def _file_poses(sc: "Scenario", name: str, walls: Walls):
    path = Path(name)
    if not path.is_absolute():
        path = sc.base_dir / path
    key = "poses.file"
    if not path.is_file():
        raise ScenarioError(f"pose file {str(path)!r} does not exist", path=sc.source, key=key)
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ScenarioError(f"pose file {str(path)!r} has no rows", path=sc.source, key=key)
    cols = set(rows[0])
    if not {"x", "y", "yaw_deg"} <= cols:
        raise ScenarioError(f"pose file {str(path)!r} needs the columns x,y,yaw_deg (has {','.join(sorted(cols))})", path=sc.source, key=key)
    try:
        data = np.array([[float(r["x"]), float(r["y"]), float(r["yaw_deg"]), float(r.get("weight") or 1.0)] for r in rows])
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"pose file {str(path)!r}: not a number ({exc})", path=sc.source, key=key) from None
    if not np.all(np.isfinite(data)):
        raise ScenarioError(f"pose file {str(path)!r}: values must be finite", path=sc.source, key=key)
    if np.any(data[:, 3] <= 0):
        row = int(np.flatnonzero(data[:, 3] <= 0)[0]) + 2
        raise ScenarioError(f"pose file {str(path)!r} line {row}: weight must be > 0", path=sc.source, key=key)
    outside = ~free_space_mask(sc, data[:, :2], 0.0, walls)
    if outside.any():
        row = int(np.flatnonzero(outside)[0]) + 2
        raise ScenarioError(f"pose file {str(path)!r} line {row}: pose is not in the free space", path=sc.source, key=key)
    return data[:, :2], np.radians(data[:, 2]), data[:, 3]


def interest_weight(sc: "Scenario", xy: np.ndarray, weight: np.ndarray | None = None) -> np.ndarray:
    """``weight`` (default 1) of the points ``xy`` times the weight of every ``[[interest]]`` region
    holding them."""
    weight = np.ones(len(xy)) if weight is None else weight
    for region in sc.interest:
        weight = np.where(points_in_polygon(xy, region.points), weight * region.weight, weight)
    return weight


def path_weight(sc: "Scenario", xy: np.ndarray, yaw: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """``weight`` times ``[poses] path_weight`` for the poses a flight takes: within ``path_radius_m``
    of a leg of a ``[[trajectory]]`` and, for a camera that looks along the path (``yaw = "tangent"``)
    or at a fixed heading, within ``path_heading_deg`` of where it looks on that leg (``"rotate"``:
    any heading). Coverage where and as the drone flies then counts more (docs/localization.md).
    Unchanged when ``path_weight`` is 1 or the scenario has no trajectory."""
    ps = sc.pose_settings
    if ps.path_weight == 1.0 or not sc.trajectories or len(xy) == 0:
        return weight
    flown = np.zeros(len(xy), dtype=bool)
    tol = np.radians(ps.path_heading_deg)
    for tr in sc.trajectories:
        wp = np.asarray(tr.waypoints, dtype=float)
        for a, b in zip(wp[:-1], wp[1:]):
            near = point_segment_distance(xy, a, b) <= ps.path_radius_m
            if tr.yaw == "rotate":
                flown |= near
                continue
            look = math.atan2(b[1] - a[1], b[0] - a[0]) if tr.yaw == "tangent" else math.radians(tr.yaw_deg)
            off = np.abs((yaw - look + np.pi) % (2 * np.pi) - np.pi)
            flown |= near & (off <= tol + 1e-12)
    return np.where(flown, weight * ps.path_weight, weight)


def make_poses(sc: "Scenario", walls: Walls | None = None) -> Poses:
    """Generate the scenario's poses (grid, random or file) and weight them by the interest regions
    (``walls``: the scenario's, when known)."""
    _check_size(sc)
    walls = make_walls(sc) if walls is None else walls
    ps = sc.pose_settings
    weight = None
    if ps.file is not None:
        xy, yaw, weight = _file_poses(sc, ps.file, walls)
    elif ps.random is not None:
        xy, yaw = _random_poses(sc, ps.random, ps.seed, ps.clearance_m, walls)
    else:
        pos = _grid_positions(sc, ps.grid_m, ps.clearance_m, walls)
        h = ps.headings
        xy = np.repeat(pos, h, axis=0)
        yaw = np.tile(2 * np.pi * np.arange(h) / h, len(pos))
    if len(xy) == 0:
        raise ScenarioError("no pose is left after the clearance rule (lower poses.clearance_m or poses.grid_m)", path=sc.source, key="poses")
    weight = np.ones(len(xy)) if weight is None else weight
    if any(z.kind == "never_fly" for z in sc.zones):
        keep = ~never_fly_mask(sc, xy)  # the drone never flies there: those poses do not exist
        if not keep.any():
            raise ScenarioError("no pose is left outside the never-fly zones", path=sc.source, key="zone")
        xy, yaw, weight = xy[keep], yaw[keep], weight[keep]
    weight = interest_weight(sc, xy, weight)
    weight = path_weight(sc, xy, yaw, weight)
    for i, z in enumerate(sc.zones):
        if z.kind == "must_cover" and not points_in_polygon(xy, z.points).any():
            raise ScenarioError("must-cover zone contains no pose (outside the free space or inside a never-fly zone)",
                                path=sc.source, key=f"zone[{i}]")
    return Poses.from_arrays(xy, yaw, weight)
