"""Plane geometry on numpy arrays: polygons, segments, rotations.

Plain functions over arrays of shape ``(..., 2)``; nothing here knows about scenarios.
All functions accept a single point as well as an array of points.
"""
from __future__ import annotations

import numpy as np

__all__ = [
    "cross2",
    "signed_area",
    "polygon_edges",
    "points_in_polygon",
    "point_segment_distance",
    "segments_intersect",
    "segments_intersect_matrix",
    "any_segments_intersect",
    "polygon_is_simple",
    "rotate",
    "path_enters_polygon",
]

#: Absolute tolerance (metres) used for geometric comparisons throughout the package (docs/reference/visibility.md).
TOL = 1e-9


def cross2(a, b):
    """z-component of the cross product of 2-vectors, broadcast over leading axes."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def signed_area(points) -> float:
    """Shoelace area of a closed polygon: positive when it winds counter-clockwise."""
    p = np.asarray(points, dtype=float)
    return 0.5 * float(np.sum(cross2(p, np.roll(p, -1, axis=0))))


def polygon_edges(points) -> tuple[np.ndarray, np.ndarray]:
    """Edges of a closed polygon: edge i runs from ``points[i]`` to ``points[(i+1) % n]``."""
    p = np.asarray(points, dtype=float)
    return p, np.roll(p, -1, axis=0)


def points_in_polygon(xy, polygon) -> np.ndarray:
    """Even-odd test: True where a point is inside ``polygon`` (points on an edge: unspecified).

    Vectorised over points; loops over the polygon's edges, which are few.
    """
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    x, y = xy[:, 0], xy[:, 1]
    inside = np.zeros(len(xy), dtype=bool)
    a, b = polygon_edges(polygon)
    for (x1, y1), (x2, y2) in zip(a, b):
        straddles = (y1 > y) != (y2 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        inside ^= straddles & (x < x_cross)
    return inside


def point_segment_distance(xy, a, b) -> np.ndarray:
    """Euclidean distance from each point in ``xy`` (N, 2) to the segment a–b."""
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    a = np.asarray(a, dtype=float)
    d = np.asarray(b, dtype=float) - a
    dd = float(d @ d)
    t = np.zeros(len(xy)) if dd == 0.0 else np.clip((xy - a) @ d / dd, 0.0, 1.0)
    return np.hypot(*(xy - a - t[:, None] * d).T)


def segments_intersect(p1, p2, q1, q2, tol: float = TOL) -> bool:
    """True when closed segments p1–p2 and q1–q2 share a point (touching counts)."""
    p1, p2, q1, q2 = (np.asarray(v, dtype=float) for v in (p1, p2, q1, q2))
    d1 = cross2(q2 - q1, p1 - q1)
    d2 = cross2(q2 - q1, p2 - q1)
    d3 = cross2(p2 - p1, q1 - p1)
    d4 = cross2(p2 - p1, q2 - p1)
    if ((d1 > tol and d2 < -tol) or (d1 < -tol and d2 > tol)) and (
        (d3 > tol and d4 < -tol) or (d3 < -tol and d4 > tol)
    ):
        return True

    def on_segment(a, b, c, d):  # c collinear with a–b (|d| small) and within its box
        return abs(d) <= tol and (
            min(a[0], b[0]) - tol <= c[0] <= max(a[0], b[0]) + tol
            and min(a[1], b[1]) - tol <= c[1] <= max(a[1], b[1]) + tol
        )

    return (
        on_segment(q1, q2, p1, d1)
        or on_segment(q1, q2, p2, d2)
        or on_segment(p1, p2, q1, d3)
        or on_segment(p1, p2, q2, d4)
    )


def segments_intersect_matrix(p1, p2, q1, q2, tol: float = TOL) -> np.ndarray:
    """(n, m) bool: closed segment ``p1[i]–p2[i]`` shares a point with ``q1[j]–q2[j]`` (touching counts).

    The test of :func:`segments_intersect` for every pair at once, vectorised (same tolerances).
    """
    p1, p2, q1, q2 = (np.atleast_2d(np.asarray(v, dtype=float)) for v in (p1, p2, q1, q2))
    P1, P2 = p1[:, None, :], p2[:, None, :]
    Q1, Q2 = q1[None, :, :], q2[None, :, :]
    d1 = cross2(Q2 - Q1, P1 - Q1)
    d2 = cross2(Q2 - Q1, P2 - Q1)
    d3 = cross2(P2 - P1, Q1 - P1)
    d4 = cross2(P2 - P1, Q2 - P1)
    proper = (((d1 > tol) & (d2 < -tol)) | ((d1 < -tol) & (d2 > tol))) & (((d3 > tol) & (d4 < -tol)) | ((d3 < -tol) & (d4 > tol)))

    def on_segment(a, b, c, d):  # c collinear with a–b (|d| small) and within its box
        return (np.abs(d) <= tol) & np.all((np.minimum(a, b) - tol <= c) & (c <= np.maximum(a, b) + tol), axis=-1)

    return proper | on_segment(Q1, Q2, P1, d1) | on_segment(Q1, Q2, P2, d2) | on_segment(P1, P2, Q1, d3) | on_segment(P1, P2, Q2, d4)


def any_segments_intersect(p1, p2, q1, q2, tol: float = TOL, *, chunk: int = 2_000_000) -> bool:
    """True when some segment ``p1[i]–p2[i]`` meets some ``q1[j]–q2[j]``: :func:`segments_intersect_matrix`
    in row blocks of about ``chunk`` pairs, so large plans (thousands of walls) are checked in seconds."""
    p1, p2 = np.atleast_2d(np.asarray(p1, dtype=float)), np.atleast_2d(np.asarray(p2, dtype=float))
    m = len(np.atleast_2d(q1))
    if len(p1) == 0 or m == 0:
        return False
    step = max(1, chunk // m)
    return any(segments_intersect_matrix(p1[i:i + step], p2[i:i + step], q1, q2, tol).any() for i in range(0, len(p1), step))


def polygon_is_simple(points) -> bool:
    """True when no two non-adjacent edges of the closed polygon touch (all edge pairs, vectorised)."""
    a, b = polygon_edges(points)
    n = len(a)
    step = max(1, 2_000_000 // max(n, 1))
    j = np.arange(n)
    for i0 in range(0, n, step):
        i = np.arange(i0, min(n, i0 + step))
        hit = segments_intersect_matrix(a[i], b[i], a, b)
        # an edge with itself or its neighbours shares a vertex by construction
        adjacent = (np.abs(i[:, None] - j[None, :]) <= 1) | (np.abs(i[:, None] - j[None, :]) == n - 1)
        if (hit & ~adjacent).any():
            return False
    # Adjacent edges folding back onto each other (a spike) also make the outline non-simple.
    u, v = b - a, np.roll(b - a, -1, axis=0)
    fold = (np.abs(cross2(u, v)) <= TOL * np.maximum(1.0, np.hypot(*u.T) * np.hypot(*v.T))) & (np.einsum("ij,ij->i", u, v) < 0)
    return not fold.any()


def rotate(v, angle):
    """Rotate 2-vectors ``v`` (..., 2) counter-clockwise by ``angle`` (radians, broadcast)."""
    v = np.asarray(v, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


def path_enters_polygon(waypoints, polygon) -> tuple[int, str] | None:
    """Where the polyline through ``waypoints`` enters the interior of ``polygon``: ``(i, "waypoint")``
    when waypoint i is inside, ``(i, "leg")`` when the straight leg from waypoint i to i + 1 passes
    through it; None when it stays outside (touching the polygon's edge is allowed).

    Exact: each leg is cut where it crosses the polygon's edge lines, and the midpoint of every piece
    is tested, so a leg that crosses a corner of the zone between two outside waypoints is found.
    """
    a, b = polygon_edges(polygon)

    def strictly_inside(xy):  # on the zone's edge is outside (the even-odd test leaves it unspecified)
        on_edge = np.any([point_segment_distance(xy, p, q) <= TOL for p, q in zip(a, b)], axis=0)
        return points_in_polygon(xy, polygon) & ~on_edge

    wp = np.asarray(waypoints, dtype=float)
    inside = strictly_inside(wp)
    if inside.any():
        return int(np.flatnonzero(inside)[0]), "waypoint"
    e = b - a
    for i, (p, q) in enumerate(zip(wp[:-1], wp[1:])):
        d = q - p
        den = d[0] * e[:, 1] - d[1] * e[:, 0]  # cross(d, e) per edge
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((a[:, 0] - p[0]) * e[:, 1] - (a[:, 1] - p[1]) * e[:, 0]) / den
        t = np.unique(np.concatenate([[0.0, 1.0], t[np.isfinite(t) & (t > 0) & (t < 1)]]))
        mid = p + ((t[:-1] + t[1:]) / 2)[:, None] * d
        if len(mid) and strictly_inside(mid).any():
            return i, "leg"
    return None
