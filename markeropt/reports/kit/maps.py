"""The marker map in the formats robots read, and the installation table people read.

Every marker's 3-D frame follows the ArUco / AprilTag convention: origin at the marker's centre,
z out of the printed face (along the wall face's normal n, into the room), y up (world +z, the
printed "top" of the page), x = y × z to the right as seen by a camera looking at it. The centre is
at height ``[markers] height_m`` above the floor (world z = 0).

- fiducial_slam ``map.txt``: ``id x y z rx ry rz variance numObs`` per line, angles in degrees,
  R = Rz(rz)·Ry(ry)·Rx(rx) (tf2's ``setRPY``); variance 0 keeps a surveyed marker fixed.
- apriltag_ros ``tags.yaml``: ``standalone_tags`` (id, size, name) and one ``tag_bundles`` entry
  whose ``layout`` holds every tag's pose in the map frame (x, y, z, qw, qx, qy, qz).
- ``markers.json``: all of the above in one object.
"""
from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass

import numpy as np

__all__ = ["KitMarker", "WHYCON_INNER_RATIO", "marker_rotation", "rotation_to_rpy", "rotation_to_quaternion", "facing_name",
           "fiducial_map_txt", "apriltag_tags_yaml", "tf_frame_name", "fit_problems", "installation_csv", "installation_markdown", "kit_json"]

#: Inner / outer diameter of a printed WhyCon ring: WhyCon's default 50 mm / 122 mm (Krajník et al. 2014).
WHYCON_INNER_RATIO = 50.0 / 122.0

_COMPASS = ("east", "north-east", "north", "north-west", "west", "south-west", "south", "south-east")


@dataclass(frozen=True)
class KitMarker:
    """One printed marker: its id and where it goes (position of its centre, facing normal)."""

    id: int
    wall: int
    wall_label: str
    face: str
    offset_m: float
    wall_length_m: float
    wall_start: tuple[float, float]
    wall_end: tuple[float, float]
    x: float
    y: float
    z: float
    nx: float
    ny: float
    #: its ``[[marker_type]]`` name, None for an untyped layout (printed as ArUco either way, except WhyCon)
    type: str | None = None

    @property
    def whycon(self) -> bool:
        """Printed as a WhyCon ring: markers of a type named "whycon" (any case)."""
        return self.type is not None and self.type.lower() == "whycon"

    @property
    def printed_as(self) -> str:
        return "WhyCon" if self.whycon else "ArUco"

    @property
    def facing_deg(self) -> float:
        """Direction the marker faces, degrees counter-clockwise from +x (east)."""
        return math.degrees(math.atan2(self.ny, self.nx)) % 360.0

    @property
    def rotation(self) -> np.ndarray:
        return marker_rotation(self.nx, self.ny)


def marker_rotation(nx: float, ny: float) -> np.ndarray:
    """3×3 rotation whose columns are the marker's x, y, z axes in the world frame."""
    z = np.array([nx, ny, 0.0]) / math.hypot(nx, ny)
    y = np.array([0.0, 0.0, 1.0])
    x = np.cross(y, z)
    return np.column_stack([x, y, z])


def rotation_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw in radians with R = Rz(yaw)·Ry(pitch)·Rx(roll) (fixed axes X, Y, Z)."""
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return roll, pitch, yaw


def rotation_to_quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of a rotation matrix, w ≥ 0 (Shepperd's method)."""
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s)
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (R[j, i] + R[i, j]) / s
        v[k] = (R[k, i] + R[i, k]) / s
        q = ((R[k, j] - R[j, k]) / s, *v)
    q = np.array(q) / np.linalg.norm(q)
    return tuple(float(c) for c in (q if q[0] >= 0 else -q))


def _c(v: float, digits: int = 6) -> float:
    """``v`` rounded, without a negative zero (so files do not print ``-0.000000``)."""
    return round(float(v), digits) + 0.0


def facing_name(deg: float) -> str:
    """Compass name of a direction, +y taken as north ("north-east")."""
    return _COMPASS[int(((deg % 360.0) + 22.5) // 45.0) % 8]


def fiducial_map_txt(markers, variance: float = 0.0, num_obs: int = 1) -> str:
    """fiducial_slam map.txt: ``id x y z rx ry rz variance numObs``, angles in degrees."""
    lines = []
    for m in markers:
        r, p, y = (_c(math.degrees(a)) for a in rotation_to_rpy(m.rotation))
        lines.append(f"{m.id} {_c(m.x):.6f} {_c(m.y):.6f} {_c(m.z):.6f} {r:.6f} {p:.6f} {y:.6f} {variance:.6f} {num_obs:d}")
    return "\n".join(lines) + "\n"


def tf_frame_name(name: str) -> str:
    """A valid tf frame / apriltag_ros bundle name from any text: letters, digits and ``_`` only, not
    starting with a digit (``"Lab (2nd floor)"`` → ``"Lab_2nd_floor"``)."""
    s = re.sub(r"[^A-Za-z0-9_]+", "_", str(name)).strip("_")
    if not s:
        return "markers"
    return "m_" + s if s[0].isdigit() else s


def fit_problems(markers, size_m: float, quiet_m: float) -> list[str]:
    """What does not fit: a printed marker (with its quiet zone) wider than its wall stretch or
    hanging over a wall end, and two markers on one wall face whose prints overlap. Empty: all fit."""
    w = size_m + 2 * quiet_m
    out = []
    for m in markers:
        if w > m.wall_length_m + 1e-9:
            out.append(f"marker {m.id}: printed {1000 * w:g} mm wide (with the quiet zone) on wall {m.wall} of only "
                       f"{1000 * m.wall_length_m:g} mm")
        elif m.offset_m - w / 2 < -1e-9 or m.offset_m + w / 2 > m.wall_length_m + 1e-9:
            out.append(f"marker {m.id}: its print ({1000 * w:g} mm) hangs over the end of wall {m.wall} "
                       f"(centre {m.offset_m:.3f} m from the start of a {m.wall_length_m:.3f} m wall)")
    by_face: dict = {}
    for m in markers:
        by_face.setdefault((m.wall, m.face), []).append(m)
    for (wall, face), ms in by_face.items():
        ms = sorted(ms, key=lambda m: m.offset_m)
        for a, b in zip(ms[:-1], ms[1:]):
            if b.offset_m - a.offset_m < w - 1e-9:
                out.append(f"markers {a.id} and {b.id}: {1000 * (b.offset_m - a.offset_m):.0f} mm apart on wall {wall} ({face}), "
                           f"closer than their printed width {1000 * w:g} mm: the prints overlap")
    return out


def apriltag_tags_yaml(markers, size_m: float, bundle: str, family: str | None) -> str:
    """apriltag_ros config/tags.yaml: standalone tags plus one bundle laid out in the map frame.

    ``bundle`` is made a valid tf frame name (:func:`tf_frame_name`); a ``family`` apriltag_ros does
    not have (``tag36h10``) is written with a NOTE saying so."""
    from markeropt.reports.kit.aruco import APRILTAG_ROS_FAMILIES

    title, bundle = bundle, tf_frame_name(bundle)
    if family and family not in APRILTAG_ROS_FAMILIES:
        fam_line = (f"# NOTE: tag family {family} is not one apriltag_ros detects ({', '.join(APRILTAG_ROS_FAMILIES)}): "
                    "print the kit with APRILTAG_36h11 instead")
    elif family:
        fam_line = f"# tag family: {family}"
    else:
        fam_line = "# NOTE: the printed markers are ArUco, not AprilTag: apriltag_ros detects AprilTag families only"
    head = [f"# apriltag_ros tags for {title}, written by markeropt", fam_line,
            "# tag frame: z out of the printed face, y up, x to the right; bundle frame = the scenario's frame"]
    if whycon := [str(m.id) for m in markers if m.whycon]:
        head.append(f"# NOTE: marker(s) {', '.join(whycon)} are printed as WhyCon rings, which apriltag_ros does not detect")
    head.append("")
    out = head + ["standalone_tags:", "  ["]
    out += [f"    {{id: {m.id}, size: {size_m:.6f}, name: \"marker_{m.id}\"}}," for m in markers]
    out += ["  ]", "tag_bundles:", "  [", "    {", f"      name: \"{bundle}\",", "      layout:", "        ["]
    for m in markers:
        qw, qx, qy, qz = (_c(v, 9) for v in rotation_to_quaternion(m.rotation))
        out.append(f"          {{id: {m.id}, size: {size_m:.6f}, x: {_c(m.x):.6f}, y: {_c(m.y):.6f}, z: {_c(m.z):.6f}, "
                   f"qw: {qw:.9f}, qx: {qx:.9f}, qy: {qy:.9f}, qz: {qz:.9f}}},")
    out += ["        ]", "    }", "  ]"]
    return "\n".join(out) + "\n"


_COLUMNS = ("id", "type", "printed_as", "wall", "wall_label", "face", "offset_m", "from_end_m", "wall_start_x", "wall_start_y",
            "wall_end_x", "wall_end_y", "x", "y", "height_m", "facing_deg", "facing")


def _row(m: KitMarker) -> dict:
    return {
        "id": m.id, "type": m.type or "", "printed_as": m.printed_as, "wall": m.wall, "wall_label": m.wall_label, "face": m.face,
        "offset_m": round(m.offset_m, 4), "from_end_m": round(m.wall_length_m - m.offset_m, 4),
        "wall_start_x": round(m.wall_start[0], 4), "wall_start_y": round(m.wall_start[1], 4),
        "wall_end_x": round(m.wall_end[0], 4), "wall_end_y": round(m.wall_end[1], 4),
        "x": round(m.x, 4), "y": round(m.y, 4), "height_m": round(m.z, 4),
        "facing_deg": round(m.facing_deg, 2), "facing": facing_name(m.facing_deg),
    }


def installation_csv(markers) -> str:
    """One row per marker: where on which wall, measured from the wall's start, and which way it faces."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=_COLUMNS, lineterminator="\n")
    w.writeheader()
    for m in markers:
        w.writerow(_row(m))
    return buf.getvalue()


def installation_markdown(markers, *, scenario: str, dictionary: str, size_m: float, quiet_m: float) -> str:
    """The installation table for people: a short how-to, then one row per marker."""
    lines = [
        f"# Marker installation: {scenario}",
        "",
        f"{len(markers)} markers, dictionary {dictionary}, printed side {1000 * size_m:g} mm (black edge to black edge) "
        f"with a {1000 * quiet_m:g} mm white quiet zone: cut along the grey line, never into the white.",
        "",
        "For each marker: find the wall, measure **offset** along it from the wall's start point towards its end, "
        "and mount the marker's centre there at the given **height** above the floor, printed side facing the "
        "direction given, \"TOP\" up. Check: the distance from the wall's end is the **from end** column.",
        "",
        "| id | type | wall | from (x, y) | to (x, y) | face | offset m | from end m | centre (x, y) m | height m | facing |",
        "|---:|:-----|:-----|:------------|:----------|:-----|---------:|-----------:|:----------------|---------:|:-------|",
    ]
    if any(m.whycon for m in markers):
        lines[3:3] = ["", f"Markers of type WhyCon are printed as WhyCon rings of outer diameter {1000 * size_m:g} mm "
                      f"(inner {1000 * size_m * WHYCON_INNER_RATIO:.1f} mm) with the same quiet zone; their id is on the page, "
                      "not in the marker."]
    if problems := fit_problems(markers, size_m, quiet_m):
        lines[3:3] = ["", "**Check before printing** — these markers do not fit where they go:", ""] + [f"- {p}" for p in problems]
    for m in markers:
        r = _row(m)
        kind = m.printed_as if m.type is None else (m.type if m.type == m.printed_as else f"{m.type} ({m.printed_as})")
        lines.append(
            f"| {m.id} | {kind} | {m.wall} ({m.wall_label}) | ({r['wall_start_x']:g}, {r['wall_start_y']:g}) | "
            f"({r['wall_end_x']:g}, {r['wall_end_y']:g}) | {m.face} | {r['offset_m']:.3f} | {r['from_end_m']:.3f} | "
            f"({r['x']:.3f}, {r['y']:.3f}) | {r['height_m']:.2f} | {r['facing']} ({r['facing_deg']:g}°) |"
        )
    return "\n".join(lines) + "\n"


def kit_json(markers, *, scenario: str, dictionary: str, size_m: float, quiet_m: float, coverage: float | None) -> dict:
    """Everything about the kit as one JSON-ready object."""
    out = []
    for m in markers:
        R = m.rotation
        out.append({
            **_row(m), "z": m.z, "nx": m.nx, "ny": m.ny,
            "rpy_deg": [_c(math.degrees(a), 9) for a in rotation_to_rpy(R)],
            "quaternion_wxyz": [_c(v, 12) for v in rotation_to_quaternion(R)],
        })
    return {
        "scenario": scenario, "dictionary": dictionary, "size_m": size_m, "quiet_zone_m": quiet_m,
        "frame": "marker z out of the printed face, y up, x right; angles: R = Rz(yaw) Ry(pitch) Rx(roll)",
        "coverage": coverage, "markers": out,
    }
