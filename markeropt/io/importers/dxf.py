"""Import a floor plan from a DXF drawing (ezdxf).

How the drawing becomes a plan (see docs/user_guide.md, "Importing a plan"):

- **Layers.** ``layers=`` chooses them. By default, when the drawing has layers whose names say
  "wall" — ``WALLS``, the AIA ``A-WALL…``, ``Wand``/``Wände``, ``Mur``, ``Muro``, ``Pared``, ``Parede``,
  ``Muur``, ``Ściana``, ``Стена`` … (and column layers: ``Columns``, ``A-COLS``, ``Stützen`` …) —
  only those are read; otherwise every layer except furniture, hatch, dimension, text and
  title-block layers. The note says which.
- **Entities.** LINE, LWPOLYLINE, POLYLINE, ARC, CIRCLE, ELLIPSE and SPLINE are flattened to segments
  within ``arc_tolerance_m``; block references (INSERT) are exploded (an entity on layer ``0`` inside a
  block takes the INSERT's layer). Everything else (TEXT, DIMENSION, HATCH, meshes, …) is skipped and
  counted in a note. Coordinates are converted to metres with ``$INSUNITS`` (or ``units=``).
- **Arrangement.** All segments are split where they cross, touch or overlap and merged where they
  repeat (duplicated outline lines on several layers), ends within ``snap_m`` joining. The closed
  faces of the resulting plane graph are the shapes of the drawing. A face thinner than
  ``wall_thickness_m`` (2·area / perimeter) is *wall material* — the space between the two lines of a
  two-line wall, a column; the other faces are *rooms*.
- **The room.** ``room=None`` or ``"all"``: every room of the largest connected drawing taken as one
  floor — its outline the boundary, wall material inside it obstacles, lines between two rooms thin
  walls. ``room=(x, y)``: the room holding that point; ``room=k``: the k-th room by area (0 = the
  largest). Shapes inside the room that touch nothing are obstacles; lines that bound no face are
  thin walls; everything outside the outline is dropped with a note. The note names the entity
  that became the outline and why; an outline holding less than half of the drawing's lines is
  refused as doubtful.
- Entities on ``unmountable_layers`` (windows, doors, glass) block sight but take no marker. Where
  such a segment lies on an edge of the outline or an obstacle, that stretch of the edge becomes an
  unmountable edge; elsewhere it is an unmountable thin wall.
"""
from __future__ import annotations

import contextlib
import logging
import re
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from markeropt.errors import ScenarioError
from markeropt.model.geometry import points_in_polygon, signed_area
from markeropt.io.importers.plan import Plan, PlanPolygon, PlanWall, drop_collinear

__all__ = ["read_dxf", "UNITS", "layer_role"]

#: Metres per drawing unit, by name (for ``units=``) — the $INSUNITS codes are converted by ezdxf.
UNITS = {"mm": 0.001, "cm": 0.01, "dm": 0.1, "m": 1.0, "km": 1000.0, "in": 0.0254, "ft": 0.3048, "yd": 0.9144}

_CURVES = ("LINE", "LWPOLYLINE", "POLYLINE", "ARC", "CIRCLE", "ELLIPSE", "SPLINE")

# layer names, matched case-insensitively against the whole name split at - _ . space
_WALL = re.compile(r"(^|[-_ .$|])(a-?wall|walls?|wand|w[aä]nde|waende|mauer\w*|murs?|muros?|pared(es)?|paredes|parede|"
                   r"muur|muren|ściana|sciana|ściany|стена|стены|parete|pareti|wände|s-wall|i-wall)($|[-_ .$|])", re.I)
_COLUMN = re.compile(r"(^|[-_ .$|])(a-?cols?|s-cols?|columns?|colonnes?|columnas?|pilars?|pillars?|st[uü]tzen?|pfeiler|"
                     r"colonne|pilastri)($|[-_ .$|])", re.I)
_IGNORE = re.compile(r"(furn|m[oö]bel|moebel|mobili|mobiliario|meuble|eqpm|equip|hatch|patt|schraff|achurado|hachur|"
                     r"dim|bema[sß]|cota|anno|text|note|titl|title|rahmen|frame|border|defpoints|grid|axis|achse|flor|floor|"
                     r"fliese|tile|pavim|cancel|projection|viewport)", re.I)


def layer_role(name: str) -> str:
    """``"wall"``, ``"column"``, ``"ignore"`` (furniture, hatch, dimensions, text, title block, floor pattern) or ``""``."""
    n = str(name)
    if _WALL.search(n) and not re.search(r"patt|hatch|schraff", n, re.I):
        return "wall"
    if _COLUMN.search(n):
        return "column"
    if _IGNORE.search(n):
        return "ignore"
    return ""


@contextlib.contextmanager
def _quiet_ezdxf(messages: list):
    """Keep ezdxf's own log lines out of the command's output; collect them for one note."""
    lg = logging.getLogger("ezdxf")

    class _Collect(logging.Handler):
        def emit(self, record):
            messages.append(record.getMessage())

    h = _Collect(level=logging.WARNING)
    old = lg.propagate
    lg.addHandler(h)
    lg.propagate = False
    try:
        yield
    finally:
        lg.removeHandler(h)
        lg.propagate = old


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


def _entities(container, skipped: Counter, layer_of_parent=None, depth=0):
    """Yield (entity, effective layer) for the curve entities, exploding block references; count the rest."""
    for e in container:
        kind = e.dxftype()
        layer = e.dxf.get("layer", "0")
        if layer_of_parent is not None and layer == "0":
            layer = layer_of_parent
        if kind in _CURVES:
            yield e, layer
        elif kind == "INSERT":
            if depth >= 8:
                skipped["INSERT nested deeper than 8"] += 1
                continue
            try:
                yield from _entities(list(e.virtual_entities()), skipped, layer, depth + 1)
            except Exception:  # noqa: BLE001 - ezdxf raises various errors on broken blocks
                skipped[f"INSERT of a broken block ({e.dxf.get('name', '?')})"] += 1
        else:
            skipped[kind] += 1


def _pieces(doc, factor, arc_tol, skipped: Counter):
    """(points (n,2) in metres, closed, layer, description) for every usable entity."""
    from ezdxf import path as ezpath

    out = []
    for e, layer in _entities(doc.modelspace(), skipped):
        kind = e.dxftype()
        desc = f"{kind} #{e.dxf.get('handle', '?')} on layer {layer}"
        try:
            if kind == "LINE":
                pts = np.array([(e.dxf.start.x, e.dxf.start.y), (e.dxf.end.x, e.dxf.end.y)], dtype=float)
                closed = False
            else:
                if kind == "POLYLINE" and (e.is_poly_face_mesh or e.is_polygon_mesh):
                    skipped["POLYLINE mesh"] += 1
                    continue
                closed = kind in ("CIRCLE",) or bool(e.closed if kind == "LWPOLYLINE" else e.is_closed if kind == "POLYLINE" else False)
                p = ezpath.make_path(e)
                pts = np.array([(v.x, v.y) for v in p.flattening(arc_tol / factor)], dtype=float).reshape(-1, 2)
        except Exception:  # noqa: BLE001 - a malformed entity: skip it, say so
            skipped[f"malformed {kind}"] += 1
            continue
        pts = pts * factor
        if len(pts) >= 2:
            keep = np.r_[True, np.hypot(*np.diff(pts, axis=0).T) > 1e-12]
            pts = pts[keep]
        if len(pts) >= 3 and np.hypot(*(pts[0] - pts[-1])) <= 1e-9:
            pts, closed = pts[:-1], True
        if len(pts) >= 2:
            out.append((pts, closed and len(pts) >= 3, layer, desc))
    return out


def _choose_layers(pieces, layers, bad_layers, notes):
    """The pieces on the chosen layers (``layers``, or recognised by name), with a note saying which."""
    present = sorted({pc[2] for pc in pieces}, key=str.lower)
    if layers is not None:
        want = {s.lower() for s in layers}
    else:
        walls = [n for n in present if layer_role(n) in ("wall", "column") and n.lower() not in bad_layers]
        if any(layer_role(n) == "wall" for n in walls):
            want = {n.lower() for n in walls}
            rest = [n for n in present if n.lower() not in want and n.lower() not in bad_layers]
            notes.append(f"layers read: {', '.join(walls)} (recognised as walls/columns by name)"
                         + (f"; not read: {', '.join(rest)} (pass --layers to choose)" if rest else ""))
        else:
            ign = [n for n in present if layer_role(n) == "ignore"]
            want = {n.lower() for n in present if n not in ign}
            if ign:
                notes.append(f"layers not read: {', '.join(ign)} (furniture, hatch, dimensions, text or floor pattern by name; "
                             "pass --layers to choose)")
    return [pc for pc in pieces if pc[2].lower() in want or pc[2].lower() in bad_layers]



# --------------------------------------------------------------------------------------------- the arrangement


def _node(segs: np.ndarray, src: np.ndarray, snap: float):
    """Split segments where they cross, touch or overlap; merge ends within ``snap``; drop duplicates.

    Returns (vertices (m, 2), edges (k, 2) vertex ids, edge_src (k,) index of the segment each came from).
    """
    n = len(segs)
    a, b = segs[:, 0], segs[:, 1]
    d = b - a
    L2 = np.einsum("ij,ij->i", d, d)
    cuts = [[0.0, 1.0] for _ in range(n)]
    lo, hi = np.minimum(a, b) - snap, np.maximum(a, b) + snap
    step = max(1, 4_000_000 // max(n, 1))
    for s in range(0, n, step):
        i = np.arange(s, min(n, s + step))
        box = np.all((lo[i, None] <= hi[None]) & (lo[None] <= hi[i, None]), axis=-1)
        ii, jj = np.nonzero(box)
        ii = i[ii]
        keep = ii != jj
        ii, jj = ii[keep], jj[keep]
        if not len(ii):
            continue
        # ends of segment j lying on segment i (T-junctions, collinear overlaps)
        for end in (a, b):
            p = end[jj]
            t = np.einsum("ij,ij->i", p - a[ii], d[ii]) / L2[ii]
            foot = a[ii] + np.clip(t, 0, 1)[:, None] * d[ii]
            on = (np.hypot(*(p - foot).T) <= snap) & (t > 0) & (t < 1)
            for k, tt in zip(ii[on], t[on]):
                cuts[k].append(float(tt))
        # proper crossings
        den = d[ii, 0] * d[jj, 1] - d[ii, 1] * d[jj, 0]
        ok = np.abs(den) > 1e-12 * np.sqrt(L2[ii] * L2[jj])
        ii, jj, den = ii[ok], jj[ok], den[ok]
        w = a[jj] - a[ii]
        t = (w[:, 0] * d[jj, 1] - w[:, 1] * d[jj, 0]) / den
        u = (w[:, 0] * d[ii, 1] - w[:, 1] * d[ii, 0]) / den
        cross = (t > 0) & (t < 1) & (u > 0) & (u < 1)
        for k, tt in zip(ii[cross], t[cross]):
            cuts[k].append(float(tt))
    key_of: dict = {}
    verts: list = []

    def vid(p):
        k = (round(p[0] / snap), round(p[1] / snap))
        if k not in key_of:
            key_of[k] = len(verts)
            verts.append((float(p[0]), float(p[1])))
        return key_of[k]

    # ends first, so a vertex sits at a drawn end rather than at a computed crossing
    for k in range(n):
        vid(a[k]), vid(b[k])
    seen, edges, esrc = set(), [], []
    for k in range(n):
        ts = sorted(set(cuts[k]))
        ids = [vid(a[k] + t * d[k]) for t in ts]
        for u_, v_ in zip(ids[:-1], ids[1:]):
            if u_ == v_:
                continue
            e = (min(u_, v_), max(u_, v_))
            if e in seen:
                continue
            seen.add(e)
            edges.append((u_, v_))
            esrc.append(int(src[k]))
    return np.array(verts, float).reshape(-1, 2), np.array(edges, int).reshape(-1, 2), np.array(esrc, int)


class _Arrangement:
    """The planar graph of the noded segments: faces by half-edge walking, dangles and bridges set apart."""

    def __init__(self, V, E, src):
        self.V, self.src = V, src
        alive = np.ones(len(E), bool)
        self.loose: list[int] = []  # edges that bound no face (dangling chains, bridges)
        self.E = E
        while True:
            alive = self._peel(alive)
            self._faces(alive)
            bridge = [e for e in np.flatnonzero(alive) if self.face[2 * e] == self.face[2 * e + 1]]
            if not bridge:
                break
            alive[bridge] = False
            self.loose.extend(int(e) for e in bridge)
        self.alive = alive

    def _peel(self, alive):
        deg = np.bincount(self.E[alive].ravel(), minlength=len(self.V))
        inc = defaultdict(list)
        for e in np.flatnonzero(alive):
            for v in self.E[e]:
                inc[int(v)].append(int(e))
        stack = [v for v in range(len(self.V)) if deg[v] == 1]
        while stack:
            v = stack.pop()
            if deg[v] != 1:
                continue
            e = next(e for e in inc[v] if alive[e])
            alive[e] = False
            self.loose.append(e)
            for w in self.E[e]:
                deg[w] -= 1
                if deg[w] == 1:
                    stack.append(int(w))
        return alive

    def _faces(self, alive):
        E, V = self.E, self.V
        ids = np.flatnonzero(alive)
        h_org = np.empty(2 * len(E), int)
        h_org[0::2], h_org[1::2] = E[:, 0], E[:, 1]
        h_dst = np.empty(2 * len(E), int)
        h_dst[0::2], h_dst[1::2] = E[:, 1], E[:, 0]
        hs = np.r_[2 * ids, 2 * ids + 1]
        vec = V[h_dst[hs]] - V[h_org[hs]]
        ang = np.arctan2(vec[:, 1], vec[:, 0])
        order = np.lexsort((ang, h_org[hs]))
        hs_sorted = hs[order]
        org_sorted = h_org[hs_sorted]
        start = np.searchsorted(org_sorted, org_sorted, side="left")
        end = np.searchsorted(org_sorted, org_sorted, side="right")
        pos = np.empty(2 * len(E), int)
        pos[hs_sorted] = np.arange(len(hs_sorted))
        nxt = np.full(2 * len(E), -1)
        for h in hs:
            t = h ^ 1  # twin: leaves h's destination
            p = pos[t]
            s, e = start[p], end[p]
            q = p - 1 if p > s else e - 1  # the half-edge just clockwise of the twin
            nxt[h] = hs_sorted[q]
        self.h_org, self.nxt = h_org, nxt
        face = np.full(2 * len(E), -1)
        cycles = []
        for h in hs:
            if face[h] >= 0:
                continue
            cyc, g = [], h
            while face[g] < 0:
                face[g] = len(cycles)
                cyc.append(g)
                g = nxt[g]
            cycles.append(cyc)
        self.face, self.cycles = face, cycles
        self.area = np.array([signed_area(V[h_org[c]]) for c in cycles]) if cycles else np.zeros(0)

    def ring(self, cycle) -> np.ndarray:
        return self.V[self.h_org[cycle]]

    def perimeter(self, f) -> float:
        p = self.ring(self.cycles[f])
        return float(np.sum(np.hypot(*(np.roll(p, -1, axis=0) - p).T)))

    def components(self):
        """Edge components (union-find over the living edges): (component id per face, outer face per component)."""
        parent = list(range(len(self.V)))

        def find(x):
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x

        for e in np.flatnonzero(self.alive):
            u, v = (find(int(x)) for x in self.E[e])
            parent[u] = v
        comp_of_face = np.array([find(int(self.h_org[c[0]])) for c in self.cycles], int)
        return comp_of_face

    def region_loops(self, faces: set) -> list[np.ndarray]:
        """The boundary of the union of ``faces``: loops (CCW outer, CW holes), vertex ids."""
        bset = {h for f in faces for h in self.cycles[f] if self.face[h ^ 1] not in faces}
        if not bset:
            return []
        # at the end of h, turn to the first boundary half-edge clockwise of the twin
        out = defaultdict(list)
        for h in bset:
            out[int(self.h_org[h])].append(h)
        loops, used = [], set()
        for h0 in sorted(bset):
            if h0 in used:
                continue
            loop, h = [], h0
            while h not in used:
                used.add(h)
                loop.append(int(self.h_org[h]))
                g = self.nxt[h]
                while g not in bset:  # rotate clockwise around the vertex until a boundary half-edge
                    g = self.nxt[g ^ 1]
                h = g
            loops.append(np.array(loop))
        return loops

def _describe(srcs, descs) -> str:
    ents = list(dict.fromkeys(descs[s] for s in srcs))
    if len(ents) == 1:
        return ents[0]
    return f"a loop of {len(srcs)} segments from {len(ents)} entities ({ents[0]}, ...)"


def _rotate_ring(p: np.ndarray) -> np.ndarray:
    """Counter-clockwise, starting at the lowest (then leftmost) vertex."""
    if signed_area(p) < 0:
        p = p[::-1]
    k = min(range(len(p)), key=lambda i: (round(p[i][1], 9), round(p[i][0], 9)))
    return np.roll(p, -k, axis=0)


def read_dxf(path, *, layers=None, unmountable_layers=(), units=None, snap_m: float = 1e-3,
             arc_tolerance_m: float = 0.01, room=None, wall_thickness_m: float = 0.65) -> Plan:
    """Read a DXF drawing into a :class:`~markeropt.io.importers.plan.Plan` (rules in the module docstring).

    Parameters
    ----------
    path : the ``.dxf`` file.
    layers : iterable of layer names, optional
        Only entities on these layers (case-insensitive) are read; default: the wall layers recognised
        by name, else every layer but furniture, hatch, dimension and text layers.
    unmountable_layers : iterable of layer names
        Entities on these layers block sight but take no marker (windows, doors, glass). They are
        read even when not listed in ``layers``.
    units : {"mm", "cm", "m", "in", "ft", ...}, optional
        Overrides ``$INSUNITS``.
    snap_m : ends closer than this (metres) are the same point.
    arc_tolerance_m : largest distance between an arc and the segments that replace it.
    room : None or "all" (every room as one floor), (x, y) (the room holding this point, metres) or
        an int k (the k-th room by area, 0 = largest).
    wall_thickness_m : closed shapes thinner than this (2·area/perimeter) are wall material, not rooms.

    Raises
    ------
    ScenarioError
        The file cannot be read, is unitless without ``units``, has nothing on the chosen layers,
        has no closed room, or the outline found is doubtful.
    """
    import ezdxf

    path = Path(path)
    if not path.is_file():
        raise ScenarioError("file does not exist", path=path)
    logged: list[str] = []
    with _quiet_ezdxf(logged):
        try:
            doc = ezdxf.readfile(path)
        except (OSError, ezdxf.DXFError, UnicodeDecodeError, ValueError) as exc:
            raise ScenarioError(f"not a readable DXF file: {exc}", path=path) from None
        factor = _units_factor(doc, units, path)
        skipped: Counter = Counter()
        pieces = _pieces(doc, factor, arc_tolerance_m, skipped)
    notes = [f"units: 1 drawing unit = {factor:g} m"]
    bad_layers = {s.lower() for s in unmountable_layers}
    pieces = _choose_layers(pieces, layers, bad_layers, notes)
    if skipped:
        notes.append("skipped (not lines or curves): " + ", ".join(f"{n} {k}" for k, n in sorted(skipped.items())))
    if logged:
        notes.append(f"ezdxf reported {len(logged)} problem(s) reading the file, e.g. {logged[0]!r}")
    if not pieces:
        found = sorted({layer.dxf.name for layer in doc.layers})
        raise ScenarioError(f"no line or curve on the chosen layers (layers in the drawing: {', '.join(found)})",
                            path=path, key="--layers")

    segs, descs, stretches = [], [], []
    for pts, closed, layer, desc in pieces:
        ring = np.vstack([pts, pts[:1]]) if closed else pts
        mount = layer.lower() not in bad_layers
        for a, b in zip(ring[:-1], ring[1:]):
            if mount:
                segs.append((a, b))
                descs.append(desc)
            else:
                stretches.append((a, b))
    if not segs:
        raise ScenarioError("only unmountable layers hold lines: no outline", path=path, key="--layers")
    segs = np.array(segs, float)
    V, E, esrc = _node(segs, np.arange(len(segs)), snap_m)
    arr = _Arrangement(V, E, esrc)
    bounded = [f for f in range(len(arr.cycles)) if arr.area[f] > snap_m ** 2]
    if not bounded:
        raise ScenarioError("no closed outline: draw the room's outline as a closed polyline, or as lines joined end to end",
                            path=path, key="--layers")
    comp = arr.components()
    thick = {f: 2 * arr.area[f] / arr.perimeter(f) for f in bounded}
    rooms = sorted((f for f in bounded if thick[f] >= wall_thickness_m), key=lambda f: -arr.area[f])
    solid = [f for f in bounded if thick[f] < wall_thickness_m]
    outer = {}  # component -> its outer (clockwise) face
    for f in range(len(arr.cycles)):
        if arr.area[f] <= 0 and len(arr.cycles[f]) >= 3:
            c = comp[f]
            if c not in outer or arr.area[f] < arr.area[outer[c]]:
                outer[c] = f
    foot = {c: -arr.area[f] for c, f in outer.items()}

    def room_note(f):
        p = arr.ring(arr.cycles[f])
        return f"{arr.area[f]:.2f} m² near ({p[:, 0].mean():.2f}, {p[:, 1].mean():.2f})"

    if room is None or room == "all":
        if not rooms:
            raise ScenarioError(
                f"no room: the closed shapes found ({len(solid)}) are all thinner than {wall_thickness_m:g} m (wall material, "
                "columns); choose the layers holding the room's outline with --layers", path=path, key="--layers")
        main_c = max({comp[f] for f in rooms}, key=lambda c: foot.get(c, 0.0))
        chosen = {f for f in rooms if comp[f] == main_c}
        why = (f"the outline of the largest connected drawing ({foot.get(main_c, 0):.2f} m² overall), "
               f"{len(chosen)} room(s) taken as one floor")
    elif isinstance(room, (int, np.integer)) and not isinstance(room, bool):
        if not 0 <= room < len(rooms):
            raise ScenarioError(f"room {room} does not exist: the drawing has {len(rooms)} room(s) "
                                f"({'; '.join(f'{k}: {room_note(f)}' for k, f in enumerate(rooms[:8]))})", path=path, key="--room")
        chosen = {rooms[room]}
        why = f"room {room} of {len(rooms)} by area"
    else:
        try:
            x, y = (float(v) for v in room)
        except (TypeError, ValueError):
            raise ScenarioError(f"must be 'all', a room number or a point x,y, not {room!r}", path=path, key="--room") from None
        hold = [f for f in bounded if points_in_polygon(np.array([[x, y]]), arr.ring(arr.cycles[f]))[0]]
        if not hold:
            raise ScenarioError(f"({x:g}, {y:g}) is in no closed shape of the drawing", path=path, key="--room")
        f = min(hold, key=lambda f: arr.area[f])
        if thick[f] < wall_thickness_m:
            raise ScenarioError(f"({x:g}, {y:g}) is inside wall material ({_describe(_face_srcs(arr, f), descs)}), not a room",
                                path=path, key="--room")
        chosen = {f}
        why = f"the room holding ({x:g}, {y:g})"

    loops = arr.region_loops(chosen)
    outs = [lp for lp in loops if signed_area(V[lp]) > 0]
    holes = [lp for lp in loops if signed_area(V[lp]) <= 0]
    outs.sort(key=lambda lp: -signed_area(V[lp]))
    if len(outs) > 1:
        notes.append(f"the rooms form {len(outs)} separate areas (walls without openings between them): the largest is taken; "
                     "choose another with --room X,Y")
        inside = points_in_polygon(np.array([V[lp[0]] for lp in holes]).reshape(-1, 2), V[outs[0]]) if holes else []
        holes = [lp for lp, ok in zip(holes, inside) if ok]
    outline = V[outs[0]]
    out_srcs = _loop_srcs(arr, outs[0])
    outline_desc = _describe(out_srcs, descs)

    obstacles_raw = [(V[lp], _describe(_loop_srcs(arr, lp), descs)) for lp in holes]
    # shapes of other components lying in a chosen room, touching nothing: obstacles (their outer outline)
    for c, fo in outer.items():
        if any(comp[f] == c for f in chosen):
            continue
        ring = arr.ring(arr.cycles[fo])
        probe = ring[:1]
        parents = [f for f in bounded if comp[f] != c and points_in_polygon(probe, arr.ring(arr.cycles[f]))[0]]
        if parents and min(parents, key=lambda f: arr.area[f]) in chosen:
            obstacles_raw.append((ring[::-1], _describe(_face_srcs(arr, fo), descs)))
    n_out = sum(1 for c in outer if not any(comp[f] == c for f in chosen)) - 0
    polygons = []
    for p, desc in obstacles_raw:
        q = np.array(drop_collinear(p, snap_m))
        if len(q) >= 3 and abs(signed_area(q)) > snap_m ** 2:
            polygons.append((_rotate_ring(q), desc))
    polygons.sort(key=lambda t: -abs(signed_area(t[0])))
    outline = _rotate_ring(np.array(drop_collinear(outline, snap_m)))
    n_inside_obst = len(polygons)
    outside_shapes = len(outer) - 1 - sum(1 for _ in obstacles_raw if False)
    notes.append(f"outline: {outline_desc} — {why}; {abs(signed_area(outline)):.2f} m², {len(outline)} corners"
                 + (f"; {len(rooms)} room(s) in the drawing: " + "; ".join(f"{k}: {room_note(f)}" for k, f in enumerate(rooms[:6]))
                    + (" …" if len(rooms) > 6 else "") if len(rooms) > 1 else ""))

    # doubtful: most of the drawing's lines lie outside the outline
    mid = 0.5 * (segs[:, 0] + segs[:, 1])
    seg_len = np.hypot(*(segs[:, 1] - segs[:, 0]).T)
    inside = points_in_polygon(mid, outline) | np.array([_near_outline(m, outline, max(snap_m, 1e-6)) for m in mid])
    frac = float(seg_len[inside].sum() / max(seg_len.sum(), 1e-12))
    if frac < 0.5 and (room is None or room == "all"):
        raise ScenarioError(
            f"doubtful outline: {outline_desc} ({why}) holds only {100 * frac:.0f} % of the drawing's lines on the chosen "
            "layers; choose the layers with --layers or the room with --room X,Y", path=path, key="--layers")

    def polygon(p, desc):
        pts, bad = _split_unmountable(p, stretches, snap_m)
        return PlanPolygon(tuple(pts), bad, desc)

    boundary = polygon(outline, outline_desc)
    obstacles = [polygon(p, d) for p, d in polygons]
    # thin walls: loose edges and edges between two chosen rooms, merged back per source segment
    in_region = [e for e in np.flatnonzero(arr.alive) if arr.face[2 * e] in chosen and arr.face[2 * e + 1] in chosen]
    rest = _merge_edges(arr, sorted(set(arr.loose) | set(int(e) for e in in_region)), descs)
    walls, dropped = _thin_walls(rest, stretches, (boundary, *obstacles), outline, snap_m)
    if dropped:
        notes.append(f"{dropped} segment(s) outside the outline ignored")
    others = len(outer) - 1 - (len(obstacles_raw) - len(holes))
    if others > 0:
        notes.append(f"{others} closed shape(s) or drawing(s) outside the outline ignored")
    notes = list(dict.fromkeys(notes))
    return Plan(boundary, tuple(obstacles), tuple(walls), tuple(notes))


def _loop_srcs(arr, loop) -> list[int]:
    """Source segments of the edges along a loop of vertex ids."""
    out = []
    idx = {}
    for e in np.flatnonzero(arr.alive):
        u, v = arr.E[e]
        idx[(int(u), int(v))] = idx[(int(v), int(u))] = int(e)
    for u, v in zip(loop, np.roll(loop, -1)):
        e = idx.get((int(u), int(v)))
        if e is not None:
            out.append(int(arr.src[e]))
    return out


def _face_srcs(arr, f) -> list[int]:
    return [int(arr.src[h // 2]) for h in arr.cycles[f]]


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
        if not inside.all() and not all(_near_outline(r, outline, snap_m) or ins for r, ins in zip((a, b), inside)):
            dropped += 1
            continue
        walls.append(PlanWall(tuple(map(float, a)), tuple(map(float, b)), desc != "unmountable", desc))
    return walls, dropped


def _near_outline(r, outline, tol) -> bool:
    from markeropt.model.geometry import point_segment_distance

    a, b = outline, np.roll(outline, -1, axis=0)
    return any(float(point_segment_distance(np.array([r]), p, q)[0]) <= tol for p, q in zip(a, b))
