"""Tell the rooms of a DXF arrangement from its wall material, and choose the room (or all rooms) to import.

A face thinner than ``wall_thickness_m`` (2·area / perimeter) is *wall material* — the space between
the two lines of a two-line wall, a column; the other faces are *rooms*. ``room=None`` or ``"all"``:
every room of the largest connected drawing taken as one floor. ``room=(x, y)``: the room holding
that point; ``room=k``: the k-th room by area (0 = the largest).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from markeropt.errors import ScenarioError
from markeropt.model.geometry import points_in_polygon
from markeropt.io.importers.arrangement import Arrangement, describe, face_srcs

__all__ = ["Faces", "faces_of", "choose_room", "room_note"]


@dataclass
class Faces:
    """The faces of an arrangement sorted out: closed shapes, rooms, wall material, connected drawings."""

    bounded: list  # faces of positive area (above snap²)
    thick: dict  # face -> 2·area / perimeter
    rooms: list  # faces at least wall_thickness_m thick, largest first
    solid: list  # wall material: faces thinner than that
    comp: np.ndarray  # component id of each face
    outer: dict  # component -> its outer (clockwise) face
    foot: dict  # component -> the area it covers


def faces_of(arr: Arrangement, snap_m: float, wall_thickness_m: float, path) -> Faces:
    """Sort the faces of ``arr`` into rooms and wall material; refuse a drawing with no closed shape."""
    bounded = [f for f in range(len(arr.cycles)) if arr.area[f] > snap_m ** 2]
    if not bounded:
        raise ScenarioError("no closed outline: draw the room's outline as a closed polyline, or as lines joined end to end",
                            path=path, key="--layers")
    comp = arr.components()
    thick = {f: 2 * arr.area[f] / arr.perimeter(f) for f in bounded}
    rooms = sorted((f for f in bounded if thick[f] >= wall_thickness_m), key=lambda f: -arr.area[f])
    solid = [f for f in bounded if thick[f] < wall_thickness_m]
    outer = {}
    for f in range(len(arr.cycles)):
        if arr.area[f] <= 0 and len(arr.cycles[f]) >= 3:
            c = comp[f]
            if c not in outer or arr.area[f] < arr.area[outer[c]]:
                outer[c] = f
    foot = {c: -arr.area[f] for c, f in outer.items()}
    return Faces(bounded, thick, rooms, solid, comp, outer, foot)


def room_note(arr: Arrangement, f) -> str:
    """Area and centre of room ``f``, for notes and messages."""
    p = arr.ring(arr.cycles[f])
    return f"{arr.area[f]:.2f} m² near ({p[:, 0].mean():.2f}, {p[:, 1].mean():.2f})"


def choose_room(arr: Arrangement, fs: Faces, room, descs, wall_thickness_m: float, path) -> tuple[set, str]:
    """The chosen room faces and why they were chosen (for the outline note)."""
    if room is None or room == "all":
        return _all_rooms(fs, wall_thickness_m, path)
    if isinstance(room, (int, np.integer)) and not isinstance(room, bool):
        return _room_by_index(arr, fs, room, path)
    return _room_at_point(arr, fs, room, descs, wall_thickness_m, path)


def _all_rooms(fs: Faces, wall_thickness_m, path) -> tuple[set, str]:
    if not fs.rooms:
        raise ScenarioError(
            f"no room: the closed shapes found ({len(fs.solid)}) are all thinner than {wall_thickness_m:g} m (wall material, "
            "columns); choose the layers holding the room's outline with --layers", path=path, key="--layers")
    main_c = max({fs.comp[f] for f in fs.rooms}, key=lambda c: fs.foot.get(c, 0.0))
    chosen = {f for f in fs.rooms if fs.comp[f] == main_c}
    why = (f"the outline of the largest connected drawing ({fs.foot.get(main_c, 0):.2f} m² overall), "
           f"{len(chosen)} room(s) taken as one floor")
    return chosen, why


def _room_by_index(arr: Arrangement, fs: Faces, room, path) -> tuple[set, str]:
    rooms = fs.rooms
    if not 0 <= room < len(rooms):
        raise ScenarioError(f"room {room} does not exist: the drawing has {len(rooms)} room(s) "
                            f"({'; '.join(f'{k}: {room_note(arr, f)}' for k, f in enumerate(rooms[:8]))})",
                            path=path, key="--room")
    return {rooms[room]}, f"room {room} of {len(rooms)} by area"


def _room_at_point(arr: Arrangement, fs: Faces, room, descs, wall_thickness_m, path) -> tuple[set, str]:
    try:
        x, y = (float(v) for v in room)
    except (TypeError, ValueError):
        raise ScenarioError(f"must be 'all', a room number or a point x,y, not {room!r}", path=path, key="--room") from None
    hold = [f for f in fs.bounded if points_in_polygon(np.array([[x, y]]), arr.ring(arr.cycles[f]))[0]]
    if not hold:
        raise ScenarioError(f"({x:g}, {y:g}) is in no closed shape of the drawing", path=path, key="--room")
    f = min(hold, key=lambda f: arr.area[f])
    if fs.thick[f] < wall_thickness_m:
        raise ScenarioError(f"({x:g}, {y:g}) is inside wall material ({describe(face_srcs(arr, f), descs)}), not a room",
                            path=path, key="--room")
    return {f}, f"the room holding ({x:g}, {y:g})"
