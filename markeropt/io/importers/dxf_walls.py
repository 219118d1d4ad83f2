"""The thin walls of an imported DXF plan and the unmountable stretches of its polygons' edges.

Lines that bound no face, and lines between two chosen rooms, are thin walls (merged back into one
wall per run of a drawn segment); everything outside the outline is dropped. Entities on
``unmountable_layers`` (windows, doors, glass) block sight but take no marker: where such a segment
lies on an edge of the outline or an obstacle, that stretch of the edge becomes an unmountable edge;
elsewhere it is an unmountable thin wall.
"""
from __future__ import annotations

from collections import defaultdict

import numpy as np

from markeropt.model.geometry import points_in_polygon
from markeropt.io.importers.arrangement import Arrangement
from markeropt.io.importers.dxf_outline import near_outline
from markeropt.io.importers.plan import PlanPolygon, PlanWall

__all__ = ["plan_polygon", "thin_walls"]


def plan_polygon(points, desc, stretches, snap_m) -> PlanPolygon:
    """A plan polygon whose edges are split where unmountable ``stretches`` lie on them."""
    pts, bad = _split_unmountable(points, stretches, snap_m)
    return PlanPolygon(tuple(pts), bad, desc)


def thin_walls(arr: Arrangement, chosen: set, descs, stretches, polygons, outline, snap_m) -> tuple[list, int]:
    """Thin walls: loose edges and edges between two chosen rooms, merged back per source segment, and the
    unmountable stretches on no polygon edge; with the count of segments dropped outside the outline."""
    in_region = [e for e in np.flatnonzero(arr.alive) if arr.face[2 * e] in chosen and arr.face[2 * e + 1] in chosen]
    rest = _merge_edges(arr, sorted(set(arr.loose) | set(int(e) for e in in_region)), descs)
    return _thin_walls(rest, stretches, polygons, outline, snap_m)


def _merge_edges(arr, edges, descs):
    """(a, b, desc) per run of collinear, consecutive edges from the same drawn segment."""
    by_src = defaultdict(list)
    for e in edges:
        by_src[int(arr.src[e])].append(e)
    out = []
    for s in sorted(by_src):
        es = by_src[s]
        P = arr.V[arr.E[es]]  # (k, 2, 2)
        d = P[0, 1] - P[0, 0]
        d = d / np.hypot(*d)
        t = P @ d  # (k, 2)
        order = np.argsort(t.min(axis=1))
        run = None
        for k in order:
            lo_, hi_ = sorted(t[k])
            pa, pb = (P[k, 0], P[k, 1]) if t[k, 0] <= t[k, 1] else (P[k, 1], P[k, 0])
            if run is not None and abs(lo_ - run[3]) <= 1e-9:
                run = (run[0], pb, run[2], hi_)
            else:
                if run is not None:
                    out.append((run[0], run[1], descs[s]))
                run = (pa, pb, lo_, hi_)
        out.append((run[0], run[1], descs[s]))
    return out


def _split_unmountable(pts, stretches, snap):
    """Split the polygon's edges where unmountable segments lie on them; return points, unmountable edges."""
    out, bad = [], []
    n = len(pts)
    for i in range(n):
        a, b = pts[i], pts[(i + 1) % n]
        d = b - a
        L = float(np.hypot(*d))
        u = d / L
        cuts = []
        for p, q in stretches:
            # on the edge's line, within snap?
            dp, dq = p - a, q - a
            if abs(u[0] * dp[1] - u[1] * dp[0]) > snap or abs(u[0] * dq[1] - u[1] * dq[0]) > snap:
                continue
            t0, t1 = sorted((float(dp @ u), float(dq @ u)))
            t0, t1 = max(t0, 0.0), min(t1, L)
            if t1 - t0 > snap:
                cuts.append((t0, t1))
        ts = sorted({0.0, L, *[t for c in cuts for t in c]})
        ts = [t for k, t in enumerate(ts) if k == 0 or t - ts[k - 1] > snap]
        ts[-1] = L
        for t_lo, t_hi in zip(ts[:-1], ts[1:]):
            mid = 0.5 * (t_lo + t_hi)
            if any(c0 - snap <= mid <= c1 + snap for c0, c1 in cuts):
                bad.append(len(out))
            out.append(tuple(map(float, a + t_lo * u)))
    return out, tuple(bad)


def _thin_walls(rest, stretches, polygons, outline, snap_m) -> tuple[list, int]:
    """Thin walls: the open segments (mountable) and unmountable stretches that lie on no edge of the
    outline or an obstacle, and inside the outline; with the count of segments dropped outside it."""
    edges = [(np.array(poly.points[i]), np.array(poly.points[(i + 1) % len(poly.points)])) for poly in polygons
             for i in range(len(poly.points))]

    def on_edge(a, b):
        for p, q in edges:
            d = q - p
            u = d / np.hypot(*d)
            if all(abs(u[0] * (r - p)[1] - u[1] * (r - p)[0]) <= snap_m and -snap_m <= (r - p) @ u <= np.hypot(*d) + snap_m for r in (a, b)):
                return True
        return False

    walls, dropped = [], 0
    for a, b, desc in [(a, b, d) for a, b, d in rest] + [(a, b, "unmountable") for a, b in stretches]:
        if on_edge(a, b):
            continue
        inside = points_in_polygon(np.array([a, b]), outline)
        if not inside.all() and not all(near_outline(r, outline, snap_m) or ins for r, ins in zip((a, b), inside)):
            dropped += 1
            continue
        walls.append(PlanWall(tuple(map(float, a)), tuple(map(float, b)), desc != "unmountable", desc))
    return walls, dropped
