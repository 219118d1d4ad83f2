"""Import a floor plan from a DXF drawing (ezdxf): LINE, LWPOLYLINE and POLYLINE on chosen layers.

How the drawing becomes a plan (see docs/user_guide.md, "Importing a plan"):

- Coordinates are converted to metres with the drawing's ``$INSUNITS`` (or ``units=``); a unitless
  drawing (``$INSUNITS`` = 0) needs ``units=``. Arcs (polyline bulges) are flattened to segments
  that stay within ``arc_tolerance_m`` of the arc. Block references (INSERT) are exploded; an entity
  on layer ``0`` inside a block takes the layer of the INSERT, as CAD programs draw it.
- A closed polyline, or LINEs and open polylines whose ends join (within ``snap_m``) into one loop in
  which every vertex joins exactly two pieces — after chains hanging off the loop (partitions) are
  peeled off — is a closed polygon. The polygon of largest area is
  the outline (the boundary); every other polygon inside it is an obstacle.
- Everything else is a thin wall, one per segment.
- Entities on ``unmountable_layers`` (windows, doors, glass) block sight but take no marker. Where
  such a segment lies on an edge of a polygon, that stretch of the edge becomes an unmountable edge.
- Segments outside the outline (title blocks, dimensions) are dropped with a note.
"""
from __future__ import annotations

import logging
from collections import defaultdict
from pathlib import Path

import numpy as np

from markeropt.errors import ScenarioError
from markeropt.model.geometry import points_in_polygon, signed_area
from markeropt.io.importers.plan import Plan, PlanPolygon, PlanWall, drop_collinear

__all__ = ["read_dxf", "UNITS"]

log = logging.getLogger("markeropt")

#: Metres per drawing unit, by name (for ``units=``) — the $INSUNITS codes are converted by ezdxf.
UNITS = {"mm": 0.001, "cm": 0.01, "dm": 0.1, "m": 1.0, "km": 1000.0, "in": 0.0254, "ft": 0.3048, "yd": 0.9144}

_KINDS = ("LINE", "LWPOLYLINE", "POLYLINE")


def _units_factor(doc, units, path) -> float:
    if units is not None:
        if units not in UNITS:
            raise ScenarioError(f"unknown unit {units!r} (use one of {', '.join(UNITS)})", path=path, key="--units")
        return UNITS[units]
    code = int(doc.header.get("$INSUNITS", 0) or 0)
    if code == 0:
        raise ScenarioError("the drawing is unitless ($INSUNITS = 0): say which unit it uses with --units mm|cm|m|in|ft",
                            path=path, key="$INSUNITS")
    from ezdxf import units as ezunits

    try:
        return float(ezunits.conversion_factor(code, ezunits.InsertUnits.Meters))
    except (KeyError, ValueError, TypeError):
        raise ScenarioError(f"unsupported $INSUNITS code {code}: pass --units", path=path, key="$INSUNITS") from None


def _entities(container, layer_of_parent=None, depth=0):
    """Yield (entity, effective layer) for LINE/LWPOLYLINE/POLYLINE, exploding block references."""
    for e in container:
        kind = e.dxftype()
        layer = e.dxf.get("layer", "0")
        if layer_of_parent is not None and layer == "0":
            layer = layer_of_parent
        if kind in _KINDS:
            yield e, layer
        elif kind == "INSERT" and depth < 8:
            try:
                yield from _entities(e.virtual_entities(), layer, depth + 1)
            except Exception as exc:  # noqa: BLE001 - ezdxf raises various errors on broken blocks
                log.warning("skipping block reference %s: %s", e.dxf.get("name", "?"), exc)


def _pieces(doc, factor, arc_tol):
    """(points (n,2) in metres, closed, layer, description) for every usable entity."""
    from ezdxf import path as ezpath

    out = []
    for e, layer in _entities(doc.modelspace()):
        kind = e.dxftype()
        desc = f"{kind} #{e.dxf.get('handle', '?')} on layer {layer}"
        if kind == "LINE":
            pts = np.array([(e.dxf.start.x, e.dxf.start.y), (e.dxf.end.x, e.dxf.end.y)], dtype=float)
            closed = False
        else:
            if kind == "POLYLINE" and (e.is_poly_face_mesh or e.is_polygon_mesh):
                log.warning("skipping %s: a mesh, not a polyline", desc)
                continue
            closed = bool(e.closed if kind == "LWPOLYLINE" else e.is_closed)
            p = ezpath.make_path(e)
            pts = np.array([(v.x, v.y) for v in p.flattening(arc_tol / factor)], dtype=float).reshape(-1, 2)
        pts = pts * factor
        if len(pts) >= 2:
            keep = np.r_[True, np.hypot(*np.diff(pts, axis=0).T) > 1e-12]
            pts = pts[keep]
        if len(pts) >= 3 and np.hypot(*(pts[0] - pts[-1])) <= 1e-9:
            pts, closed = pts[:-1], True
        if len(pts) >= 2:
            out.append((pts, closed and len(pts) >= 3, layer, desc))
    return out


def _join_loops(segments, snap):
    """Split open segments into loops and the rest.

    Segments hanging off a loop (a partition ending on the outline, where the outline's lines also
    end) are peeled off first, leaf by leaf; a connected group whose remaining corners each join
    exactly two segments is a loop. Everything else stays open.
    """
    key = lambda p: (round(p[0] / snap), round(p[1] / snap))  # noqa: E731
    node_of, coords = {}, []
    edges = []
    for a, b, info in segments:
        ids = []
        for p in (a, b):
            k = key(p)
            if k not in node_of:
                node_of[k] = len(coords)
                coords.append(p)
            ids.append(node_of[k])
        if ids[0] != ids[1]:
            edges.append((ids[0], ids[1], info))
    adj = defaultdict(set)
    for i, (u, v, _) in enumerate(edges):
        adj[u].add(i)
        adj[v].add(i)
    rest_ids = set()
    leaves = [n for n in list(adj) if len(adj[n]) == 1]
    while leaves:  # peel dangling chains
        n = leaves.pop()
        if len(adj[n]) != 1:
            continue
        i = adj[n].pop()
        rest_ids.add(i)
        other = edges[i][1] if edges[i][0] == n else edges[i][0]
        adj[other].discard(i)
        if len(adj[other]) == 1:
            leaves.append(other)
    seen, loops = set(rest_ids), []
    for start in range(len(edges)):
        if start in seen:
            continue
        comp, stack = set(), [start]
        while stack:  # the connected component of this edge, among the unpeeled ones
            i = stack.pop()
            if i in comp:
                continue
            comp.add(i)
            for n in edges[i][:2]:
                stack.extend(adj[n])
        seen |= comp
        nodes = {n for i in comp for n in edges[i][:2]}
        if len(comp) >= 3 and all(len(adj[n]) == 2 for n in nodes):
            first = min(comp)
            u, v, info = edges[first]
            order, infos, prev, cur = [u], [info], first, v
            while cur != u:  # walk the cycle
                order.append(cur)
                nxt = next(i for i in adj[cur] if i != prev)
                a, b, info = edges[nxt]
                infos.append(info)
                prev, cur = nxt, (b if a == cur else a)
            loops.append((np.array([coords[n] for n in order]), infos))
        else:
            rest_ids |= comp
    rest = [(np.array(coords[edges[i][0]]), np.array(coords[edges[i][1]]), edges[i][2]) for i in sorted(rest_ids)]
    return loops, rest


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


def read_dxf(path, *, layers=None, unmountable_layers=(), units=None, snap_m: float = 1e-3,
             arc_tolerance_m: float = 0.01) -> Plan:
    """Read a DXF drawing into a :class:`~markeropt.io.importers.plan.Plan` (rules in the module docstring).

    Parameters
    ----------
    path : the ``.dxf`` file.
    layers : iterable of layer names, optional
        Only entities on these layers (case-insensitive) are read; default: every layer.
    unmountable_layers : iterable of layer names
        Entities on these layers block sight but take no marker (windows, doors, glass). They are
        read even when not listed in ``layers``.
    units : {"mm", "cm", "m", "in", "ft", ...}, optional
        Overrides ``$INSUNITS``.
    snap_m : ends closer than this (metres) are the same point.
    arc_tolerance_m : largest distance between an arc and the segments that replace it.

    Raises
    ------
    ScenarioError
        The file cannot be read, is unitless without ``units``, has nothing on the chosen layers,
        or has no closed outline.
    """
    import ezdxf

    path = Path(path)
    if not path.is_file():
        raise ScenarioError("file does not exist", path=path)
    try:
        doc = ezdxf.readfile(path)
    except (OSError, ezdxf.DXFError) as exc:
        raise ScenarioError(f"not a readable DXF file: {exc}", path=path) from None
    factor = _units_factor(doc, units, path)
    want = None if layers is None else {s.lower() for s in layers}
    bad_layers = {s.lower() for s in unmountable_layers}
    pieces = [pc for pc in _pieces(doc, factor, arc_tolerance_m)
              if want is None or pc[2].lower() in want or pc[2].lower() in bad_layers]
    if not pieces:
        found = sorted({layer.dxf.name for layer in doc.layers})
        raise ScenarioError(f"no LINE, LWPOLYLINE or POLYLINE on the chosen layers (layers in the drawing: {', '.join(found)})",
                            path=path, key="--layers")
    notes = [f"units: 1 drawing unit = {factor:g} m"]

    polygons, open_segments, stretches = [], [], []
    for pts, closed, layer, desc in pieces:
        mount = layer.lower() not in bad_layers
        if closed:
            polygons.append((pts, mount, desc))
        else:
            for a, b in zip(pts[:-1], pts[1:]):
                (open_segments if mount else stretches).append((a, b, desc) if mount else (a, b))
    loops, rest = _join_loops(open_segments, snap_m)
    for loop, infos in loops:
        polygons.append((loop, True, f"loop of {len(loop)} segments ({infos[0]}, ...)"))
    if not polygons:
        raise ScenarioError("no closed outline: draw the room's outline as a closed polyline, or as lines joined end to end",
                            path=path, key="--layers")

    cleaned = []
    for pts, mount, desc in polygons:
        p = np.array(drop_collinear(pts, snap_m))
        if len(p) >= 3 and abs(signed_area(p)) > snap_m**2:
            cleaned.append((p, mount, desc))
    cleaned.sort(key=lambda t: -abs(signed_area(t[0])))
    outline, mount_outline, outline_desc = cleaned[0]

    def polygon(p, mount, desc):
        if not mount:
            return PlanPolygon(tuple((float(x), float(y)) for x, y in p), tuple(range(len(p))), desc)
        pts, bad = _split_unmountable(p, stretches, snap_m)
        return PlanPolygon(tuple(pts), bad, desc)

    boundary = polygon(outline, mount_outline, outline_desc)
    obstacles = []
    for p, mount, desc in cleaned[1:]:
        if not np.all(points_in_polygon(p, outline)):
            raise ScenarioError(f"{desc}: a closed polygon that is not inside the outline ({outline_desc})", path=path)
        if any(np.all(points_in_polygon(p, o.points)) for o in obstacles):
            notes.append(f"{desc}: inside another obstacle, ignored")
            continue
        obstacles.append(polygon(p, mount, desc))
    walls, dropped = _thin_walls(rest, stretches, (boundary, *obstacles), outline, snap_m)
    if dropped:
        notes.append(f"{dropped} segment(s) outside the outline ignored")
    for n in notes[1:]:
        log.warning(n)
    return Plan(boundary, tuple(obstacles), tuple(walls), tuple(notes))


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
        if not inside.all() and not all(_near_outline(r, outline, snap_m) or ins for r, ins in zip((a, b), inside)):
            dropped += 1
            continue
        walls.append(PlanWall(tuple(map(float, a)), tuple(map(float, b)), desc != "unmountable", desc))
    return walls, dropped


def _near_outline(r, outline, tol) -> bool:
    from markeropt.model.geometry import point_segment_distance

    a, b = outline, np.roll(outline, -1, axis=0)
    return any(float(point_segment_distance(np.array([r]), p, q)[0]) <= tol for p, q in zip(a, b))
