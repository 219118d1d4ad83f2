"""The raster route of a DXF drawing: its lines drawn into a grid of cells, then read as a map.

When the vector route (:mod:`.dxf`) finds no closed room — walls that stop short of each other by
more than ``gap_m``, doorways left open, two-line walls whose lines never meet — or an outline it
calls doubtful, the same segments are drawn into cells of ``res`` (5 cm by default: a gap narrower
than a cell closes) and the free space is read as a ROS map is (:func:`.rosmap.grid_plan`): the
largest free region that does not reach the drawing's edge is the floor, its outline the boundary,
every hole in it (wall bands, columns, furniture on the chosen layers) an obstacle. Cells under an
unmountable layer's lines (windows, doors) are no wall: the edges along them take no marker.
"""
from __future__ import annotations

import math

import numpy as np

from markeropt.io.importers.plan import Plan
from markeropt.io.importers.rosmap import grid_plan

__all__ = ["RASTER_M", "rasterise", "raster_plan"]

#: The raster route's cell, m.
RASTER_M = 0.05
#: At most this many cells: a larger drawing is drawn with coarser cells (said in a note).
MAX_CELLS = 30_000_000


def rasterise(segs: np.ndarray, res: float, pad: int = 2) -> tuple[np.ndarray, tuple[float, float]]:
    """Which cells of a grid of ``res`` over the segments' box (``pad`` free cells around it) each
    segment passes through, as (index of the segment or −1, shape (rows, cols), rows bottom to top),
    and the grid's lower-left corner. Every segment is sampled every res/3, so its cells form an
    8-connected chain: a 4-connected free region cannot cross it."""
    segs = np.asarray(segs, dtype=float).reshape(-1, 2, 2)
    # half a cell off the drawing's corner: a line on a round coordinate runs along the middle of its
    # cells, so the floor is inset by half a cell on every side alike
    lo = segs.reshape(-1, 2).min(axis=0) - (pad + 0.5) * res
    hi = segs.reshape(-1, 2).max(axis=0) + pad * res
    cols, rows = (np.ceil((hi - lo) / res).astype(int) + 1)
    a, d = segs[:, 0], segs[:, 1] - segs[:, 0]
    n = np.maximum(2, np.ceil(np.hypot(d[:, 0], d[:, 1]) / (res / 3.0)).astype(int) + 1)
    owner = np.repeat(np.arange(len(segs)), n)
    first = np.repeat(np.cumsum(n) - n, n)  # each sample's rank along its segment, 0 … n − 1
    t = (np.arange(len(owner)) - first) / (n[owner] - 1.0)
    pts = a[owner] + t[:, None] * d[owner]
    c = np.clip(((pts[:, 0] - lo[0]) / res).astype(int), 0, cols - 1)
    r = np.clip(((pts[:, 1] - lo[1]) / res).astype(int), 0, rows - 1)
    grid = np.full((rows, cols), -1, dtype=np.int64)
    grid[r, c] = owner  # a cell two segments share keeps one of them
    return grid, (float(lo[0]), float(lo[1]))


def raster_plan(segs: np.ndarray, mountable: np.ndarray, path, *, res: float = RASTER_M, seed_xy=None,
                tolerance_m: float | None = None) -> tuple[Plan, float]:
    """The plan of the drawing's segments read as a raster of ``res`` (module docstring), and the cell
    used (coarser than ``res`` when the drawing would need more than :data:`MAX_CELLS` cells)."""
    segs = np.asarray(segs, dtype=float).reshape(-1, 2, 2)
    span = np.ptp(segs.reshape(-1, 2), axis=0)
    cells = float(np.prod(span / res + 5))
    if cells > MAX_CELLS:
        res = res * math.sqrt(cells / MAX_CELLS)
    grid, (x0, y0) = rasterise(segs, res)
    drawn = grid >= 0
    wall = drawn & np.asarray(mountable, dtype=bool)[np.maximum(grid, 0)]
    # simplified within half a cell: a wall one cell thick keeps its two faces square
    tol = res / 2.0 if tolerance_m is None else tolerance_m
    plan = grid_plan(~drawn, wall, res, (x0, y0, 0.0), tolerance_m=tol, seed_xy=seed_xy, path=path,
                     source=f"the drawing rasterised at {100 * res:g} cm", outside=seed_xy is None)
    return plan, res
