"""Scenario checks at load: what parses but would be wrong — walls counted twice or hidden, regions outside
the room, an edge margin that leaves no slot (docs/reference/scenario_file.md, "Notes").

Errors are one :class:`~markeropt.errors.ScenarioError` naming the key; doubtful but usable geometry
is one warning line on the ``markeropt`` logger.
"""
from __future__ import annotations

import logging

import numpy as np

from markeropt.errors import ScenarioError
from markeropt.model.geometry import point_segment_distance, points_in_polygon, signed_area
from markeropt.model.scenario import Scenario
from markeropt.site.site import site_of

__all__ = ["check_geometry", "check_slots"]


def _collinear_overlap(a1, a2, b1, b2, *, same=False, skip=None):
    """The first pair (i, j) of segments ``a[i]`` and ``b[j]`` lying on one line and sharing a stretch
    longer than the tolerance (``same``: a and b are one list, pairs i < j; ``skip[i]``: an index of b
    that a[i] is not compared with — itself); None if there is none."""
    a1, a2, b1, b2 = (np.asarray(v, dtype=float).reshape(-1, 2) for v in (a1, a2, b1, b2))
    if not len(a1) or not len(b1):
        return None
    step = max(1, 2_000_000 // len(b1))
    for s0 in range(0, len(a1), step):
        p, q = a1[s0:s0 + step, None, :], a2[s0:s0 + step, None, :]
        d = q - p
        L = np.hypot(d[..., 0], d[..., 1])
        u = d / L[..., None]
        off = lambda x: (x[None, :, 0] - p[..., 0]) * u[..., 1] - (x[None, :, 1] - p[..., 1]) * u[..., 0]  # noqa: E731
        along = lambda x: (x[None, :, 0] - p[..., 0]) * u[..., 0] + (x[None, :, 1] - p[..., 1]) * u[..., 1]  # noqa: E731
        on_line = (np.abs(off(b1)) <= 1e-7) & (np.abs(off(b2)) <= 1e-7)
        t1, t2 = along(b1), along(b2)
        shared = np.minimum(L, np.maximum(t1, t2)) - np.maximum(0.0, np.minimum(t1, t2))
        hit = on_line & (shared > 1e-6)
        if same:
            i = np.arange(s0, s0 + len(p))[:, None]
            hit &= np.arange(len(b1))[None, :] > i
        if skip is not None:
            hit &= np.arange(len(b1))[None, :] != np.asarray(skip)[s0:s0 + len(p), None]
        if hit.any():
            i, j = np.argwhere(hit)[0]
            return int(i) + s0, int(j)
    return None


def _warn(path, key, problem) -> None:
    """A scenario that loads but is probably not what was meant: one line on the ``markeropt`` logger."""
    logging.getLogger("markeropt").warning(f"warning: {': '.join(str(x) for x in (path, key) if x)}: {problem}")


def _inner_point(arr: np.ndarray) -> np.ndarray:
    """A point inside the polygon ``arr``, 1 µm in from the middle of its longest edge (the vertices'
    mean, which catches a duplicate, lies outside a non-convex polygon and may sit in a neighbour)."""
    d = np.roll(arr, -1, axis=0) - arr
    e = int(np.argmax(np.hypot(d[:, 0], d[:, 1])))
    ccw = signed_area(arr) > 0
    n = np.array([-d[e, 1], d[e, 0]]) / max(float(np.hypot(*d[e])), 1e-300)  # left of the edge
    return arr[e] + d[e] / 2 + (1 if ccw else -1) * 1e-6 * n


def _strictly_inside(pts, poly) -> np.ndarray:
    """Points inside ``poly`` and farther than 1e-7 m from its edges (the distances of
    :func:`~markeropt.model.geometry.point_segment_distance`, to all edges at once)."""
    arr = np.asarray(poly, dtype=float)
    pts = np.atleast_2d(np.asarray(pts, dtype=float))
    inside = points_in_polygon(pts, arr)
    d = np.roll(arr, -1, axis=0) - arr
    dd = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    idx = np.flatnonzero(inside)
    step = max(1, 1_000_000 // max(len(arr), 1))
    for s0 in range(0, len(idx), step):
        k = idx[s0:s0 + step]
        rx, ry = pts[k, None, 0] - arr[None, :, 0], pts[k, None, 1] - arr[None, :, 1]  # (k, edges)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(dd > 0.0, np.clip((rx * d[:, 0] + ry * d[:, 1]) / dd, 0.0, 1.0), 0.0)
        inside[k] = (np.hypot(rx - t * d[:, 0], ry - t * d[:, 1]) > 1e-7).all(axis=1)
    return inside


def _bbox(arr) -> np.ndarray:
    a = np.asarray(arr, dtype=float).reshape(-1, 2)
    return np.r_[a.min(axis=0), a.max(axis=0)]


def _boxes_meet(A, B) -> np.ndarray:
    """(len(A), len(B)): whether the boxes [xmin, ymin, xmax, ymax] share a point; a point strictly inside a
    polygon lies in its box, so pairs whose boxes do not meet need no test."""
    return ((A[:, None, 0] <= B[None, :, 2]) & (B[None, :, 0] <= A[:, None, 2])
            & (A[:, None, 1] <= B[None, :, 3]) & (B[None, :, 1] <= A[:, None, 3]))


def check_geometry(sc: Scenario, path) -> None:
    """What loads but would be wrong (docs/reference/scenario_file.md, "Notes"): a mountable thin wall
    that duplicates or overlaps another, or a thin wall that lies along an edge of the outline or of an obstacle, is an error;
    overlapping obstacles, a thin wall through an obstacle and an interest region partly outside the
    room are warnings; an interest region wholly outside the room is an error."""
    thin = sc.thin_walls
    ta, tb = np.array([w.start for w in thin]).reshape(-1, 2), np.array([w.end for w in thin]).reshape(-1, 2)
    # two unmountable walls on top of each other change nothing; a mountable one counted twice doubles
    # its slots, and one on an unmountable wall has its markers hidden by it
    mount = np.flatnonzero([w.mountable for w in thin])
    hit = _collinear_overlap(ta[mount], tb[mount], ta, tb, skip=mount)
    if hit is not None:
        i, j = sorted((int(mount[hit[0]]), hit[1]))
        same = {tuple(thin[i].start), tuple(thin[i].end)} == {tuple(thin[j].start), tuple(thin[j].end)}
        raise ScenarioError(f"{'duplicates' if same else 'overlaps'} wall[{i}] (a wall counted twice doubles its slots)",
                            path=path, key=f"wall[{j}]")
    for name, polys in (("boundary", (sc.boundary,)), ("obstacle", sc.obstacles)):
        for k, poly in enumerate(polys):
            a = poly.array
            hit = _collinear_overlap(ta, tb, a, np.roll(a, -1, axis=0))
            if hit is not None:
                i, e = hit
                what = "the boundary" if name == "boundary" else f"obstacle[{k}]"
                raise ScenarioError(f"lies along edge {e} of {what}: that edge is already a wall (remove the [[wall]], or "
                                    f"mark the edge unmountable)", path=path, key=f"wall[{i}]")
    obs = [ob.array for ob in sc.obstacles]
    probes = [np.vstack([arr, (arr + np.roll(arr, -1, axis=0)) / 2, _inner_point(arr)[None, :]]) for arr in obs]
    boxes = np.array([_bbox(arr) for arr in obs]).reshape(-1, 4)
    for j in range(len(obs)):
        for i in np.flatnonzero(_boxes_meet(boxes[j:j + 1], boxes[:j])[0]):  # in order: the first obstacle it overlaps is named
            if _strictly_inside(probes[j], obs[i]).any() or _strictly_inside(probes[i], obs[j]).any():
                _warn(path, f"obstacle[{j}]", f"overlaps obstacle[{i}]: the faces inside their union get slots no camera sees")
                break
    t = np.linspace(0.0, 1.0, 65)[1:-1, None]
    wall_boxes = np.c_[np.minimum(ta, tb), np.maximum(ta, tb)].reshape(-1, 4)
    wall_meet = _boxes_meet(wall_boxes, boxes)
    for i, w in enumerate(thin):
        pts = np.asarray(w.start) + t * (np.asarray(w.end) - np.asarray(w.start))
        for k in np.flatnonzero(wall_meet[i]):
            if _strictly_inside(pts, obs[k]).any():
                _warn(path, f"wall[{i}]", f"runs through obstacle[{k}]: its part inside the obstacle takes slots no camera sees")
                break
    b = sc.boundary.array
    for i, region in enumerate(sc.interest):
        arr = region.array if hasattr(region, "array") else np.asarray(region.points, dtype=float)
        probe = np.vstack([arr, (arr + np.roll(arr, -1, axis=0)) / 2, arr.mean(axis=0)[None, :]])
        inside = _strictly_inside(probe, b)
        outside = ~points_in_polygon(probe, b)
        for p, q in zip(b, np.roll(b, -1, axis=0)):
            outside &= point_segment_distance(probe, p, q) > 1e-7
        if not inside.any() and not _strictly_inside(b, arr).any():
            raise ScenarioError("lies outside the boundary: it weights no pose", path=path, key=f"interest[{i}].points")
        if outside.any():
            _warn(path, f"interest[{i}]", "reaches outside the boundary (only its part inside the room weights poses)")


def check_slots(sc: Scenario, path) -> None:
    """Mountable walls, yet no slot: the edge margin is longer than half of every mountable wall."""
    walls = site_of(sc).walls
    if walls.mountable.any() and len(site_of(sc).slots) == 0:
        longest = float(walls.length[walls.mountable].max())
        raise ScenarioError(f"{sc.markers.edge_margin_m:g} m leaves no slot: the longest mountable wall is {longest:g} m, "
                            f"and a marker needs the margin at both ends (at most {longest / 2:g} m)",
                            path=path, key="markers.edge_margin_m")
