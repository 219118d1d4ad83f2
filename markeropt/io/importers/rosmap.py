"""Import a ROS ``map_server`` map: ``map.yaml`` plus its PGM/PNG occupancy grid.

The steps (see docs/user_guide.md, "Importing a plan"):

1. **Classify cells** as map_server does: with ``negate: 0`` a pixel value v ∈ [0, 255] has occupancy
   p = (255 − v)/255 (``negate: 1``: p = v/255); p > ``occupied_thresh`` is occupied, p <
   ``free_thresh`` free, anything else unknown. ``mode: raw`` uses p = v/100 instead.
2. **Free space**: the largest 4-connected free region (or the one holding ``seed_xy``). Diagonal-only
   contacts between free cells are removed first (the drone cannot pass a zero-width gap), so every
   outline is a simple polygon.
3. **Contour tracing** along the cell edges (exact, no half-cell shrink): the outer outline becomes
   the boundary, each hole (occupied or unknown cells enclosed by free space) an obstacle. Holes
   smaller than ``min_obstacle_m2`` are treated as free (sensor speckle).
4. **Simplification** with Douglas–Peucker at ``tolerance_m`` (default: one cell); a polygon that
   would then self-intersect, touch another or swallow one is simplified again at half the tolerance, down to
   the raw traced outline, which is always valid.
5. Cell coordinates become metres with ``resolution`` and ``origin`` [x, y, yaw] (the pose of the
   lower-left pixel, yaw counter-clockwise).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from markeropt.errors import ScenarioError
from markeropt.model.geometry import points_in_polygon, signed_area
from markeropt.io.importers.plan import Plan, PlanPolygon, drop_collinear

__all__ = ["read_map_yaml", "read_occupancy", "classify_cells", "trace_outlines", "simplify_closed", "grid_plan"]

_YAML_KEYS = {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"}


def read_map_yaml(path) -> dict:
    """The map_server YAML with its keys checked (``image``, ``resolution``, ``origin`` required)."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise ScenarioError("file does not exist", path=path)
    try:
        meta = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        mark = getattr(exc, "problem_mark", None)  # PyYAML's message spans lines (with a caret): say where, once
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        what = getattr(exc, "problem", None) or " ".join(str(exc).split())
        raise ScenarioError(f"not valid YAML{where}: {what}", path=path) from None
    if not isinstance(meta, dict):
        raise ScenarioError("must be a YAML mapping with image, resolution, origin", path=path)
    for k in ("image", "resolution", "origin"):
        if k not in meta:
            raise ScenarioError("is required", path=path, key=k)
    res = meta["resolution"]
    if isinstance(res, bool) or not isinstance(res, (int, float)) or not res > 0:
        raise ScenarioError(f"must be a number > 0 (metres per cell), not {res!r}", path=path, key="resolution")
    org = meta["origin"]
    if not (isinstance(org, list) and len(org) in (2, 3) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in org)):
        raise ScenarioError(f"must be [x, y, yaw], not {org!r}", path=path, key="origin")
    occ, free = float(meta.get("occupied_thresh", 0.65)), float(meta.get("free_thresh", 0.196))
    if not 0 <= free <= occ <= 1:
        raise ScenarioError(f"need 0 ≤ free_thresh ({free}) ≤ occupied_thresh ({occ}) ≤ 1", path=path, key="free_thresh")
    mode = meta.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise ScenarioError(f"must be trinary, scale or raw, not {mode!r}", path=path, key="mode")
    image = path.parent / str(meta["image"])
    if not image.is_file():
        raise ScenarioError(f"image {str(image)!r} does not exist", path=path, key="image")
    return {
        "image": image, "resolution": float(res), "origin": [float(v) for v in org] + [0.0] * (3 - len(org)),
        "negate": bool(int(meta.get("negate", 0))), "occupied_thresh": occ, "free_thresh": free, "mode": mode,
    }


def read_occupancy(image) -> np.ndarray:
    """Pixel values of a PGM/PNG map as a float array in [0, 255] (first row = top of the image)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(image) as im:
            if im.mode in ("I;16", "I;16B", "I"):
                a = np.asarray(im, dtype=float)
                a = a * (255.0 / max(float(a.max()), 1.0)) if a.max() > 255 else a
            else:
                a = np.asarray(im.convert("L"), dtype=float)
    except (OSError, UnidentifiedImageError) as exc:
        raise ScenarioError(f"cannot read the map image: {exc}", path=image) from None
    return a


def classify_cells(values: np.ndarray, meta: dict) -> np.ndarray:
    """Free-cell mask (rows bottom-up: row 0 is the image's bottom row, as map_server's origin)."""
    v = values[::-1]
    if meta["mode"] == "raw":
        p = v / 100.0
    else:
        p = v / 255.0 if meta["negate"] else (255.0 - v) / 255.0
    return p < meta["free_thresh"]


def occupied_cells(values: np.ndarray, meta: dict) -> np.ndarray:
    """Occupied-cell mask (p > ``occupied_thresh``), rows bottom-up like :func:`classify_cells`."""
    v = values[::-1]
    if meta["mode"] == "raw":
        p = v / 100.0
    else:
        p = v / 255.0 if meta["negate"] else (255.0 - v) / 255.0
    return p > meta["occupied_thresh"]


def _edge_mountable(poly: np.ndarray, region: np.ndarray, occ: np.ndarray) -> list[bool]:
    """Per edge (cell units): are most of the cells just outside the region along it occupied?

    Each edge is sampled twice per cell; a sample votes with the first of its two side cells (half a cell
    to the left, then to the right) that is not in the region: occupied or not, off the map counting as
    unknown (not occupied). All samples of all edges at once."""
    H, W = region.shape
    a, b = poly, np.roll(poly, -1, axis=0)
    d = b - a
    L = np.hypot(*d.T)
    k = np.maximum(2, np.ceil(2 * L).astype(int))
    edge = np.repeat(np.arange(len(poly)), k)
    t = (np.arange(len(edge)) - np.repeat(np.cumsum(k) - k, k) + 0.5) / k[edge]
    q = a[edge] + t[:, None] * d[edge]
    nrm = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.maximum(L, 1e-12)[:, None] * 0.5
    vote = np.zeros(len(q), bool)
    has = np.zeros(len(q), bool)
    for side in (q + nrm[edge], q - nrm[edge]):
        c, r = np.floor(side[:, 0]).astype(int), np.floor(side[:, 1]).astype(int)
        off = ~((r >= 0) & (r < H) & (c >= 0) & (c < W))
        rc, cc = np.clip(r, 0, H - 1), np.clip(c, 0, W - 1)
        out = off | ~region[rc, cc]
        now = ~has & out  # this side decides: off the map votes False, else its occupancy
        vote[now] = ~off[now] & occ[rc[now], cc[now]]
        has |= now
    n_votes = np.bincount(edge[has], minlength=len(poly))
    yes = np.bincount(edge[has & vote], minlength=len(poly))
    return [bool(n > 0 and y >= 0.5 * n) for n, y in zip(n_votes, yes)]


def _remove_saddles(free: np.ndarray) -> np.ndarray:
    """Make free cells that touch only diagonally not free, until no 2×2 block is a checkerboard."""
    free = free.copy()
    while True:
        a, b = free[:-1, :-1], free[:-1, 1:]
        c, d = free[1:, :-1], free[1:, 1:]
        s1 = a & d & ~b & ~c  # free on one diagonal only
        s2 = b & c & ~a & ~d
        if not (s1.any() or s2.any()):
            return free
        r, q = np.nonzero(s1)
        free[r, q] = False
        r, q = np.nonzero(s2)
        free[r, q + 1] = False


def trace_outlines(mask: np.ndarray) -> list[np.ndarray]:
    """Closed outlines of the True region along cell edges, in cell units (vertex (i, j) = corner).

    The region is on the left of every outline: the outer outline runs counter-clockwise, holes
    clockwise. Straight runs are merged, so only corners remain.
    """
    m = np.pad(mask, 1)
    H, W = m.shape
    nxt = {}
    # an edge with the region on its left, for every side where a True cell meets a False one
    r, c = np.nonzero(m[1:-1, 1:-1])
    r, c = r + 1, c + 1
    for dr, dc, a, b in ((-1, 0, (0, 0), (1, 0)), (1, 0, (1, 1), (0, 1)), (0, -1, (0, 1), (0, 0)), (0, 1, (1, 0), (1, 1))):
        sel = ~m[r + dr, c + dc]
        for rr, cc in zip(r[sel], c[sel]):
            start = (cc + a[0], rr + a[1])
            end = (cc + b[0], rr + b[1])
            nxt[start] = end  # saddles were removed: every corner has at most one outgoing edge
    loops, used = [], set()
    for s in nxt:
        if s in used:
            continue
        loop, p = [], s
        while p not in used:
            used.add(p)
            loop.append(p)
            p = nxt[p]
        pts = np.array(loop, dtype=float) - 1.0  # undo the padding
        # keep corners only
        d_prev = pts - np.roll(pts, 1, axis=0)
        d_next = np.roll(pts, -1, axis=0) - pts
        corner = np.abs(d_prev[:, 0] * d_next[:, 1] - d_prev[:, 1] * d_next[:, 0]) > 0
        loops.append(pts[corner])
    return loops


def _dp(points: np.ndarray, tol: float) -> np.ndarray:
    """Douglas–Peucker on an open polyline (keeps both ends)."""
    if len(points) < 3:
        return points
    a, b = points[0], points[-1]
    d = b - a
    L = math.hypot(*d)
    rel = points - a
    dist = np.hypot(*rel.T) if L == 0 else np.abs(d[0] * rel[:, 1] - d[1] * rel[:, 0]) / L
    i = int(np.argmax(dist))
    if dist[i] <= tol:
        return np.array([a, b])
    left, right = _dp(points[: i + 1], tol), _dp(points[i:], tol)
    return np.vstack([left[:-1], right])


def simplify_closed(points: np.ndarray, tol: float) -> np.ndarray:
    """Douglas–Peucker on a closed polygon, split at its two mutually farthest-apart vertices."""
    if tol <= 0 or len(points) <= 4:
        return points
    i = 0
    j = int(np.argmax(np.hypot(*(points - points[0]).T)))
    i = int(np.argmax(np.hypot(*(points - points[j]).T)))
    i, j = sorted((i, j))
    ring = np.vstack([points[i:], points[:i]])
    k = j - i
    first, second = _dp(ring[: k + 1], tol), _dp(np.vstack([ring[k:], ring[:1]]), tol)
    out = np.vstack([first[:-1], second[:-1]])
    return out if len(out) >= 3 else points


def _touching(a0, a1, b0, b1, tol=1e-9) -> np.ndarray:
    """(n, m) bool: closed segments a0[i]–a1[i] and b0[j]–b1[j] share a point (vectorised, touching counts)."""
    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    A0, A1 = a0[:, None, :], a1[:, None, :]
    B0, B1 = b0[None, :, :], b1[None, :, :]
    d1, d2 = cross(B1 - B0, A0 - B0), cross(B1 - B0, A1 - B0)
    d3, d4 = cross(A1 - A0, B0 - A0), cross(A1 - A0, B1 - A0)
    proper = (((d1 > tol) & (d2 < -tol)) | ((d1 < -tol) & (d2 > tol))) & (((d3 > tol) & (d4 < -tol)) | ((d3 < -tol) & (d4 > tol)))

    def on(p, q, c, d):  # c collinear with p–q and inside its box
        lo, hi = np.minimum(p, q) - tol, np.maximum(q, p) + tol
        return (np.abs(d) <= tol) & np.all((c >= lo) & (c <= hi), axis=-1)

    return proper | on(B0, B1, A0, d1) | on(B0, B1, A1, d2) | on(A0, A1, B0, d3) | on(A0, A1, B1, d4)


def _valid(poly, others, apart_from: int = 1) -> bool:
    """A simple polygon of non-zero area that touches none of ``others`` (bounding boxes first) and
    neither holds nor lies inside any of ``others[apart_from:]`` (the obstacles, after the outline:
    simplifying one can swallow a small one nearby without their edges meeting)."""
    if len(poly) < 3 or abs(signed_area(poly)) <= 0:
        return False
    a0, a1 = poly, np.roll(poly, -1, axis=0)
    n = len(poly)
    hit = _touching(a0, a1, a0, a1)
    i, j = np.nonzero(np.triu(hit, 1))
    if np.any((j - i > 1) & ~((i == 0) & (j == n - 1))):  # non-adjacent edges touch
        return False
    u, v = a1 - a0, np.roll(a1 - a0, -1, axis=0)
    if np.any((np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]) <= 1e-12) & (np.einsum("ij,ij->i", u, v) < 0)):
        return False  # a spike: an edge folding back onto the previous one
    if not others:
        return True
    # only the polygons whose boxes meet this one's: all boxes tested at once (a map has hundreds)
    lo, hi = poly.min(axis=0) - 1e-9, poly.max(axis=0) + 1e-9
    o_lo = np.array([o.min(axis=0) for o in others])
    o_hi = np.array([o.max(axis=0) for o in others])
    for j in np.flatnonzero(np.all((o_hi >= lo) & (o_lo <= hi), axis=1)):
        o = others[j]
        if _touching(a0, a1, o, np.roll(o, -1, axis=0)).any():
            return False
        # no edges meet: one vertex each tells whether one holds the other
        if j >= apart_from and (points_in_polygon(poly[:1], o)[0] or points_in_polygon(o[:1], poly)[0]):
            return False
    return True


def read_rosmap(path, *, tolerance_m: float | None = None, min_obstacle_m2: float | None = None, seed_xy=None,
                mount_unknown: bool = False) -> Plan:
    """Read ``map.yaml`` and its image into a :class:`~markeropt.io.importers.plan.Plan` (steps above).

    Parameters
    ----------
    path : the map_server YAML file.
    tolerance_m : Douglas–Peucker tolerance in metres; default one cell (``resolution``).
    min_obstacle_m2 : holes with a smaller area are free space; default 4 cells.
    seed_xy : (x, y) in metres, optional — a point of the free space to import (default: the largest).
    mount_unknown : by default only edges along occupied cells take markers; an edge along unknown
        cells (the edge of a laser streak, the map's border) is an unmountable wall. True: every edge
        is mountable.

    Raises
    ------
    ScenarioError
        Bad YAML keys, an unreadable image, no free space, or ``seed_xy`` not in free space.
    """
    path = Path(path)
    meta = read_map_yaml(path)
    res = meta["resolution"]
    values = read_occupancy(meta["image"])
    free = classify_cells(values, meta)
    if not free.any():
        raise ScenarioError(f"no free cell (free_thresh = {meta['free_thresh']}, negate = {int(meta['negate'])})",
                            path=path, key="free_thresh")
    return grid_plan(free, occupied_cells(values, meta), res, meta["origin"], tolerance_m=tolerance_m,
                     min_obstacle_m2=min_obstacle_m2, seed_xy=seed_xy, mount_unknown=mount_unknown,
                     source=meta["image"].name, path=path)


def grid_plan(free: np.ndarray, occ: np.ndarray, res: float, origin, *, tolerance_m: float | None = None,
              min_obstacle_m2: float | None = None, seed_xy=None, mount_unknown: bool = False, source: str = "the grid",
              path=None, outside: bool = False) -> Plan:
    """Steps 3–5 of the module docstring on a grid: ``free`` and ``occ`` (rows bottom to top, cell
    (r, c) at ``origin`` + (c, r)·``res``), the free region at ``seed_xy`` (default: the largest; with
    ``outside``, the largest that does not touch the grid's border — a drawing's surroundings), its
    outline the boundary and its holes the obstacles. Used by the map route and by DXF drawings read
    as a raster (:mod:`markeropt.io.importers.dxf`)."""
    from scipy import ndimage

    tol = res if tolerance_m is None else float(tolerance_m)
    if tol < 0:
        raise ScenarioError(f"must be ≥ 0, not {tol}", key="--tolerance")
    min_area = 4 * res * res if min_obstacle_m2 is None else float(min_obstacle_m2)
    ox, oy, oyaw = origin
    cos, sin = math.cos(oyaw), math.sin(oyaw)
    free = _remove_saddles(free)
    labels, n = ndimage.label(free)  # 4-connectivity
    if n == 0:
        raise ScenarioError("no free cell", path=path)
    if seed_xy is not None:
        dx, dy = seed_xy[0] - ox, seed_xy[1] - oy
        c, r = int(math.floor((cos * dx + sin * dy) / res)), int(math.floor((-sin * dx + cos * dy) / res))
        if not (0 <= r < free.shape[0] and 0 <= c < free.shape[1]) or labels[r, c] == 0:
            raise ScenarioError(f"({seed_xy[0]}, {seed_xy[1]}) is not in free space", path=path, key="--seed")
        keep = labels[r, c]
    else:
        sizes = np.bincount(labels.ravel())
        sizes[0] = 0
        if outside:  # the surroundings touch the border: they are no room
            sizes[np.unique(np.r_[labels[0], labels[-1], labels[:, 0], labels[:, -1]])] = 0
            if not sizes.any():
                raise ScenarioError("no enclosed free space: every free cell reaches the drawing's edge", path=path)
        keep = int(np.argmax(sizes))
    region = labels == keep
    # fill small holes: enclosed non-region components below the area limit
    holes, nh = ndimage.label(~region)
    sizes = np.bincount(holes.ravel(), minlength=nh + 1)
    border = np.unique(np.r_[holes[0], holes[-1], holes[:, 0], holes[:, -1]])
    small = np.flatnonzero(sizes * res * res < min_area)
    small = small[(small != 0) & ~np.isin(small, border)]
    region |= np.isin(holes, small)
    while True:  # removing a diagonal contact can split the region: keep the largest part
        region = _remove_saddles(region)
        labels, n = ndimage.label(region)
        if n <= 1:
            break
        region = labels == int(np.argmax(np.bincount(labels.ravel())[1:])) + 1

    loops = trace_outlines(region)
    areas = [signed_area(lp) for lp in loops]
    outer_i = int(np.argmax(areas))
    raw = [lp for lp in loops]
    order = [outer_i] + [i for i in range(len(loops)) if i != outer_i and areas[i] < 0]
    done: list[np.ndarray] = []
    for i in order:
        t = tol / res
        while True:
            simp = np.array(drop_collinear(simplify_closed(raw[i], t), 1e-9))
            if t == 0 or _valid(simp, done):
                break
            t = t / 2 if t > 1e-3 else 0.0
        done.append(simp)

    def to_world(p):
        x, y = p[:, 0] * res, p[:, 1] * res
        return np.stack([ox + cos * x - sin * y, oy + sin * x + cos * y], axis=1)

    def bad_edges(p):
        if mount_unknown:
            return ()
        return tuple(i for i, ok in enumerate(_edge_mountable(p, region, occ)) if not ok)

    boundary = PlanPolygon(tuple(map(tuple, to_world(done[0]).tolist())), bad_edges(done[0]),
                           f"outline of the free space in {source}")
    obstacles = tuple(PlanPolygon(tuple(map(tuple, to_world(p[::-1]).tolist())), bad_edges(p[::-1]), f"hole {k} in the free space")
                      for k, p in enumerate(done[1:]))
    n_bad = len(boundary.unmountable) + sum(len(o.unmountable) for o in obstacles)
    n_all = len(boundary.points) + sum(len(o.points) for o in obstacles)
    notes = (f"{len(obstacles)} obstacles, simplified at {tol:g} m", f"holes under {min_area:g} m² treated as free",
             f"{n_bad} of {n_all} edges unmountable: along unknown or free cells, not occupied ones"
             + (" (pass --mount-unknown to mount on every edge)" if n_bad else "") if not mount_unknown
             else "every edge mountable (--mount-unknown)")
    return Plan(boundary, obstacles, (), notes)
