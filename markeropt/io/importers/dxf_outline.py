"""The outline and obstacles of the chosen DXF room(s), the note naming the outline, and the doubtful-outline check.

The outline is the boundary of the union of the chosen rooms (the largest, when they form separate
areas); wall material inside it and shapes inside the room that touch nothing are obstacles. The
note names the entity that became the outline and why; an outline holding less than half of the
drawing's lines is refused as doubtful when no room was chosen.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from markeropt.errors import ScenarioError
from markeropt.model.geometry import points_in_polygon, signed_area
from markeropt.io.importers.arrangement import Arrangement, describe, face_srcs, loop_srcs
from markeropt.io.importers.dxf_rooms import Faces, room_note
from markeropt.io.importers.plan import drop_collinear

__all__ = ["Outline", "find_outline", "check_doubtful", "near_outline", "ring_distance"]


@dataclass
class Outline:
    """The outline of the chosen room(s) and the obstacles inside it, as point rings with descriptions."""

    points: np.ndarray  # counter-clockwise from the lowest vertex, collinear points dropped
    desc: str  # the entity (or loop of entities) it came from
    obstacles: list  # (points, desc), largest first
    detached: int  # obstacles that are shapes of other drawings lying in the room
    pinched: list = field(default_factory=list)  # (a, b, desc): edges of shapes touching the outline at one corner


def find_outline(arr: Arrangement, fs: Faces, chosen: set, why: str, descs, snap_m: float, notes: list) -> Outline:
    """The outline and obstacles of the ``chosen`` rooms; notes when the rooms split and which outline was taken."""
    outline, outline_desc, holes, pinched = _outer_loop(arr, chosen, descs, snap_m, notes)
    raw = []
    for lp in holes:
        main, rest = _split_hole(arr, lp, descs, snap_m, notes)
        raw.append((arr.V[main], describe(loop_srcs(arr, main), descs)))
        pinched += rest
    detached = _detached_shapes(arr, fs, chosen, descs)
    polygons = []
    for p, desc in raw + detached:
        q = np.array(drop_collinear(p, snap_m))
        if len(q) >= 3 and abs(signed_area(q)) > snap_m ** 2:
            polygons.append((_rotate_ring(q), desc))
    polygons.sort(key=lambda t: -abs(signed_area(t[0])))
    outline = _rotate_ring(np.array(drop_collinear(outline, snap_m)))
    rooms = fs.rooms
    notes.append(f"outline: {outline_desc} — {why}; {abs(signed_area(outline)):.2f} m², {len(outline)} corners"
                 + (f"; {len(rooms)} room(s) in the drawing: " + "; ".join(f"{k}: {room_note(arr, f)}" for k, f in enumerate(rooms[:6]))
                    + (" …" if len(rooms) > 6 else "") if len(rooms) > 1 else ""))
    return Outline(outline, outline_desc, polygons, len(detached), pinched)


def _outer_loop(arr: Arrangement, chosen: set, descs, snap_m: float, notes: list):
    """(outline points, its description, the hole loops inside it, the pinched edges) of the union of the chosen faces."""
    V = arr.V
    loops = arr.region_loops(chosen)
    outs = [lp for lp in loops if signed_area(V[lp]) > 0]
    holes = [lp for lp in loops if signed_area(V[lp]) <= 0]
    outs.sort(key=lambda lp: -signed_area(V[lp]))
    if len(outs) > 1:
        notes.append(f"the rooms form {len(outs)} separate areas (walls without openings between them): the largest is taken; "
                     "choose another with --room X,Y")
        inside = points_in_polygon(np.array([V[lp[0]] for lp in holes]).reshape(-1, 2), V[outs[0]]) if holes else []
        holes = [lp for lp, ok in zip(holes, inside) if ok]
    outer, pinched = _unpinch(arr, outs[0], descs, snap_m, notes)
    return V[outer], describe(loop_srcs(arr, outer), descs), holes, pinched


def split_at_repeats(loop) -> list[list[int]]:
    """Split a loop of vertex ids that passes a vertex more than once into simple loops (each vertex once)."""
    path, out = [], []
    for v in list(loop):
        v = int(v)
        if v in path:
            k = path.index(v)
            out.append(path[k:])
            path = path[:k + 1]
        else:
            path.append(v)
    return [path] + out


def _unpinch(arr: Arrangement, loop, descs, snap_m: float, notes: list):
    """The outline loop split where it passes a corner twice (a shape touching the outline at one corner, or two
    areas meeting at one): the largest counter-clockwise part is the outline; the edges of a clockwise part (a
    shape inside touching the outline at a point, which an obstacle may not) become thin walls; other
    counter-clockwise parts (areas joined only at a corner) are dropped. One note says which."""
    parts = split_at_repeats(loop)
    if len(parts) == 1:
        return np.asarray(loop), []
    V = arr.V
    area = [signed_area(V[p]) if len(p) >= 3 else 0.0 for p in parts]
    main = max(range(len(parts)), key=lambda k: area[k])
    pinched, dropped = [], []
    for k, part in enumerate(parts):
        if k == main or abs(area[k]) <= snap_m ** 2:
            continue
        desc = describe(loop_srcs(arr, np.array(part)), descs)
        if area[k] < 0:
            pinched += [(V[u], V[w], desc) for u, w in zip(part, part[1:] + part[:1])]
            corner = next((v for v in part if v in parts[main]), part[0])  # nested: the corner it hangs on
            notes.append(f"{desc} touches the outline at the single corner ({V[corner][0]:.3f}, {V[corner][1]:.3f}) — "
                         f"an obstacle may not touch the outline: its {len(part)} edges are taken as thin walls")
        else:
            dropped.append(f"{area[k]:.2f} m² ({desc})")
    if dropped:
        notes.append(f"the outline meets {len(dropped)} other area(s) at a single corner: dropped "
                     + "; ".join(dropped) + " (choose one with --room X,Y)")
    return np.array(parts[main]), pinched


def _split_hole(arr: Arrangement, loop, descs, snap_m: float, notes: list):
    """A hole loop (an obstacle) split where it passes a corner twice (two pieces of wall material meeting at
    one corner): the largest part is the obstacle, the edges of the others thin walls, with a note."""
    parts = [p for p in split_at_repeats(loop) if len(p) >= 3]
    if len(parts) <= 1:
        return np.asarray(parts[0] if parts else loop), []
    V = arr.V
    parts.sort(key=lambda p: -abs(signed_area(V[p])))
    rest = []
    for part in parts[1:]:
        desc = describe(loop_srcs(arr, np.array(part)), descs)
        rest += [(V[u], V[w], desc) for u, w in zip(part, part[1:] + part[:1])]
        notes.append(f"{desc} touches an obstacle at the single corner ({V[part[0]][0]:.3f}, {V[part[0]][1]:.3f}) — "
                     f"its {len(part)} edges are taken as thin walls")
    return np.array(parts[0]), rest


def _detached_shapes(arr: Arrangement, fs: Faces, chosen: set, descs) -> list:
    """Shapes of other components lying in a chosen room, touching nothing: obstacles (their outer outline)."""
    out = []
    for c, fo in fs.outer.items():
        if any(fs.comp[f] == c for f in chosen):
            continue
        ring = arr.ring(arr.cycles[fo])
        probe = ring[:1]
        parents = [f for f in fs.bounded if fs.comp[f] != c and points_in_polygon(probe, arr.ring(arr.cycles[f]))[0]]
        if parents and min(parents, key=lambda f: arr.area[f]) in chosen:
            out.append((ring[::-1], describe(face_srcs(arr, fo), descs)))
    return out


def check_doubtful(segs: np.ndarray, found: Outline, why: str, room, snap_m: float, path, footprints=()) -> None:
    """Refuse an outline holding less than half of the drawing's lines (by length) when no room was chosen.

    A line counts as held when it lies inside (or on) the outline or inside the footprint of the drawing the
    outline belongs to (``footprints``: its outer rings): the far line of a two-line outer wall, the studs
    drawn inside the wall, are part of the building even though they lie outside the room."""
    outline = found.points
    mid = 0.5 * (segs[:, 0] + segs[:, 1])
    seg_len = np.hypot(*(segs[:, 1] - segs[:, 0]).T)
    tol = max(snap_m, 1e-6)
    inside = points_in_polygon(mid, outline) | near_outline(mid, outline, tol)
    for ring in footprints:
        inside |= points_in_polygon(mid, ring) | near_outline(mid, ring, tol)
    frac = float(seg_len[inside].sum() / max(seg_len.sum(), 1e-12))
    if frac < 0.5 and (room is None or room == "all"):
        raise ScenarioError(
            f"doubtful outline: {found.desc} ({why}) holds only {100 * frac:.0f} % of the drawing's lines on the chosen "
            "layers; choose the layers with --layers or the room with --room X,Y", path=path, key="--layers")


def ring_distance(points, ring, chunk: int = 2_000_000) -> np.ndarray:
    """Distance from each of ``points`` (n, 2) to the closed polygon ``ring`` (m, 2): all edges at once,
    in chunks of about ``chunk`` point-edge pairs (a large drawing has thousands of both)."""
    P = np.atleast_2d(np.asarray(points, float))
    a = np.asarray(ring, float)
    d = np.roll(a, -1, axis=0) - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    out = np.empty(len(P))
    step = max(1, chunk // max(len(a), 1))
    for s in range(0, len(P), step):
        w = P[s:s + step, None, :] - a[None]  # (k, m, 2)
        t = np.clip(np.einsum("kmj,mj->km", w, d) / dd, 0.0, 1.0)
        out[s:s + step] = np.hypot(*np.moveaxis(w - t[..., None] * d, -1, 0)).min(axis=1)
    return out


def near_outline(r, outline, tol):
    """Whether point(s) ``r`` lie within ``tol`` of an edge of ``outline``: a bool for one point, an array for (n, 2)."""
    r = np.asarray(r, float)
    near = ring_distance(r.reshape(-1, 2), outline) <= tol
    return bool(near[0]) if r.ndim == 1 else near


def _rotate_ring(p: np.ndarray) -> np.ndarray:
    """Counter-clockwise, starting at the lowest (then leftmost) vertex."""
    if signed_area(p) < 0:
        p = p[::-1]
    k = min(range(len(p)), key=lambda i: (round(p[i][1], 9), round(p[i][0], 9)))
    return np.roll(p, -k, axis=0)
