"""The thin walls of an imported DXF plan and the unmountable stretches of its polygons' edges.

Lines that bound no face, and lines between two chosen rooms, are thin walls (merged back into one
wall per run of a drawn segment); everything outside the outline is dropped. Entities on
``unmountable_layers`` (windows, doors, glass) take part in the arrangement like walls but take no
marker: where such a segment lies on an edge of the outline or an obstacle, that stretch of the edge
becomes an unmountable edge; elsewhere it is an unmountable thin wall.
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


def thin_walls(arr: Arrangement, chosen: set, descs, mountable, polygons, outline, snap_m) -> tuple[list, int]:
    """Thin walls: loose edges and edges between two chosen rooms, merged back per source segment — unmountable
    where the segment came from an unmountable layer —, and inside the outline; with the count of segments
    dropped outside it."""
    in_region = [e for e in np.flatnonzero(arr.alive) if arr.face[2 * e] in chosen and arr.face[2 * e + 1] in chosen]
    rest = _merge_edges(arr, sorted(set(arr.loose) | set(int(e) for e in in_region)))
    return _thin_walls(rest, descs, mountable, polygons, outline, snap_m)


def _merge_edges(arr, edges):
    """(a, b, source segment) per run of collinear, consecutive edges from the same drawn segment."""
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
                    out.append((run[0], run[1], s))
                run = (pa, pb, lo_, hi_)
        out.append((run[0], run[1], s))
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


def _thin_walls(rest, descs, mountable, polygons, outline, snap_m) -> tuple[list, int]:
    """The merged segments that lie on no edge of the outline or an obstacle, and inside the outline (an end
    within ``snap_m`` of it counts, pulled just inside so the scenario's strict test holds); with the count of
    segments dropped outside it."""
    if not rest:
        return [], 0
    A = np.array([a for a, _, _ in rest], float)
    B = np.array([b for _, b, _ in rest], float)
    on = _on_polygon_edge(A, B, polygons, snap_m)
    ends = np.vstack([A, B])
    inside = points_in_polygon(ends, outline)
    near = ~inside & near_outline(ends, outline, snap_m)
    ok = (inside | near).reshape(2, -1).all(axis=0)
    walls, dropped = [], 0
    for k, (a, b, s) in enumerate(rest):
        if on[k]:
            continue
        if not ok[k]:
            dropped += 1
            continue
        # an end on the outline: 10 µm along the wall into the room, so rounding to µm keeps it inside
        a, b = _pull_in(a, b, near[k]), _pull_in(b, a, near[len(rest) + k])
        walls.append(PlanWall(tuple(map(float, a)), tuple(map(float, b)), bool(mountable[s]), descs[s]))
    return walls, dropped


def _pull_in(p, q, flag, eps=1e-5):
    """``p`` moved ``eps`` towards ``q`` when ``flag`` (at most a tenth of the wall)."""
    if not flag:
        return p
    d = q - p
    L = float(np.hypot(*d))
    return p + d * min(eps, 0.1 * L) / max(L, 1e-300)


def _on_polygon_edge(A, B, polygons, snap_m, chunk: int = 2_000_000) -> np.ndarray:
    """Per segment A[k]–B[k]: both ends within ``snap_m`` of one edge of one of the polygons (a stretch of it)."""
    P = np.vstack([np.asarray(poly.points, float) for poly in polygons])
    Q = np.vstack([np.roll(np.asarray(poly.points, float), -1, axis=0) for poly in polygons])
    d = Q - P
    L = np.maximum(np.hypot(*d.T), 1e-300)
    u = d / L[:, None]
    out = np.zeros(len(A), bool)
    step = max(1, chunk // max(len(P), 1))
    for s in range(0, len(A), step):
        good = np.ones((len(A[s:s + step]), len(P)), bool)
        for R in (A[s:s + step], B[s:s + step]):
            w = R[:, None, :] - P[None]  # (k, m, 2)
            across = np.abs(u[None, :, 0] * w[..., 1] - u[None, :, 1] * w[..., 0])
            along = np.einsum("kmj,mj->km", w, u)
            good &= (across <= snap_m) & (along >= -snap_m) & (along <= L[None] + snap_m)
        out[s:s + step] = good.any(axis=1)
    return out
