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
  repeat (duplicated outline lines on several layers), ends within ``snap_m`` joining; a line end that
  touches nothing but stops within ``gap_m`` of another line is moved onto it (a note counts them). The closed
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
- Entities on ``unmountable_layers`` (windows, doors, glass) block sight but take no marker. By default
  (no ``layers``) they are the layers whose names say window, door or glass — the AIA ``A-GLAZ…``,
  ``A-DOOR…``, ``A-WIND…``, ``window(s)``, ``door(s)``, ``glass``, ``glazing``, ``Fenster``, ``Tür``,
  ``Glas`` as a part of the name (``doors_marker``) — and a note names them. An ARC on such a door layer
  is a door swing: it is read as its two radii, the leaf drawn open and the door shut across its
  opening, so that the opening closes the room like a window. They take
  part in the arrangement like walls (a window drawn across a gap of an outer wall closes the room);
  where such a segment lies on an edge of the outline or an obstacle, that stretch of the edge becomes
  an unmountable edge; elsewhere it is an unmountable thin wall.

The steps live in their own modules: reading the entities (:mod:`.dxf_entities`), the layers
(:mod:`.dxf_layers`), the plane arrangement (:mod:`.arrangement`), rooms and wall material
(:mod:`.dxf_rooms`), the outline and obstacles (:mod:`.dxf_outline`), thin walls and unmountable
stretches (:mod:`.dxf_walls`).
"""
from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from markeropt.errors import ScenarioError
from markeropt.io.importers.arrangement import Arrangement, close_gaps, node
from markeropt.io.importers.dxf_entities import UNITS, pieces as entity_pieces, quiet_ezdxf, units_factor
from markeropt.io.importers.dxf_layers import choose_layers, is_door_layer, layer_role, unmountable_note, unmountable_rule
from markeropt.io.importers.dxf_outline import check_doubtful, find_outline
from markeropt.io.importers.dxf_rooms import choose_room, faces_of
from markeropt.io.importers.dxf_walls import plan_polygon, thin_walls
from markeropt.io.importers.plan import Plan, PlanWall

__all__ = ["read_dxf", "UNITS", "layer_role"]


#: A drawing wider than this, in metres, is no building floor: its unit is wrong (m).
MAX_EXTENT_M = 2000.0


def _check_extent(segs: np.ndarray, units, path) -> None:
    """Refuse a drawing whose size in metres no floor has — a unit mistake, said before the slow steps."""
    if not len(segs):
        return
    pts = np.asarray(segs, dtype=float).reshape(-1, 2)
    w, h = np.ptp(pts, axis=0)
    if max(w, h) > MAX_EXTENT_M:
        source = f"--units {units}" if units is not None else "its $INSUNITS"
        raise ScenarioError(f"the drawing spans {w:.4g} × {h:.4g} m read in the unit of {source}, more than any "
                            f"building floor ({MAX_EXTENT_M:g} m): is the unit right? Try --units mm, cm, m, in or ft",
                            path=path, key="--units" if units is not None else "$INSUNITS")


#: How a drawing is read: "vector" (its lines as a plane arrangement), "raster" (drawn into cells and
#: read as a map, :mod:`.dxf_raster`), "auto" (the vector route, the raster one when it finds no room).
ROUTES = ("auto", "vector", "raster")
#: What the vector route says when it finds no room it trusts: then "auto" takes the raster route.
_NO_ROOM = ("no closed outline", "no room", "doubtful outline")


def read_dxf(path, *, layers=None, unmountable_layers=None, units=None, snap_m: float = 1e-3,
             arc_tolerance_m: float = 0.01, room=None, wall_thickness_m: float = 0.65, gap_m: float = 0.01,
             route: str = "auto", raster_m: float | None = None) -> Plan:
    """Read a DXF drawing into a :class:`~markeropt.io.importers.plan.Plan` (rules in the module docstring).

    Parameters
    ----------
    path : the ``.dxf`` file.
    layers : iterable of layer names, optional
        Only entities on these layers (case-insensitive) are read; default: the wall layers recognised
        by name, else every layer but furniture, hatch, dimension and text layers.
    unmountable_layers : iterable of layer names, optional
        Entities on these layers close rooms and block sight but take no marker (windows, doors, glass).
        They are read even when not listed in ``layers``. Default: without ``layers``, the layers whose
        names say window, door or glass (``A-GLAZ``, ``A-DOOR``, ``windows``, ``doors_marker``, ``Fenster``,
        ``Tür`` …; a note names them); with ``layers``, none. An empty list: none.
    units : {"mm", "cm", "m", "in", "ft", ...}, optional
        Overrides ``$INSUNITS``.
    snap_m : ends closer than this (metres) are the same point.
    gap_m : a line ending this close (metres) to another, touching nothing, is extended onto it (0: off).
    arc_tolerance_m : largest distance between an arc and the segments that replace it.
    room : None or "all" (every room as one floor), (x, y) (the room holding this point, metres) or
        an int k (the k-th room by area, 0 = largest).
    wall_thickness_m : closed shapes thinner than this (2·area/perimeter) are wall material, not rooms.
    route : "auto" (default): the vector route, and when it finds no closed room or a doubtful
        outline, the raster route (a note says so and why); "vector" or "raster" alone.
    raster_m : the raster route's cell, m (default 0.05).

    Raises
    ------
    ScenarioError
        The file cannot be read, is unitless without ``units``, has nothing on the chosen layers,
        has no closed room, or the outline found is doubtful.
    """
    path = Path(path)
    if route not in ROUTES:
        raise ScenarioError(f"must be one of {', '.join(ROUTES)}, not {route!r}", path=path, key="--route")
    pieces, bad_layers, notes = _read_pieces(path, layers, unmountable_layers, units, arc_tolerance_m)
    segs, descs, mountable, stretches = _segments(pieces, bad_layers, path)
    _check_extent(segs, units, path)
    if route == "raster":
        plan, _ = _raster(segs, mountable, path, room, raster_m, notes, "asked for (--route raster)")
        return plan
    try:
        return _vector(path, segs, descs, mountable, stretches, list(notes), snap_m=snap_m, gap_m=gap_m, room=room,
                       wall_thickness_m=wall_thickness_m)
    except ScenarioError as e:
        if route == "vector" or not e.problem.startswith(_NO_ROOM) or isinstance(room, (int, np.integer)):
            raise
        try:
            plan, held = _raster(segs, mountable, path, room, raster_m, notes, f"the vector route found {e.problem.split(':')[0]}")
        except ScenarioError as e2:  # the vector route's error says what to try; the raster's why it did not help
            raise ScenarioError(f"{e.problem}; read as a raster: {e2.problem}", path=path, key=e.key) from None
        if held < 0.5 and (room is None or room == "all"):  # the raster's floor is no more trusted than the vector's
            raise ScenarioError(f"{e.problem}; read as a raster, the largest enclosed space holds only {100 * held:.0f} % "
                                "of the drawing's lines either", path=path, key=e.key) from None
        return plan


def _raster(segs, mountable, path, room, raster_m, notes, why) -> tuple[Plan, float]:
    """The raster route (:mod:`.dxf_raster`) with the drawing's notes and one saying why it was taken,
    and the share of the drawing's line length its outline holds (within two cells of it or inside)."""
    from markeropt.io.importers.dxf_raster import RASTER_M, raster_plan
    from markeropt.io.importers.dxf_outline import near_outline
    from markeropt.model.geometry import points_in_polygon

    seed = None if room is None or room == "all" else tuple(float(v) for v in room)
    plan, res = raster_plan(segs, mountable, path, res=RASTER_M if raster_m is None else float(raster_m), seed_xy=seed)
    outline = np.asarray(plan.boundary.points, dtype=float)
    mid, length = 0.5 * (segs[:, 0] + segs[:, 1]), np.hypot(*(segs[:, 1] - segs[:, 0]).T)
    inside = points_in_polygon(mid, outline) | near_outline(mid, outline, 2 * res)
    held = float(length[inside].sum() / max(length.sum(), 1e-12))
    note = (f"read as a raster of {100 * res:g} cm cells ({why}): the free space enclosed by the lines is the floor "
            f"(holding {100 * held:.0f} % of the lines), the wall bands and shapes inside it obstacles")
    return Plan(plan.boundary, plan.obstacles, plan.walls, tuple(dict.fromkeys([*notes, note, *plan.notes]))), held


def _vector(path, segs, descs, mountable, stretches, notes, *, snap_m, gap_m, room, wall_thickness_m) -> Plan:
    """The vector route: the segments as a plane arrangement, its faces sorted into rooms and walls."""
    segs, closed = close_gaps(segs, snap_m, gap_m)
    if closed:
        notes.append(f"{closed} line end(s) stopping less than {gap_m:g} m short of another line joined to it")
    V, E, esrc = node(segs, np.arange(len(segs)), snap_m)
    arr = Arrangement(V, E, esrc)
    fs = faces_of(arr, snap_m, wall_thickness_m, path)
    chosen, why = choose_room(arr, fs, room, descs, wall_thickness_m, path)
    found = find_outline(arr, fs, chosen, why, descs, snap_m, notes)
    footprints = [arr.ring(arr.cycles[fs.outer[c]]) for c in {fs.comp[f] for f in chosen} if c in fs.outer]
    check_doubtful(segs, found, why, room, snap_m, path, footprints)
    boundary = plan_polygon(found.points, found.desc, stretches, snap_m)
    obstacles = [plan_polygon(p, d, stretches, snap_m) for p, d in found.obstacles]
    walls, dropped = thin_walls(arr, chosen, descs, mountable, (boundary, *obstacles), found.points, snap_m)
    walls += [PlanWall(tuple(map(float, a)), tuple(map(float, b)), True, d) for a, b, d in found.pinched]
    if dropped:
        notes.append(f"{dropped} segment(s) outside the outline ignored")
    others = len(fs.outer) - 1 - found.detached
    if others > 0:
        notes.append(f"{others} closed shape(s) or drawing(s) outside the outline ignored")
    notes = list(dict.fromkeys(notes))
    return Plan(boundary, tuple(obstacles), tuple(walls), tuple(notes))


def _read_pieces(path: Path, layers, unmountable_layers, units, arc_tolerance_m):
    """The drawing's pieces on the chosen layers, the unmountable layers (lower case) and the first notes."""
    import ezdxf

    if not path.is_file():
        raise ScenarioError("file does not exist", path=path)
    logged: list[str] = []
    with quiet_ezdxf(logged):
        try:
            doc = ezdxf.readfile(path)
        except (OSError, ezdxf.DXFError, UnicodeDecodeError, ValueError) as exc:
            raise ScenarioError(f"not a readable DXF file: {exc}", path=path) from None
        factor = units_factor(doc, units, path)
        skipped: Counter = Counter()
        unmountable, by_name = unmountable_rule(layers, unmountable_layers)
        pieces = entity_pieces(doc, factor, arc_tolerance_m, skipped, swing=lambda n: unmountable(n) and is_door_layer(n))
    notes = [f"units: 1 drawing unit = {factor:g} m"]
    present = {pc[2] for pc in pieces}
    bad_layers = {n.lower() for n in present if unmountable(n)}
    if by_name and bad_layers:
        notes.append(unmountable_note({n for n in present if unmountable(n)}))
    swings = sum(1 for pc in pieces if pc[3].startswith("door swing"))
    if swings:
        notes.append(f"{swings} door swing(s) (ARC on a door layer) read as the leaf and the door shut across its opening")
    pieces = choose_layers(pieces, layers, bad_layers, notes)
    if skipped:
        notes.append("skipped (not lines or curves): " + ", ".join(f"{n} {k}" for k, n in sorted(skipped.items())))
    if logged:
        notes.append(f"ezdxf reported {len(logged)} problem(s) reading the file, e.g. {logged[0]!r}")
    if not pieces:
        found = sorted({layer.dxf.name for layer in doc.layers})
        raise ScenarioError(f"no line or curve on the chosen layers (layers in the drawing: {', '.join(found)})",
                            path=path, key="--layers")
    return pieces, bad_layers, notes


def _segments(pieces, bad_layers, path):
    """(segments (n, 2, 2), the entity each came from, whether each is mountable, the unmountable ones as
    (a, b) stretches) of the pieces. Unmountable segments (windows, doors, glass) take part in the
    arrangement like walls — a window in an outer wall closes the room — but take no marker."""
    segs, descs, mount = [], [], []
    for pts, closed, layer, desc in pieces:
        ring = np.vstack([pts, pts[:1]]) if closed else pts
        ok = layer.lower() not in bad_layers
        for a, b in zip(ring[:-1], ring[1:]):
            segs.append((a, b))
            descs.append(desc)
            mount.append(ok)
    mount = np.array(mount, bool)
    if not mount.any():
        raise ScenarioError("only unmountable layers hold lines: no outline", path=path, key="--layers")
    # mountable first: where a wall line and a window line coincide the merged edge names the wall
    order = np.argsort(~mount, kind="stable")
    segs = np.array(segs, float)[order]
    descs = [descs[i] for i in order]
    mount = mount[order]
    stretches = [(a, b) for (a, b), m in zip(segs, mount) if not m]
    return segs, descs, mount, stretches
