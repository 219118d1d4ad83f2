"""Culling for the visibility kernel: which walls can matter to which positions, and the kernel's tasks.

With a finite range, positions are bucketed into a uniform grid and each cell only considers the
walls within the camera's reach — a wall farther away can neither be seen nor cast a shadow on what
is seen (docs/scaling.md). Culling never changes a result, only its cost.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from markeropt.site.poses import Poses

__all__ = ["camera_reach", "wall_cells", "kernel_tasks", "CULL_MARGIN_M", "CELL_FRACTION", "CHUNK_ELEMENTS"]

#: Elements (pairs × walls) processed at once by the kernel: bounds memory on large sites.
CHUNK_ELEMENTS = 4_000_000

#: Slack (m) added to the camera's reach when culling walls: far larger than every tolerance above.
CULL_MARGIN_M = 1e-3

#: Side of a culling cell as a share of the camera's reach: smaller cells cull more walls, cost more cells.
CELL_FRACTION = 0.5


def camera_reach(sc) -> float:
    """How far (m) from its position a camera can see a marker, whatever the heading (inf: unlimited)."""
    cam = sc.camera
    if not np.isfinite(cam.range_m):
        return math.inf
    return cam.range_m if cam.range_model == "disc" else cam.range_m * math.hypot(1.0, cam.half_fov_tan)


def wall_cells(positions: np.ndarray, walls_start: np.ndarray, walls_end: np.ndarray, radius: float):
    """Spatial index: bucket positions into a uniform grid and list the walls that may matter to each.

    A wall is listed for a cell when its bounding box, grown by ``radius``, meets the cell: every wall
    within ``radius`` of a position of the cell is listed (perhaps a few more). Returns a list of
    (position indices, wall indices), one per occupied cell, both sorted; one cell with every wall
    when ``radius`` is infinite (culling is then a no-op).
    """
    n, L = len(positions), len(walls_start)
    if not np.isfinite(radius) or n == 0 or L == 0:
        return [(np.arange(n), np.arange(L))]
    size = CELL_FRACTION * radius
    origin = positions.min(axis=0)
    cxy = np.floor((positions - origin) / size).astype(np.int64)
    nx, ny = int(cxy[:, 0].max()) + 1, int(cxy[:, 1].max()) + 1
    key = cxy[:, 0] * ny + cxy[:, 1]
    by_cell = np.argsort(key, kind="stable")
    cells, first = np.unique(key[by_cell], return_index=True)
    bounds = np.append(first, n)
    # the cells each wall's grown box covers, clipped to the grid
    lo = np.floor((np.minimum(walls_start, walls_end) - radius - origin) / size).astype(np.int64)
    hi = np.floor((np.maximum(walls_start, walls_end) + radius - origin) / size).astype(np.int64)
    lo, hi = np.maximum(lo, 0), np.minimum(hi, [nx - 1, ny - 1])
    span = np.maximum(hi - lo + 1, 0)
    count = span[:, 0] * span[:, 1]
    wall = np.repeat(np.arange(L), count)
    within = np.arange(len(wall)) - np.repeat(np.cumsum(count) - count, count)
    h = np.maximum(span[wall, 1], 1)
    wkey = (lo[wall, 0] + within // h) * ny + lo[wall, 1] + within % h
    occupied = np.isin(wkey, cells)
    wall, wkey = wall[occupied], wkey[occupied]
    order = np.lexsort((wall, wkey))
    wall, wkey = wall[order], wkey[order]
    wb = np.searchsorted(wkey, np.append(cells, np.iinfo(np.int64).max))
    return [(np.sort(by_cell[bounds[i] : bounds[i + 1]]), wall[wb[i] : wb[i + 1]]) for i in range(len(cells))]


def kernel_tasks(sc, poses: "Poses", cull: bool, n_workers: int) -> list:
    """Cut the positions into blocks of about ``CHUNK_ELEMENTS`` pair × wall elements, per culling cell,
    and the blocks into tasks (enough for ``n_workers``; grouping never changes a result)."""
    faces, walls = sc.faces, sc.walls
    n_pos = len(poses.positions)
    by_pos = np.argsort(poses.position, kind="stable")
    pos_ptr = np.searchsorted(poses.position[by_pos], np.arange(n_pos + 1))
    radius = camera_reach(sc) + sc.los.corner_clearance_m + CULL_MARGIN_M if cull else math.inf
    per_wall = np.bincount(faces.wall, minlength=len(walls))
    blocks, sizes = [], []
    for ids, wall_idx in wall_cells(poses.positions, walls.start, walls.end, radius):
        F = int(per_wall[wall_idx].sum())
        if F == 0 or len(ids) == 0:
            continue
        step = max(1, CHUNK_ELEMENTS // max(1, F * len(wall_idx)))
        whole = len(wall_idx) == len(walls)
        for c0 in range(0, len(ids), step):
            sel = ids[c0 : c0 + step]
            count = pos_ptr[sel + 1] - pos_ptr[sel]
            j = np.repeat(pos_ptr[sel], count) + np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
            k = by_pos[j]
            ptr = np.concatenate([[0], np.cumsum(count)])
            blocks.append((None if whole else wall_idx, poses.positions[sel], ptr, k, poses.xy[k], poses.yaw[k]))
            sizes.append(len(sel) * F * len(wall_idx))
    # tasks of at least CHUNK_ELEMENTS, about four per worker (load balance)
    target = max(CHUNK_ELEMENTS, sum(sizes) // (4 * n_workers) + 1)
    tasks, cur, acc = [], [], 0
    for b, s in zip(blocks, sizes):
        cur.append(b)
        acc += s
        if acc >= target:
            tasks.append(cur)
            cur, acc = [], 0
    if cur:
        tasks.append(cur)
    return tasks

